"""The figures' one style: matplotlib on Agg, the rc settings, the labels and colours, the
markers of an answer and of the paper's design, and the helpers every figure uses."""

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

from ..analysis import Bound  # noqa: E402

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
    _place_legends(fig)
    fig.savefig(path)
    plt.close(fig)
    return path


def _place_legends(fig) -> None:
    """Put each legend of ``_legend_below`` just under its axes' tick labels and x-label,
    whatever their height (a fixed offset runs into a tall label); twice, since the layout
    moves the axes once the legend has moved."""
    below = [ax for ax in fig.axes if getattr(ax.get_legend(), "_below", False)]
    for _ in range(2 if below else 0):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for ax in below:
            box = ax.xaxis.get_tightbbox(renderer)
            if box is None:
                continue
            y0 = ax.transAxes.inverted().transform((0.0, box.y0))[1]
            ax.get_legend().set_bbox_to_anchor((0.5, y0 - 0.03), transform=ax.transAxes)


# Markers on a map of data, in colours no colour map here uses: they cannot be read as data
ANSWER = {"marker": "*", "ms": 15, "mfc": "#e6194b", "mec": "w", "mew": 1.2, "ls": "none"}


PAPER = {"marker": "o", "ms": 9, "mfc": "none", "mec": "#e6194b", "mew": 2.0, "ls": "none"}


def _star(ax, gap: float, stiffness_ratio: float, label: str) -> None:
    """The best design on a (g in mm, k_h1/m_h) map."""
    ax.plot(gap * 1e3, stiffness_ratio, label=label, zorder=5, **ANSWER)


def _legend_below(ax, **kw):
    """A framed legend under the axes, off the data."""
    legend = ax.legend(
        loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=True, borderaxespad=0, **kw
    )
    legend._below = True  # placed under the x-label when the figure is saved (_save)
    return legend


def _tex(bound: Bound, met: bool = False) -> str:
    """The inadmissible side of the bound, as a title says it (``met``: the admissible)."""
    op = "≤" if met else ">"
    if bound.chance:
        return f"P($\\Pi_{{elec}}$ > {bound.c_elec:g} W) {op} {bound.risk:g}"
    return f"E{{$\\Pi_{{elec}}$}} {op} {bound.c_elec:g} W"


def _color(case: str, i: int) -> str:
    return CASE_COLORS.get(case, f"C{i}")
