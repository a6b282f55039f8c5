"""The Sobol study's configuration (``sweep=sobol``): the shared rules of an uncertain sweep
on a grid (``pipeline.config``) and its own keys, each checked with its rule."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from ...config.rules import _fail, _number, _path
from ...config.sweeps import UncertainSweep, _GridSize
from ...sampling import ALIASES


@dataclass
class SobolSweep(_GridSize, UncertainSweep):
    """Sobol indices of the uncertain inputs (docs/MODEL.md section 7): at one design per
    case, first-order and total indices of pi_imp and pi_elec, from replicates of
    scrambled Sobol nets in Saltelli's radial design (columns A, B and one per input)."""

    DIMS: ClassVar[tuple[str, ...]] = ("case", "column", "sample")
    CELL_BYTES: ClassVar[int] = 69

    kind: str = "sobol"
    # case -> [k_h1/m_h, g]; a case left out takes its robust optimum from the answers a
    # cube records: the cube ``optimum_from`` names (refused if it answers another
    # question: another constraint, other laws of the case, solver settings, model or fixed
    # parameters), or the newest in results/ that answers the same one (the main job's).
    # The cube the answers came from is recorded here (``python -m pipeline action=list``
    # says which cube is which)
    designs: dict[str, Any] = field(default_factory=dict)  # [k_h1/m_h, g]: checked below
    optimum_from: str | None = None
    allow_large: bool = False

    def _check(self) -> None:
        super()._check()
        if self.sampling != "rqmc":
            _fail(
                "sweep.sampling",
                self.sampling,
                "rqmc for Sobol indices (their intervals are over replicates)",
            )
        if self.samples % self.points or self.samples // self.points < 2:
            _fail(
                "sweep.samples",
                self.samples,
                f"a multiple of sweep.points ({self.points}), at least 2 replicates (the "
                "intervals are over them)",
            )
        for c in self.selected:
            if not self.case_table[c].random:
                _fail(
                    "sweep.select",
                    c,
                    "cases with an uncertain field (a case without one has no Sobol index)",
                )
        designs = {ALIASES.get(str(c), str(c)): d for c, d in self.designs.items()}
        object.__setattr__(self, "designs", designs)
        for case, d in designs.items():
            key = f"sweep.designs.{case}"
            if case not in self.selected:
                _fail(
                    key,
                    d,
                    f"left out: {case!r} is not a selected case ({', '.join(self.selected)})",
                )
            if not isinstance(d, list) or len(d) != 2:
                _fail(key, d, "a design [k_h1/m_h, g]")
            for i, axis in enumerate(("stiffness_ratio", "gap")):
                grid = getattr(self, axis)
                x = _number(f"{key}[{i}]", d[i], positive=i == 0)
                if not min(grid) <= x <= max(grid):
                    _fail(
                        f"{key}[{i}]",
                        d[i],
                        f"within sweep.{axis}, the designs' space ({min(grid):g} to {max(grid):g})",
                    )
        # as numbers of one type: [1580, 0.01] and [1580.0, 0.01] are one design (one hash)
        designs = {case: [float(x) for x in d] for case, d in designs.items()}
        object.__setattr__(self, "designs", designs)
        _path("sweep.optimum_from", self.optimum_from)
        self._check_size()

    @property
    def fields(self) -> tuple[str, ...]:
        """The inputs whose indices are computed: every field a selected case draws."""
        return self.uncertain_fields

    def missing_designs(self) -> list[str]:
        return [c for c in self.selected if c not in self.designs]

    def _shape(self) -> tuple[list[int], int]:
        cases = self.selected
        shape = [len(cases), 2 + len(self.fields), self.samples]
        runs = sum((2 + len(self.case_table[c].uncertain)) * self.samples for c in cases)
        return shape, runs

    def _resolved(self) -> dict[str, Any]:
        return {
            **super()._resolved(),
            "samples": self.samples,
            "designs": {c: [float(x) for x in self.designs.get(c, [])] for c in self.selected},
        }


# The kinds of study and their configuration classes: ``load`` chooses one by ``kind``.
