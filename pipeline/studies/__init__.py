"""The studies: the registry (``registry``), what every study says (``base.Study``), the
job of a plan of blocks that every grid-plan study shares (``blocks``), and one package per
kind of study: ``grid/`` (the robust study and the sensitivity sweep, with the paper's
reproduction), ``adaptive/`` and ``sobol/``.  Each sits behind the one store layer
(``pipeline.store``), the one executor (``pipeline.execute``) and the one report helpers
(``pipeline.report.markdown``); a study package imports the shared layers, ``base`` and
``blocks``, never another study's package.

A study says what its kind must say (``Study``): its configuration class, its layout
(``plan``: the cube, and the runs of each task), its job (``run``: the tasks and the
decisions), its checks, its summary and its report.  The entry point chooses the study
once, from the configuration's class (``study_of``) or from what a cube records
(``study_of_cube``); no module but the registry asks which kind a sweep is.

The registry's names are this package's too, imported at their first use, so that a worker
that unpickles a study's layout (``grid.plan.robust_runs``) imports that study's modules
alone, not every study.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ADAPTIVE",
    "BY_KIND",
    "REPRODUCTION",
    "ROBUST",
    "SENSITIVITY",
    "SOBOL",
    "STUDIES",
    "SWEEPS",
    "Study",
    "make_plan",
    "study_of",
    "study_of_cube",
    "table",
]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import registry

        return getattr(registry, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
