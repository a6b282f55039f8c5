"""The reproduction's figures (sweep=reproduction): each variant's Fig. 3 plane and
cost maps."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from ....analysis import (
    PAPER_C_ELEC,
    PAPER_OPTIMUM,
    open_cube,
    robust_statistics,
)
from ....figures.style import LABELS, _save, _star, _x, plt, style


def _colorbar(fig, mesh, ax, label: str):
    """A colour bar in whole watts with thousands separators: no offset or "1e6" above it."""
    from matplotlib.ticker import StrMethodFormatter

    return fig.colorbar(mesh, ax=ax, label=label, format=StrMethodFormatter("{x:,.0f}"))


def reproduction_figures(found, results: Path, outdir: Path, closest: str) -> list[Path]:
    """The reproduction's figures: the Fig. 3 plane under each variant, the cost maps
    under the corrected model and the variant closest to the paper, and the sensitivity
    maximum of every variant beside the paper's."""
    from ....analysis import PAPER_SENSITIVITY_MAX

    labels = found.labels  # a measures.Reproduction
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
        negative: list[str] = []  # the variants whose plane has pi_imp < 0, and where
        for ax, n in zip(axes.flat, names, strict=False):
            ds = open_cube(str(results / meas[n].stores.sensitivity))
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
            _colorbar(fig, mesh, ax, LABELS["pi_imp"])
            if (below := int((plane.values < 0).sum())) > 0:
                negative.append(f"{labels[n]} ({below})")
            top = meas[n].sensitivity.plane
            # the plane's top (the table's maximum is over the whole sweep)
            _star(ax, top.argmax[1], top.argmax[0], f"the plane's top {top.pi_imp:,.0f} W")
            ax.set_xlim(
                float(_x("gap", ds["gap"].values).min()), float(_x("gap", ds["gap"].values).max())
            )
            ax.set_ylim(float(ds["stiffness_ratio"].min()), float(ds["stiffness_ratio"].max()))
            ax.plot(
                p["gap"] * 1e3, p["stiffness_ratio"], "wo", ms=8, mfc="none", mew=1.5, label="paper"
            )
            ax.set(xlabel=LABELS["gap"], ylabel=LABELS["stiffness_ratio"], title=labels[n])
            ax.grid(False)
            ax.legend(loc="upper right", labelcolor="w", fontsize=8)
        for ax in list(axes.flat)[len(names) :]:
            ax.axis("off")
        title = (
            f"Fig. 3's plane ($m_c/m_h$ = {p['mass_ratio']:g}, $\\Delta$ = "
            f"{p['eccentricity'] * 1e3:g} mm) under each variant"
        )
        if negative:  # said where it is seen (no mathtext with a space: the lines wrap)
            why = (
                "$\\pi_{imp}$ < 0 at some designs under " + ", ".join(negative) + ": with "
                "eq. (13)'s printed velocity a contact can begin inside the barrier "
                "($\\delta_b$<0) and end at $\\delta$=0, and its $k_i\\delta\\dot{\\delta}$ "
                "then integrates to $-k_i\\delta_b^2/2$ (docs/MODEL.md section 3)"
            )
            title += "\n" + "\n".join(textwrap.wrap(why, 130, break_long_words=False))
        fig.suptitle(title)
        paths.append(_save(fig, outdir / "repro_fig3_planes.png"))

        shown = ["corrected"] + ([closest] if closest != "corrected" else [])
        cases = list(PAPER_OPTIMUM)
        size = (4.2 * len(cases), 3.4 * len(shown))
        fig, axes = plt.subplots(
            len(shown), len(cases), figsize=size, squeeze=False, layout="constrained"
        )
        binds: list[str] = []
        for row, n in zip(axes, shown, strict=True):
            ds = open_cube(str(results / meas[n].stores.robust))
            st = robust_statistics(ds)
            for ax, case in zip(row, cases, strict=True):
                s = st.sel(case=case)
                j = s["J"].transpose("stiffness_ratio", "gap").values
                e = s["E_pi_elec"].transpose("stiffness_ratio", "gap").values
                g, k = _x("gap", st["gap"].values), st["stiffness_ratio"].values
                mesh = ax.pcolormesh(g, k, j, shading="nearest", cmap="viridis")
                if np.nanmax(e) > PAPER_C_ELEC:
                    binds.append(f"{labels[n]}: {case}")
                    ax.contourf(
                        g, k, e, levels=[PAPER_C_ELEC, np.inf], colors="none", hatches=["///"]
                    )
                ax.set_xlim(g.min(), g.max())  # the grid's own extent
                ax.set_ylim(k.min(), k.max())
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
                _colorbar(fig, mesh, ax, r"$J$ (W)")
        bound = f"E{{$\\Pi_{{elec}}$}} > {PAPER_C_ELEC:g} W"
        fig.suptitle(
            f"Cost J per case (hatched: {bound}, in {', '.join(binds)})"
            if binds
            else f"Cost J per case; E{{$\\Pi_{{elec}}$}} ≤ {PAPER_C_ELEC:g} W at every design: "
            "the bound binds nowhere"
        )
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
