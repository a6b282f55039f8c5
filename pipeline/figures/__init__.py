"""The paper's figures, redrawn from our cubes (matplotlib, Agg, PNG), in one style.

Each function writes PNG files and returns their paths.  Figure numbers follow the paper:
3-7 from the sensitivity cube, 8-12 from the robust cube (the grid studies' package,
``pipeline.studies.grid.figures``); the time history
and phase portrait of a design are drawn from a ``solver.Result`` recorded with
``record=True`` (``runs``); each study's own figures are in its package
(``pipeline.studies.grid``, with the reproduction's, ``adaptive``, ``sobol``); all share
``style``.
"""

from .runs import phase_portrait, time_history
from .style import LABELS, style

__all__ = [
    "LABELS",
    "phase_portrait",
    "style",
    "time_history",
]
