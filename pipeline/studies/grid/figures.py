"""The paper's figures: 3-7 from the sensitivity cube, 8-12 from the robust cube."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ...analysis import (
    PAPER_OPTIMUM,
    Bound,
    Optimum,
    robust_statistics,
    sensitivity_cuts,
    sensitivity_maximum,
)
from ...figures.style import (
    LABELS,
    PAPER,
    _color,
    _legend_below,
    _save,
    _star,
    _tex,
    _x,
    plt,
    style,
)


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
            binds = []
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
                    binds.append(case)
                    ax.contour(g, k, e, levels=[limit], colors="w", linewidths=1.5)
                    ax.contourf(g, k, e, levels=[limit, np.inf], colors="none", hatches=["///"])
                # the grid's own extent: the cells of its edges are cut at its last points
                ax.set_xlim(g.min(), g.max())
                ax.set_ylim(k.min(), k.max())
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
            if binds:
                where = f"white line and hatching: {_tex(bound)}"
                if len(binds) < len(pair):
                    where += f" (in {', '.join(binds)})"
            else:  # say so: a promise of hatching where none is drawn misleads
                where = f"{_tex(bound, met=True)} at every design: the bound binds nowhere"
            fig.suptitle(f"Fig. {8 + f}: cost J over the designs; {where}")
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
            fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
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
            fig.suptitle(f"Fig. {num}: {label} through the optimum{note}")
            paths.append(_save(fig, outdir / f"fig{num:02d}_{var}_cuts.png"))
    return paths
