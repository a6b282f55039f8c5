"""The reproduction's configuration (``sweep=reproduction``): which model variants, whether
the RK4 comparison runs, where the studies' stores are, and the overrides of its studies,
each checked with its rule."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from ....config.rules import _fail, _path
from ....config.sweeps import SweepConf
from .variants import BY_NAME, STUDIES, VARIANTS

# what an override of the reproduction's studies may not set: every study runs on the
# command's own cluster, into its store in sweep.results, without a report of its own, and
# the variant chooses the study's sweep, model and solver (their keys may be overridden)
OWN = ("cluster", "store", "report", "report_dir", "progress", "action", "overwrite")
CHOSEN = ("sweep", "model", "solver", "sweep.kind", "sweep.name")


@dataclass
class ReproductionSweep(SweepConf):
    """The paper reproduced one cause at a time (docs/PAPER.md): its sensitivity sweep and
    its robust study under each model variant, the paper's RK4 scheme beside the event
    method, and every published number measured on the finished cubes.  It writes no cube
    of its own: its studies' stores go to ``results`` under the names the same studies
    would have alone (a finished one is reused, a stopped one resumes), and its record is
    ``results/reproduction.json``.  Its ``stiffness_ratio`` and ``gap`` are the paper's
    design grid, on which the solver's steps are checked before any study starts."""

    kind: str = "reproduction"
    variants: list[str] = field(default_factory=lambda: [v.name for v in VARIANTS])
    rk4: bool = True  # the paper's RK4 scheme beside the event method (reduced studies)
    results: str = "results"  # where the studies' stores and the record are
    overrides: list[str] = field(default_factory=list)  # KEY=VALUE for every study
    # study -> [KEY=VALUE]: for one of the two studies only (a smaller grid, fewer samples)
    study_overrides: dict[str, list[str]] = field(
        default_factory=lambda: {s.field: [] for s in STUDIES}
    )

    FIELDS: ClassVar[tuple[str, ...]] = tuple(s.field for s in STUDIES)

    def _check(self) -> None:
        _path("sweep.results", self.results)
        if not self.variants:
            _fail("sweep.variants", self.variants, f"a list of variants ({', '.join(BY_NAME)})")
        for name in self.variants:
            if name not in BY_NAME:
                _fail("sweep.variants", name, f"one of {', '.join(BY_NAME)}")
        if len(set(self.variants)) != len(self.variants):
            _fail("sweep.variants", self.variants, "a list without repeats")
        if "corrected" not in self.variants:
            _fail(
                "sweep.variants",
                self.variants,
                "a list that holds corrected (every difference is measured against it)",
            )
        for study in self.study_overrides:
            if study not in self.FIELDS:
                _fail(
                    f"sweep.study_overrides.{study}",
                    self.study_overrides[study],
                    f"left out: the studies are {', '.join(self.FIELDS)}",
                )
        lists = {"sweep.overrides": self.overrides}
        lists |= {f"sweep.study_overrides.{s}": o for s, o in self.study_overrides.items()}
        for key, given in lists.items():
            for override in given:
                name, eq, _ = str(override).partition("=")
                if not eq or not name.lstrip("+~"):
                    _fail(key, override, "a list of KEY=VALUE overrides")
                key_of = name.lstrip("+~")
                if key_of.split(".")[0] in OWN or key_of in CHOSEN:
                    _fail(
                        key,
                        override,
                        "a list of overrides of the studies' keys (sweep.*, solver.*, model.*): "
                        "the variant chooses each study's sweep, model and solver, every study "
                        "runs on the command's own cluster, into sweep.results",
                    )

    def overrides_of(self, study: str) -> tuple[str, ...]:
        """The overrides for one of the reproduction's studies: every study's, then its own."""
        return (*self.overrides, *self.study_overrides.get(study, ()))
