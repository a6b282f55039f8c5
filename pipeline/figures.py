"""The paper's figures, redrawn from our cubes (matplotlib, Agg, PNG), in one style.

Each function writes PNG files and returns their paths.  Figure numbers follow the paper:
3-7 from the sensitivity cube, 8-12 from the robust cube; the time history and phase
portrait of a design are drawn from a ``solver.Result`` recorded with ``record=True``.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
logging.getLogger("matplotlib").setLevel(logging.WARNING)  # Hydra's root logger is at INFO

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

import solver  # noqa: E402

from .analysis import (  # noqa: E402
    PAPER_C_ELEC,
    PAPER_OPTIMUM,
    Bound,
    Optimum,
    open_cube,
    robust_statistics,
    sensitivity_cuts,
    sensitivity_maximum,
)

STYLE = {
    "figure.dpi": 110,
    "savefig.dpi": 110,
    "savefig.bbox": "tight",
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 8,
    "legend.frameon": False,
}
CASE_COLORS = {
    "deterministic": "#222222",
    "ki_ci": "#1f77b4",
    "all_01": "#2ca02c",
    "kh1_04": "#d62728",
}
LABELS = {
    "mass_ratio": "$m_c/m_h$",
    "stiffness_ratio": "$k_{h1}/m_h$ (rad$^2$/s$^2$)",
    "gap": "gap $g$ (mm)",
    "eccentricity": r"eccentricity $\Delta$ (mm)",
    "pi_imp": r"$\pi_{imp}$ (W)",
    "pi_elec": r"$\pi_{elec}$ (W)",
}
MM = {"gap": 1e3, "eccentricity": 1e3}  # shown in mm


@contextlib.contextmanager
def style() -> Iterator[None]:
    with plt.rc_context(STYLE):
        yield


def _x(dim: str, values) -> np.ndarray:
    return np.asarray(values, dtype=float) * MM.get(dim, 1.0)


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


# Markers on a map of data, in colours no colour map here uses: they cannot be read as data
ANSWER = {"marker": "*", "ms": 15, "mfc": "#e6194b", "mec": "w", "mew": 1.2, "ls": "none"}
PAPER = {"marker": "o", "ms": 9, "mfc": "none", "mec": "#e6194b", "mew": 2.0, "ls": "none"}


def _star(ax, gap: float, stiffness_ratio: float, label: str) -> None:
    """The best design on a (g in mm, k_h1/m_h) map."""
    ax.plot(gap * 1e3, stiffness_ratio, label=label, zorder=5, **ANSWER)


def _legend_below(ax, **kw):
    """A framed legend under the axes, off the data."""
    return ax.legend(
        loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=True, borderaxespad=0, **kw
    )


def _tex(bound: Bound) -> str:
    """The inadmissible side of the bound, as a title says it."""
    if bound.chance:
        return f"P($\\Pi_{{elec}}$ > {bound.c_elec:g} W) > {bound.risk:g}"
    return f"E{{$\\Pi_{{elec}}$}} > {bound.c_elec:g} W"


def _color(case: str, i: int) -> str:
    return CASE_COLORS.get(case, f"C{i}")


# --- sensitivity (Figs. 3-7) -------------------------------------------------------------


def fig3_sensitivity_map(ds: xr.Dataset, outdir: Path) -> Path:
    """pi_imp over (g, k_h1/m_h) at the maximum's m_c/m_h and Delta."""
    m = sensitivity_maximum(ds)
    sub = (
        ds["pi_imp"]
        .where(ds["status"] == 0)
        .isel(mass_ratio=m["index"]["mass_ratio"], eccentricity=m["index"]["eccentricity"])
    )
    with style():
        fig, ax = plt.subplots(figsize=(6, 4.2))
        g = _x("gap", ds["gap"].values)
        k = ds["stiffness_ratio"].values
        mesh = ax.pcolormesh(
            g, k, sub.transpose("stiffness_ratio", "gap").values, shading="nearest", cmap="viridis"
        )
        fig.colorbar(mesh, ax=ax, label=LABELS["pi_imp"])
        _star(ax, m["gap"], m["stiffness_ratio"], f"maximum {m['pi_imp']:.0f} W")
        ax.set(
            xlabel=LABELS["gap"],
            ylabel=LABELS["stiffness_ratio"],
            title=f"Fig. 3: $\\pi_{{imp}}$ at $m_c/m_h$ = {m['mass_ratio']:g}, "
            f"$\\Delta$ = {m['eccentricity'] * 1e3:.2f} mm",
        )
        ax.grid(False)
        ax.legend(loc="upper right", labelcolor="w")
        return _save(fig, outdir / "fig03_sensitivity_map.png")


def fig4to7_sensitivity_cuts(ds: xr.Dataset, outdir: Path) -> list[Path]:
    """1-D cuts through the sensitivity maximum: Figs. 4-5 pi_imp, Figs. 6-7 pi_elec."""
    cuts = sensitivity_cuts(ds)
    m = sensitivity_maximum(ds)
    layout = {
        4: ("pi_imp", ("mass_ratio", "stiffness_ratio")),
        5: ("pi_imp", ("gap", "eccentricity")),
        6: ("pi_elec", ("mass_ratio", "stiffness_ratio")),
        7: ("pi_elec", ("gap", "eccentricity")),
    }
    paths = []
    with style():
        for num, (var, dims) in layout.items():
            fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
            for ax, dim, tag in zip(axes, dims, "ab", strict=True):
                c = cuts[dim]
                ax.plot(_x(dim, c[dim].values), c[var].values, "o-", color="C0", ms=4)
                ax.plot(
                    _x(dim, [m[dim]]),
                    [c[var].sel({dim: m[dim]}).values],
                    "*",
                    color="C3",
                    ms=12,
                    label="sensitivity maximum",
                )
                ax.set(xlabel=LABELS[dim], title=f"({tag})")
            axes[0].set_ylabel(LABELS[var])
            axes[0].legend()
            fig.suptitle(f"Fig. {num}: {LABELS[var]} through the maximum", y=1.02)
            paths.append(_save(fig, outdir / f"fig{num:02d}_{var}_cuts.png"))
    return paths


# --- robust study (Figs. 8-12) -------------------------------------------------------------


def fig8_9_cost_maps(
    ds: xr.Dataset, c_elec: Bound | float, outdir: Path, optimum: list[Optimum]
) -> list[Path]:
    """J over the design grid per case, the admissible boundary drawn (E{pi_elec} = c_elec,
    or P(pi_elec > c_elec) = risk under a chance constraint) and the inadmissible side
    hatched; two cases per figure (8, 9, ...)."""
    bound = Bound.of(c_elec)
    st = robust_statistics(ds, bound.c_elec)
    cases = [str(c) for c in st["case"].values]
    best = {r.case: r for r in optimum}
    g = _x("gap", st["gap"].values)
    k = st["stiffness_ratio"].values
    paths = []
    with style():
        for f, first in enumerate(range(0, len(cases), 2)):
            pair = cases[first : first + 2]
            fig, axes = plt.subplots(
                1, len(pair), figsize=(5.6 * len(pair), 4.2), squeeze=False, layout="constrained"
            )
            for ax, case, tag in zip(axes[0], pair, "ab", strict=False):
                s = st.sel(case=case)
                j = s["J"].transpose("stiffness_ratio", "gap").values
                e = s[bound.statistic].transpose("stiffness_ratio", "gap").values
                limit = bound.limit
                # each map's colours span its own data: a map whose J lies in a narrow band
                # is not one colour
                mesh = ax.pcolormesh(
                    g, k, j, shading="nearest", cmap="viridis", vmin=np.nanmin(j), vmax=np.nanmax(j)
                )
                if np.nanmax(e) > limit:
                    ax.contour(g, k, e, levels=[limit], colors="w", linewidths=1.5)
                    ax.contourf(g, k, e, levels=[limit, np.inf], colors="none", hatches=["///"])
                r = best.get(case)
                if r and r.found:
                    _star(ax, r.gap, r.stiffness_ratio, f"optimum {r.J:.0f} W")
                if case in PAPER_OPTIMUM:
                    pk, pg = PAPER_OPTIMUM[case]
                    ax.plot(pg * 1e3, pk, label="the paper's optimum", zorder=5, **PAPER)
                ax.set(
                    xlabel=LABELS["gap"], ylabel=LABELS["stiffness_ratio"], title=f"({tag}) {case}"
                )
                ax.grid(False)
                _legend_below(ax, ncol=2)
                fig.colorbar(mesh, ax=ax, label=r"$J = E\{\Pi_{imp}\}$ (W)")
            fig.suptitle(
                f"Fig. {8 + f}: cost J over the designs; white line and hatching: "
                f"{_tex(bound)} (where reached)"
            )
            paths.append(_save(fig, outdir / f"fig{8 + f:02d}_cost_maps.png"))
    return paths


def fig10to12_optimum_cuts(
    ds: xr.Dataset, optimum: list[Optimum], outdir: Path, c_elec: float | None = None
) -> list[Path]:
    """Cuts of J and E{pi_elec} (with their 95% intervals, and the bound c_elec) and of
    delta_pi_imp through each case's optimum: (a) over g at the optimal k_h1/m_h, (b) over
    k_h1/m_h at the optimal g; a marker at every grid point (the grids are uneven)."""
    st = robust_statistics(ds)
    specs = {
        10: ("J", r"$J = E\{\Pi_{imp}\}$ (W)"),
        11: ("E_pi_elec", r"$E\{\Pi_{elec}\}$ (W)"),
        12: ("cov_pi_imp", r"$\delta_{\Pi_{imp}}$ (coefficient of variation)"),
    }
    paths = []
    with style():
        for num, (var, label) in specs.items():
            fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
            undefined = False
            for i, r in enumerate(optimum):
                if not r.found:
                    continue
                case, color = r.case, _color(r.case, i)
                s = st.sel(case=case)
                for ax, dim, fixed in (
                    (axes[0], "gap", "stiffness_ratio"),
                    (axes[1], "stiffness_ratio", "gap"),
                ):
                    cut = s.sel({fixed: getattr(r, fixed)})
                    x = _x(dim, cut[dim].values)
                    y = cut[var].values
                    ls = "--" if case == "deterministic" else "-"
                    ax.plot(
                        x,
                        y,
                        ls,
                        marker=".",
                        ms=5,
                        color=color,
                        lw=1.5,
                        label=case,
                        zorder=3 if ls == "--" else 2,
                    )
                    if var in ("J", "E_pi_elec"):
                        ax.fill_between(
                            x,
                            cut[f"{var}_lo"].values,
                            cut[f"{var}_hi"].values,
                            color=color,
                            alpha=0.2,
                            lw=0,
                        )
                    if var == "cov_pi_imp" and np.isnan(y).any():
                        undefined = True
                    ax.plot(
                        _x(dim, [getattr(r, dim)]),
                        [cut[var].sel({dim: getattr(r, dim)}).values],
                        "o",
                        color=color,
                        ms=7,
                        mec="k",
                    )
            axes[0].set(
                xlabel=LABELS["gap"],
                ylabel=label,
                title="(a) over g at each case's optimal $k_{h1}/m_h$",
            )
            axes[1].set(
                xlabel=LABELS["stiffness_ratio"],
                ylabel=label,
                title="(b) over $k_{h1}/m_h$ at each case's optimal g",
            )
            if var == "E_pi_elec" and c_elec is not None:
                for ax in axes:
                    ax.axhline(
                        c_elec,
                        color="k",
                        ls="-.",
                        lw=1.2,
                        label=f"$c_{{elec}}$ = {c_elec:g} W",
                    )
            _legend_below(axes[0], ncol=3)
            note = " (bands: 95% Monte Carlo intervals)" if var in ("J", "E_pi_elec") else ""
            if undefined:
                note += "\nno line where J = 0: without an impact δ is undefined"
            fig.suptitle(f"Fig. {num}: {label} through the optimum{note}", y=1.02)
            paths.append(_save(fig, outdir / f"fig{num:02d}_{var}_cuts.png"))
    return paths


# --- a design's time history ---------------------------------------------------------------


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


# --- the adaptive study ----------------------------------------------------------------------


def adaptive_design_map(
    ds: xr.Dataset, answers: dict[str, tuple[float, float] | None], outdir: Path
) -> Path:
    """Per case, every design evaluated on the (g, k_h1/m_h) plane, coloured by the round in
    which it left play (beaten: filled; infeasible or failed: crosses), the designs still
    in play at the end ringed, the answer ((k_h1/m_h, g) per case, None if none) starred."""
    cases = [str(c) for c in ds["case"].values]
    n_rounds = max(1, int(ds.sizes.get("round", 1)))
    with style():
        fig, axes = plt.subplots(
            1, len(cases), figsize=(3.6 * len(cases), 3.9), squeeze=False, layout="constrained"
        )
        cmap = plt.get_cmap("viridis", n_rounds)
        for ax, case in zip(axes[0], cases, strict=True):
            sub = ds.sel(case=case)
            # a design that went on to the selection is shown by its selection entry
            seen = (sub["added_round"].values >= 0) & (sub["left"].values != 4)
            gap = ds["gap"].values[seen] * 1e3
            k = ds["stiffness_ratio"].values[seen]
            left = sub["left"].values[seen]
            when = sub["left_round"].values[seen]
            beaten = left == 1
            sc = ax.scatter(
                gap[beaten],
                k[beaten],
                c=when[beaten],
                cmap=cmap,
                vmin=0.5,
                vmax=n_rounds + 0.5,
                s=14,
            )
            out = (left == 2) | (left == 3)
            ax.scatter(
                gap[out],
                k[out],
                c=when[out],
                cmap=cmap,
                vmin=0.5,
                vmax=n_rounds + 0.5,
                marker="x",
                s=14,
            )
            alive = left == 0
            ax.scatter(
                gap[alive],
                k[alive],
                facecolors="none",
                edgecolors="k",
                s=40,
                label="in play at the end",
            )
            if (found := answers.get(case)) is not None:
                _star(ax, found[1], found[0], "answer")
            ax.set_title(case)
            ax.set_xlabel(LABELS["gap"])
            ax.set_ylabel(LABELS["stiffness_ratio"])
        fig.colorbar(sc, ax=axes[0].tolist(), label="round it left play")
        _legend_below(axes[0][0], ncol=2)
        return _save(fig, outdir / "adaptive_design_map.png")


def adaptive_rounds(
    ds: xr.Dataset, outdir: Path, indifference: float | None = None, target: float = 0.95
) -> Path:
    """Per case over the rounds, what the stop rule compares: the certifiable gap, the
    largest upper bound of J_i - J_leader over the rivals at the certificate's probability
    ``target``, against the runs used (log axis), with delta (``indifference``) as a line,
    the screening's rounds dashed and the selection's solid, and a change of leader ringed;
    and the half-width of the leader's 95% interval of J."""
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator

    with style():
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8), layout="constrained")
        changed = False
        for i, case in enumerate(str(c) for c in ds["case"].values):
            sub = ds.sel(case=case)
            runs = sub["round_runs"].values
            use = runs >= 0
            if not use.any():
                continue
            color = _color(case, i)
            within = sub["round_within"].values[use]
            stage = sub["round_stage"].values[use]
            r = runs[use]
            shown = np.isfinite(within) & (within > 0)
            for st, ls in ((0, "--"), (1, "-")):
                at = shown & (stage == st)
                if at.any():
                    a1.plot(
                        r[at],
                        within[at],
                        ls,
                        marker="o",
                        ms=3,
                        color=color,
                        label=case if st == 1 or not (shown & (stage == 1)).any() else None,
                    )
            leader = sub["round_leader"].values[use]
            moved = np.zeros(len(leader), dtype=bool)
            moved[1:] = (leader[1:] != leader[:-1]) & (leader[1:] >= 0) & (stage[1:] == stage[:-1])
            if (moved & shown).any():
                changed = True
                a1.scatter(
                    r[moved & shown],
                    within[moved & shown],
                    s=70,
                    facecolors="none",
                    edgecolors=color,
                    linewidths=1.2,
                )
            half = (sub["round_J_hi"].values - sub["round_J_lo"].values)[use] / 2
            if np.any(np.isfinite(half) & (half > 0)):  # none without Monte Carlo error
                a2.plot(r, half, "o-", ms=3, color=color, label=case)
        if indifference is not None:
            a1.axhline(
                indifference, color="#e6194b", ls=":", lw=1.5, label=f"δ = {indifference:g} W"
            )
        if changed:
            a1.scatter([], [], s=70, facecolors="none", edgecolors="k", label="leader changed")
        a1.plot([], [], "k--", lw=1, label="screening")
        a1.plot([], [], "k-", lw=1, label="selection")
        a1.set_xlabel("runs used")
        a1.set_ylabel(f"certifiable gap at {target:g} (W)")
        a1.set_title("the stop rule: certified once the gap is below δ", fontsize=9)
        if a1.lines:
            a1.set_yscale("log")
        _legend_below(a1, ncol=3)
        a2.set_xlabel("runs used")
        a2.set_ylabel("95% half-width of J at the leader (W)")
        if a2.lines:
            a2.set_yscale("log")
            a2.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            a2.yaxis.set_major_formatter(LogFormatterSciNotation(labelOnlyBase=False))
            _legend_below(a2, ncol=3)
        return _save(fig, outdir / "adaptive_rounds.png")


# --- the reproduction (scripts/reproduce_paper.py) ------------------------------------------


def reproduction_figures(found, results: Path, outdir: Path, closest: str) -> list[Path]:
    """The reproduction's figures: the Fig. 3 plane under each variant, the cost maps
    under the corrected model and the variant closest to the paper, and the sensitivity
    maximum of every variant beside the paper's."""
    from .analysis import PAPER_SENSITIVITY_MAX

    labels = found.labels  # a pipeline.reproduction.Reproduction
    names = found.names
    meas = found.measured
    p = PAPER_SENSITIVITY_MAX
    paths = []
    with style():
        cols = 4
        rows = -(-len(names) // cols)
        fig, axes = plt.subplots(
            rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False, layout="constrained"
        )
        for ax, n in zip(axes.flat, names, strict=False):
            ds = open_cube(str(results / meas[n].stores["sensitivity"]))
            plane = (
                ds["pi_imp"]
                .where(ds["status"] == 0)
                .sel(mass_ratio=p["mass_ratio"], eccentricity=p["eccentricity"], method="nearest")
                .transpose("stiffness_ratio", "gap")
            )
            mesh = ax.pcolormesh(
                _x("gap", ds["gap"].values),
                ds["stiffness_ratio"].values,
                plane.values,
                shading="nearest",
                cmap="viridis",
            )
            fig.colorbar(mesh, ax=ax, label=LABELS["pi_imp"])
            top = meas[n].sensitivity.plane
            _star(ax, top.argmax[1], top.argmax[0], f"max {top.pi_imp:,.0f} W")
            ax.plot(
                p["gap"] * 1e3, p["stiffness_ratio"], "wo", ms=8, mfc="none", mew=1.5, label="paper"
            )
            ax.set(xlabel=LABELS["gap"], ylabel=LABELS["stiffness_ratio"], title=labels[n])
            ax.grid(False)
            ax.legend(loc="upper right", labelcolor="w", fontsize=8)
        for ax in list(axes.flat)[len(names) :]:
            ax.axis("off")
        fig.suptitle(
            f"Fig. 3's plane ($m_c/m_h$ = {p['mass_ratio']:g}, $\\Delta$ = "
            f"{p['eccentricity'] * 1e3:g} mm) under each variant"
        )
        paths.append(_save(fig, outdir / "repro_fig3_planes.png"))

        shown = ["corrected"] + ([closest] if closest != "corrected" else [])
        cases = list(PAPER_OPTIMUM)
        size = (4.2 * len(cases), 3.4 * len(shown))
        fig, axes = plt.subplots(
            len(shown), len(cases), figsize=size, squeeze=False, layout="constrained"
        )
        for row, n in zip(axes, shown, strict=True):
            ds = open_cube(str(results / meas[n].stores["robust"]))
            st = robust_statistics(ds)
            for ax, case in zip(row, cases, strict=True):
                s = st.sel(case=case)
                j = s["J"].transpose("stiffness_ratio", "gap").values
                e = s["E_pi_elec"].transpose("stiffness_ratio", "gap").values
                g, k = _x("gap", st["gap"].values), st["stiffness_ratio"].values
                mesh = ax.pcolormesh(g, k, j, shading="nearest", cmap="viridis")
                if np.nanmax(e) > PAPER_C_ELEC:
                    ax.contourf(
                        g, k, e, levels=[PAPER_C_ELEC, np.inf], colors="none", hatches=["///"]
                    )
                r = meas[n].robust[case]
                if r.found:
                    _star(ax, r.ours[1], r.ours[0], f"optimum {r.J:,.0f} W")
                pk, pg = PAPER_OPTIMUM[case]
                ax.plot(pg * 1e3, pk, "wo", ms=8, mfc="none", mew=1.5, label="paper")
                ax.set(
                    xlabel=LABELS["gap"],
                    ylabel=LABELS["stiffness_ratio"],
                    title=f"{labels[n]}: {case}",
                )
                ax.grid(False)
                ax.legend(loc="upper right", labelcolor="w", fontsize=8)
                fig.colorbar(mesh, ax=ax, label=r"$J$ (W)")
        fig.suptitle("Cost J per case (hatched: E{$\\Pi_{elec}$} > 6 W)")
        paths.append(_save(fig, outdir / "repro_cost_maps.png"))

        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        for i, n in enumerate(names):
            m = meas[n].sensitivity.max
            ax.plot(m["pi_imp"], m["pi_elec"], "o", color=f"C{i}", ms=8, label=labels[n])
        ax.plot(p["pi_imp"], p["pi_elec"], "k*", ms=14, label="paper")
        ax.set(
            xscale="log",
            xlabel=r"largest $\pi_{imp}$ of the sweep (W)",
            ylabel=r"its $\pi_{elec}$ (W)",
            title="The sensitivity maximum under each variant",
        )
        ax.legend(fontsize=8)
        paths.append(_save(fig, outdir / "repro_sensitivity_maxima.png"))
    return paths


def sobol_bars(idx: xr.Dataset, designs: dict[str, tuple[float, float]], outdir: Path) -> Path:
    """Per case (a row, at its design) and output (a column): the first-order and total
    Sobol index of each input the case draws, as bars with their 95% intervals."""
    cases = [str(c) for c in idx["case"].values]
    outputs = [str(o) for o in idx["output"].values]
    with style():
        fig, axes = plt.subplots(
            len(cases),
            len(outputs),
            figsize=(4.2 * len(outputs), 2.9 * len(cases)),
            squeeze=False,
            sharey=True,
            layout="constrained",
        )
        top = max(1.05, float(np.nanmax(idx[["S1_hi", "ST_hi"]].to_array())) + 0.05)
        bottom = min(-0.05, float(np.nanmin(idx[["S1_lo", "ST_lo"]].to_array())) - 0.05)
        names = {"pi_imp": r"$\pi_{imp}$", "pi_elec": r"$\pi_{elec}$"}
        for r, case in enumerate(cases):
            for c, out in enumerate(outputs):
                ax = axes[r, c]
                s = idx.sel(case=case, output=out)
                inputs = [str(f) for f in s["input"].values if bool(s["drawn"].sel(input=f))]
                x = np.arange(len(inputs))
                for j, (key, label, color) in enumerate(
                    (("S1", "first order $S_i$", "C0"), ("ST", "total $S_{Ti}$", "C1"))
                ):
                    v = np.array([float(s[key].sel(input=f)) for f in inputs])
                    lo = np.array([float(s[f"{key}_lo"].sel(input=f)) for f in inputs])
                    hi = np.array([float(s[f"{key}_hi"].sel(input=f)) for f in inputs])
                    ax.bar(
                        x + (j - 0.5) * 0.38,
                        v,
                        0.38,
                        color=color,
                        label=label,
                        yerr=np.vstack([v - lo, hi - v]),
                        capsize=3,
                        ecolor="k",
                    )
                ax.set_xticks(x, inputs)
                ax.axhline(0, color="k", lw=0.6)
                k, g = designs[case]
                ax.set(
                    title=f"{names.get(out, out)} of {case} at ({k:g}, {g * 1e3:g} mm)",
                    ylim=(bottom, top),
                )
                if c == 0:
                    ax.set_ylabel("Sobol index")
        axes[0, -1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=True)
        return _save(fig, outdir / "sobol_indices.png")
