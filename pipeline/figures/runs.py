"""A design's run: its time history and phase portrait, from a ``solver.Result`` recorded
with ``record=True``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import solver

from .style import _legend_below, _save, plt, style


def _phases(t: np.ndarray, mode: np.ndarray, which: int) -> list[tuple[float, float]]:
    on = mode == which
    spans, start = [], None
    for i in range(len(t)):
        if on[i] and start is None:
            start = t[i]
        elif not on[i] and start is not None:
            spans.append((start, t[i]))
            start = None
    if start is not None:
        spans.append((start, t[-1]))
    return spans


def time_history(
    r: solver.Result,
    params: solver.Parameters,
    outdir: Path,
    *,
    title: str,
    window: tuple[float, float] = (9.0, 9.6),
    name: str = "",
    dense: solver.Result | None = None,
) -> list[Path]:
    """Hammer displacement and barrier force in a window of the run; current and motor
    speed over the whole run and in the same window, impacts as red ticks and sliding
    phases shaded green in the window; and a phase portrait of its last second (from
    ``dense``, the same run recorded with a short ``max_step``, if given).  ``r``
    is a run of ``params`` recorded with ``solver.simulate(record=True)``; ``name`` ends
    the files' names."""
    tr = r.trajectory
    if tr is None:
        raise ValueError("`r` must be a run recorded with solver.simulate(record=True)")
    T = r.t_end
    d = params.eccentricity
    delta = d * np.cos(tr.alpha) + tr.h + params.gap
    contact = _phases(tr.t, tr.mode, 1)
    slide = _phases(tr.t, tr.mode, 2)
    paths = []
    with style():
        fig = plt.figure(figsize=(11, 7.8), layout="constrained")
        grid = fig.add_gridspec(3, 2, width_ratios=[2.2, 1])
        ax = fig.add_subplot(grid[0, :])
        whole = [fig.add_subplot(grid[i, 0]) for i in (1, 2)]
        zoom = [fig.add_subplot(grid[i, 1], sharey=whole[i - 1]) for i in (1, 2)]
        sel = (tr.t >= window[0]) & (tr.t <= window[1])
        ax.plot(tr.t[sel], tr.h[sel] * 1e3, color="C0", lw=1.2, label="hammer $h$")
        ax.plot(
            tr.t[sel],
            (delta[sel] - params.gap) * 1e3,
            color="C7",
            lw=1,
            label=r"$x + h$ (absolute)",
        )
        ax.axhline(-params.gap * 1e3, color="k", ls=":", lw=1, label="barrier at $-g$")
        ax.set(ylabel="displacement (mm)", xlim=window)
        fig.suptitle(f"{title}: {r.n_imp} impacts, {r.n_slide} sliding phases in {T:g} s")
        ax2 = ax.twinx()
        ax2.plot(tr.t[sel], tr.barrier_force[sel], color="C3", lw=1, label="barrier force")
        ax2.set_ylabel("barrier force $F_b$ (N)", color="C3")
        ax2.grid(False)
        in_window = [s for s in slide if s[1] >= window[0] and s[0] <= window[1]]
        for s0, s1 in in_window:
            ax.axvspan(s0, s1, color="C2", alpha=0.25, lw=0)
        handles = ax.get_lines() + ax2.get_lines()
        if in_window:  # only what is drawn is in the legend
            handles.append(plt.Rectangle((0, 0), 1, 1, color="C2", alpha=0.25, label="sliding"))
        ax.legend(  # above the panel, off the data
            handles,
            [h.get_label() for h in handles],
            loc="lower center",
            bbox_to_anchor=(0.5, 1.02),
            ncol=5,
            frameon=True,
            borderaxespad=0,
        )
        signals = (
            (tr.current, "C1", "current $c$ (A)"),
            (tr.alpha_dot, "C4", r"motor speed $\dot\alpha$ (rad/s)"),
        )
        for (y, color, label), a, z in zip(signals, whole, zoom, strict=True):
            a.plot(tr.t, y, color=color, lw=0.8)
            a.set(ylabel=label, xlim=(0, T))
            z.plot(tr.t[sel], y[sel], color=color, lw=1.0)
            z.set(xlim=window)
            z.tick_params(labelleft=False)
            for s0, s1 in in_window:  # sliding shaded where it can be read: the window
                z.axvspan(s0, s1, color="C2", alpha=0.25, lw=0)
            for b, spans in (
                (a, contact),
                (z, [s for s in contact if window[0] <= s[0] <= window[1]]),
            ):
                # impacts (ms long) as a rug of ticks at the top, not shading
                b.plot(
                    [c[0] for c in spans],
                    np.full(len(spans), 1.0),
                    "|",
                    color="C3",
                    ms=8,
                    transform=b.get_xaxis_transform(),
                    clip_on=False,
                    label="impact",
                )
        whole[0].set_title(f"the whole record, 0-{T:g} s", fontsize=9)
        zoom[0].set_title(f"{window[0]:g}-{window[1]:g} s, as above", fontsize=9)
        whole[1].set_xlabel("time $t$ (s)")
        zoom[1].set_xlabel("time $t$ (s)")
        rug = [plt.Line2D([], [], color="C3", marker="|", ls="none", ms=8, label="impact")]
        if in_window:
            rug.append(plt.Rectangle((0, 0), 1, 1, color="C2", alpha=0.25, label="sliding"))
        whole[1].legend(
            handles=rug,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.32),
            ncol=2,
            frameon=True,
            borderaxespad=0,
        )._below = True
        paths.append(_save(fig, outdir / f"time_history{name}.png"))

        paths.append(phase_portrait(dense or r, params, outdir, title=title, name=name))
    return paths


MODES = ((0, "C0", "free"), (1, "#e6194b", "contact"), (2, "C2", "sliding"))


def phase_portrait(
    r: solver.Result, params: solver.Parameters, outdir: Path, *, title: str, name: str = ""
) -> Path:
    """The last second of a recorded run in the (penetration, velocity) plane, as curves
    (``r`` recorded with a short ``max_step``, its step ends close together), each contact
    mode its colour and in the legend only if it occurs; a second panel, in micrometres,
    shows the contacts, which the millimetres of free flight hide."""
    tr = r.trajectory
    d = params.eccentricity
    delta = d * np.cos(tr.alpha) + tr.h + params.gap
    v = tr.h_dot - d * tr.alpha_dot * np.sin(tr.alpha)
    last = tr.t >= r.t_end - 1.0
    with style():
        fig, (ax, inset) = plt.subplots(
            1, 2, figsize=(9.5, 4.4), layout="constrained", gridspec_kw={"width_ratios": [1.6, 1]}
        )
        for m, color, label in MODES:
            on = last & (tr.mode == m)
            if not on.any():
                continue  # a mode that does not occur is not in the legend
            x, y = np.where(on, delta * 1e3, np.nan), np.where(on, v, np.nan)
            # a mode seen at a few points only, or at one place (sliding on the barrier at
            # rest, at delta = v = 0), as markers: a curve of no length draws nothing, and
            # its legend entry would show what is not there
            spread = max(np.nanmax(x) - np.nanmin(x), 1e3 * (np.nanmax(y) - np.nanmin(y)))
            few = {"marker": "o", "ms": 5, "zorder": 4} if on.sum() < 5 or spread < 0.05 else {}
            ax.plot(x[last], y[last], color=color, lw=0.9, label=label, **few)
            if m:
                inset.plot(x[last] * 1e3, y[last], color=color, lw=0.9, **few)
        inside = last & (tr.mode > 0)
        if inside.any():
            lo = float(np.min(delta[inside])) * 1e6
            inset.set_xlim(1.3 * lo, -0.3 * lo)
            near = last & (delta * 1e6 >= 1.3 * lo) & (delta * 1e6 <= -0.3 * lo)
            free = near & (tr.mode == 0)
            inset.plot(
                np.where(free, delta * 1e6, np.nan)[last],
                np.where(free, v, np.nan)[last],
                color="C0",
                lw=0.9,
            )
            inset.axvline(0, color="k", ls=":", lw=1)
            inset.set(
                title="the contacts, enlarged",
                xlabel=r"penetration $\delta$ (µm)",
                ylabel="hammer velocity $v$ (m/s)",
            )
        else:
            inset.set_visible(False)
        ax.axvline(0, color="k", ls=":", lw=1)
        ax.set(
            xlabel=r"penetration $\delta$ (mm; < 0 inside the barrier)",
            ylabel="hammer velocity $v$ (m/s)",
            title=f"phase portrait, last second: {title}",
        )
        _legend_below(ax, ncol=3)
        return _save(fig, outdir / f"phase_portrait{name}.png")
