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
