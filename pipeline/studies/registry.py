"""The study registry: every kind of study by its configuration class and by its kind, and
the one choice of a study, from a loaded configuration (``study_of``) or from what a cube
records (``study_of_cube``).  Importing it imports every study."""

from __future__ import annotations

from .. import store
from ..analysis import open_cube
from ..config import SweepConf
from .adaptive.study import ADAPTIVE
from .base import Study
from .grid.reproduction.study import REPRODUCTION
from .grid.robust import ROBUST
from .grid.sensitivity import SENSITIVITY
from .sobol.study import SOBOL

STUDIES: dict[type[SweepConf], Study] = {
    s.conf: s for s in (ROBUST, SENSITIVITY, ADAPTIVE, SOBOL, REPRODUCTION)
}
# each kind's configuration class, by kind (what ``config.load`` chooses from)
SWEEPS: dict[str, type[SweepConf]] = {s.conf.kind: s.conf for s in STUDIES.values()}  # type: ignore[misc]
BY_KIND: dict[str, Study] = {s.conf.kind: s for s in STUDIES.values()}  # type: ignore[misc]


def study_of(sweep: SweepConf) -> Study:
    """The study of a loaded sweep configuration."""
    return STUDIES[type(sweep)]


def study_of_cube(url: str) -> Study:
    """The study that made the cube at ``url``, from the configuration it records;
    ``StoreError`` for a store that records none this pipeline knows."""
    try:
        kind = store.cube_meta(url).kind
        return BY_KIND[kind]
    except (KeyError, TypeError, ValueError):
        raise store.StoreError(
            f"`store` {url!r} is not a cube made by this pipeline; there is nothing to report"
        ) from None


def make_plan(sweep: SweepConf):
    """The plan of a loaded sweep configuration: its study's layout."""
    return study_of(sweep).plan(sweep)


def table(url: str):
    """The cube at ``url`` as the export's table (a pandas DataFrame, one row per run
    computed, docs/API.md), each run with its replicate and the replicate's points, by the
    study that made it (``Study.replicate_points``)."""
    from .. import export

    ds = open_cube(url)
    return export.table(export.with_replicates(ds, study_of_cube(url).replicate_points(ds)))
