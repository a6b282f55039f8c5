"""The paper's figures, redrawn from our cubes (matplotlib, Agg, PNG), in one style.

Each function writes PNG files and returns their paths.  Figure numbers follow the paper:
3-7 from the sensitivity cube, 8-12 from the robust cube (the grid studies' package,
``pipeline.studies.grid.figures``); the time history
and phase portrait of a design are drawn from a ``solver.Result`` recorded with
``record=True`` (``runs``); the reproduction's (``reproduction``) has a module of its own,
and the adaptive and Sobol studies' are in their packages too (``pipeline.studies.adaptive``,
``pipeline.studies.sobol``); all share ``style``.
"""

from .reproduction import reproduction_figures
from .runs import phase_portrait, time_history
from .style import LABELS, style

__all__ = [
    "LABELS",
    "phase_portrait",
    "reproduction_figures",
    "style",
    "time_history",
]
