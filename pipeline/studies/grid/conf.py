"""The grid studies' configurations (``sweep=robust``, ``sweep=sensitivity``, and the
smoke and parameter sweeps that compose them): the shared rules of a sweep on a grid
(``pipeline.config``) and each kind's own keys, each checked with its rule."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ...config.rules import _fail, _grid
from ...config.sweeps import Linspace, SweepConf, UncertainSweep, _GridSize


@dataclass
class RobustSweep(_GridSize, UncertainSweep):
    """The grid study of the robust design optimisation (docs/MODEL.md section 8): every
    design of the grid at ``samples`` samples per uncertainty case."""

    DIMS: ClassVar[tuple[str, ...]] = ("case", "stiffness_ratio", "gap", "sample")
    CELL_BYTES: ClassVar[int] = 69

    kind: str = "robust"
    # run a grid plan beyond PLAN_RUNS runs or PLAN_BLOCKS blocks (docs/SCALING.md)
    allow_large: bool = False

    def _check(self) -> None:
        super()._check()
        if self.sampling == "rqmc" and self.samples % self.points:
            _fail(
                "sweep.samples",
                self.samples,
                f"a multiple of sweep.points ({self.points}) with sweep.sampling=rqmc "
                "(whole replicates)",
            )
        self._check_size()

    def _shape(self) -> tuple[list[int], int]:
        cases = self.selected
        shape = [len(cases), len(self.stiffness_ratio), len(self.gap), self.samples]
        random = sum(1 for c in cases if self.case_table[c].random)
        runs = shape[1] * shape[2] * (random * self.samples + len(cases) - random)
        return shape, runs

    def _blocks(self, chunk: list[int], grid: list[int]) -> int:
        blocks = 0  # a chunk of deterministic cases only: one sample chunk
        cases = self.selected
        for i in range(0, len(cases), chunk[0]):
            random = any(self.case_table[c].random for c in cases[i : i + chunk[0]])
            blocks += grid[1] * grid[2] * (grid[3] if random else 1)
        return blocks

    def _resolved(self) -> dict[str, Any]:
        return {
            **super()._resolved(),
            "samples": self.samples,
            "common_random_numbers": bool(self.common_random_numbers),
        }


@dataclass
class SensitivitySweep(_GridSize, SweepConf):
    """The sensitivity sweep (docs/MODEL.md section 6): a deterministic grid over four
    parameters."""

    DIMS: ClassVar[tuple[str, ...]] = ("mass_ratio", "stiffness_ratio", "gap", "eccentricity")
    CELL_BYTES: ClassVar[int] = 45
    LEFT_TO_THE_SWEEP: ClassVar[tuple[str, ...]] = ("k_h1", "m_c", "gap", "eccentricity")
    WHY_NOT_FIXED: ClassVar[str] = "left to the sweep (it is swept)"

    kind: str = "sensitivity"
    mass_ratio: list[float] = field(default_factory=list)  # m_c/m_h
    eccentricity: Linspace | None = None  # Delta, m
    allow_large: bool = False

    def _check(self) -> None:
        _grid("sweep.mass_ratio", self.mass_ratio, positive=True, unit="")
        if self.eccentricity is None:
            _fail("sweep.eccentricity", None, "a linspace {start, stop, num} in m")
        self.eccentricity.check("sweep.eccentricity", "m")
        self._check_size()

    def _shape(self) -> tuple[list[int], int]:
        e = self.eccentricity
        shape = [len(self.mass_ratio), len(self.stiffness_ratio), len(self.gap), e.num]
        return shape, math.prod(shape)

    def _resolved(self) -> dict[str, Any]:
        return {
            "mass_ratio": [float(x) for x in self.mass_ratio],
            "eccentricity": dataclasses.asdict(self.eccentricity),
        }
