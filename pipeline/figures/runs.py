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


def _shade(ax, spans_contact, spans_slide) -> None:
    for a, b in spans_contact:
        ax.axvspan(a, b, color="C3", alpha=0.25, lw=0)
    for a, b in spans_slide:
        ax.axvspan(a, b, color="C2", alpha=0.25, lw=0)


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
    """Hammer displacement and barrier force, current and motor speed over the run, and a
    phase portrait of its last second (from ``dense``, the same run recorded with a short
    ``max_step``, if given), with impacts (red) and sliding phases (green) shaded.  ``r``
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
        fig, axes = plt.subplots(3, 1, figsize=(9, 7.8), layout="constrained")
        sel = (tr.t >= window[0]) & (tr.t <= window[1])
        ax = axes[0]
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
        _shade(
            ax,
            [s for s in contact if s[1] >= window[0] and s[0] <= window[1]],
            [s for s in slide if s[1] >= window[0] and s[0] <= window[1]],
        )
        lines = ax.get_lines() + ax2.get_lines()
        ax.legend(  # above the panel, off the data
            lines,
            [ln.get_label() for ln in lines],
            loc="lower center",
            bbox_to_anchor=(0.5, 1.02),
            ncol=4,
            frameon=True,
            borderaxespad=0,
        )
        axes[1].plot(tr.t, tr.current, color="C1", lw=0.8)
        axes[1].set(ylabel="current $c$ (A)", xlim=(0, T))
        axes[2].plot(tr.t, tr.alpha_dot, color="C4", lw=0.8)
        axes[2].set(ylabel=r"motor speed $\dot\alpha$ (rad/s)", xlabel="time $t$ (s)", xlim=(0, T))
        for a in axes[1:]:  # impacts (ms long) as a rug of ticks at the top, not shading
            a.plot(
                [c[0] for c in contact],
                np.full(len(contact), 1.0),
                "|",
                color="C3",
                ms=8,
                transform=a.get_xaxis_transform(),
                clip_on=False,
            )
            for s0, s1 in slide:
                a.axvspan(s0, s1, color="C2", alpha=0.25, lw=0)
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
            ax.plot(x[last], y[last], color=color, lw=0.9, label=label)
            if m:
                inset.plot(x[last] * 1e3, y[last], color=color, lw=0.9)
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
