"""The adaptive study's configuration (``sweep=adaptive``): the shared rules of an uncertain
sweep (``pipeline.config``) and the procedure's own keys, each checked with its rule."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ...config.rules import _count, _fail, _number
from ...config.sweeps import DESIGN_AXES, MAX_POINTS, UncertainSweep
from ...sampling import PLAIN, Sampling

ADAPTIVE_SETTINGS = (
    "indifference",
    "pcs",
    "n0",
    "batch",
    "growth",
    "max_runs",
    "refine_levels",
    "elec_tolerance",
    "screen_points",
    "screen_n0",
    "screen_looks",
    "rescreen_looks",
    "looks",
    "select_at",
    "alpha_split",
    "feasible_share",
    "refine_after",
)


# the shares of alpha = 1 - pcs among the adaptive study's stages (docs/ADAPTIVE.md section 4)
ALPHA_SPLIT = ("screen", "rescreen", "select", "confirm")


REFINE_AFTER = ("screen", "select")  # the stage whose survivors bring the refinement lattice


MAX_RUNS = 100_000_000  # per case: the adaptive driver keeps every run's pi_imp, pi_elec


MAX_REFINE_LEVELS = 6  # 1/64 of the starting spacing; each level quadruples the lattice


MAX_LOOKS = 100  # looks a stage may spend its alpha over


@dataclass
class AdaptiveSweep(UncertainSweep):
    """The adaptive robust optimisation (docs/ADAPTIVE.md): the starting grid is
    stiffness_ratio x gap, refined around the survivors within ``box``."""

    DIMS: ClassVar[tuple[str, ...]] = ("case", "design", "sample")
    # its cube's format: v5, two stages, the design entries' ``stage``, each round's stage
    # and certifiable gap (``round_stage``, ``round_within``); v6: the root attributes
    # sealed; v7: the arrays' metadata sealed
    FORMAT: ClassVar[int] = 7
    SEALED_SINCE: ClassVar[int] = 6
    LAYOUT_SINCE: ClassVar[int] = 7

    kind: str = "adaptive"
    indifference: float = 10.0  # W, delta: designs within delta of the best are as good
    pcs: float = 0.95  # the target probability of correct selection, 1 - alpha
    screen_points: int = 2  # rqmc: the points of a screening replicate (mc: unused)
    screen_n0: int = 4  # the screening's first units per design
    screen_looks: int = 8  # the screening's looks (its alpha is spent over them)
    rescreen_looks: int = 4  # the rescreening's (on the screening's schedule)
    n0: int = 4  # the selection's first units per design (samples; rqmc: replicates)
    looks: int = 9  # the selection's looks
    batch: int = 2  # units added per step of a schedule, at least ...
    growth: float = 0.5  # ... or this fraction of the units so far, if more
    max_runs: int = 26_000  # per case (the grid study's)
    refine_levels: int = 1  # halvings of the grid's spacing around the designs in contention
    select_at: int = 6  # the screening ends once at most this many designs are in play
    alpha_split: dict[str, float] = field(
        default_factory=lambda: {"screen": 0.4, "rescreen": 0.0, "select": 0.6, "confirm": 0.0}
    )
    refine_after: str = "screen"  # the stage whose survivors bring the refinement lattice
    feasible_share: float = 0.15  # of each stage's share: its feasibility bounds
    elec_tolerance: float = 0.05  # W, eps: E{pi_elec} within eps of c_elec may go either way
    risk_tolerance: float = 0.01  # the same for P(pi_elec > c_elec) and the risk
    # [lo, hi] per axis; default: the grid's (any values here: checked by _number, which
    # takes integers too, where OmegaConf's typed lists refused 0 in {gap: [0, 0.05]})
    box: dict[str, Any] = field(default_factory=dict)

    def _check(self) -> None:
        super()._check()
        _number("sweep.indifference", self.indifference, positive=True, unit="W")
        if _number("sweep.growth", self.growth) > 10:
            _fail(
                "sweep.growth",
                self.growth,
                "<= 10 (a round adds at most 10 times the samples so far)",
            )
        if (
            isinstance(self.pcs, bool)
            or not isinstance(self.pcs, (int, float))
            or not (0.5 < self.pcs < 1.0)
        ):
            _fail("sweep.pcs", self.pcs, "a probability > 0.5 and < 1")
        _count("sweep.n0", self.n0, minimum=2)
        _count("sweep.batch", self.batch)
        _count("sweep.max_runs", self.max_runs)
        if self.max_runs > MAX_RUNS:
            _fail(
                "sweep.max_runs",
                self.max_runs,
                f"<= {MAX_RUNS:_} runs per case (the driver holds every result)",
            )
        if (
            not isinstance(self.refine_levels, int)
            or isinstance(self.refine_levels, bool)
            or not (0 <= self.refine_levels <= MAX_REFINE_LEVELS)
        ):
            _fail(
                "sweep.refine_levels",
                self.refine_levels,
                f"an integer from 0 to {MAX_REFINE_LEVELS}",
            )
        _count("sweep.select_at", self.select_at)
        _count("sweep.screen_n0", self.screen_n0, minimum=2)
        for key in ("screen_looks", "rescreen_looks", "looks"):
            if _count(f"sweep.{key}", getattr(self, key)) > MAX_LOOKS:
                _fail(f"sweep.{key}", getattr(self, key), f"<= {MAX_LOOKS}")
        if _count("sweep.screen_points", self.screen_points) & (self.screen_points - 1):
            _fail("sweep.screen_points", self.screen_points, "a power of 2 (a Sobol net's points)")
        if self.screen_points > MAX_POINTS:
            _fail("sweep.screen_points", self.screen_points, f"<= {MAX_POINTS}")
        split = self.alpha_split
        if not isinstance(split, Mapping) or set(split) != set(ALPHA_SPLIT):
            _fail("sweep.alpha_split", split, f"a share for each of {', '.join(ALPHA_SPLIT)}")
        for key in ALPHA_SPLIT:
            share = _number(
                f"sweep.alpha_split.{key}", split[key], positive=key in ("screen", "select")
            )
            if share >= 1.0:
                _fail(f"sweep.alpha_split.{key}", split[key], "< 1 (a share of alpha)")
        if self.refine_after not in REFINE_AFTER:
            _fail("sweep.refine_after", self.refine_after, f"one of {', '.join(REFINE_AFTER)}")
        if (self.refine_after == "select") != (float(split["confirm"]) > 0):
            _fail(
                "sweep.alpha_split.confirm",
                split["confirm"],
                "> 0 exactly when sweep.refine_after=select (the confirmation is the stage "
                "of the designs refined after the selection)",
            )
        if self.refine_after == "select" and float(split["rescreen"]) > 0:
            _fail(
                "sweep.alpha_split.rescreen",
                split["rescreen"],
                "0 with sweep.refine_after=select (the rescreening screens the designs "
                "refined after the screening)",
            )
        if not 0.0 < _number("sweep.feasible_share", self.feasible_share) < 1.0:
            _fail("sweep.feasible_share", self.feasible_share, "> 0 and < 1")
        if not math.isclose(sum(float(split[k]) for k in ALPHA_SPLIT), 1.0, abs_tol=1e-9):
            _fail(
                "sweep.alpha_split",
                dict(split),
                f"shares that sum to 1; they sum to {sum(float(split[k]) for k in ALPHA_SPLIT):g}",
            )
        _number("sweep.elec_tolerance", self.elec_tolerance, positive=True, unit="W")
        if self.constraint == "probability" and not (
            _number("sweep.risk_tolerance", self.risk_tolerance, positive=True) < self.risk
        ):
            _fail("sweep.risk_tolerance", self.risk_tolerance, f"< sweep.risk ({self.risk:g})")
        if not self.common_random_numbers:
            _fail(
                "sweep.common_random_numbers",
                self.common_random_numbers,
                "true for an adaptive study (it compares designs on paired samples)",
            )
        if self.chunks.get("case", 1) != 1:
            _fail(
                "sweep.chunks.case",
                self.chunks["case"],
                "1 for an adaptive study (each case is decided on its own)",
            )
        for dim, most in (("design", 4096), ("sample", 65536)):
            if self.chunks.get(dim, 1) > most:
                _fail(f"sweep.chunks.{dim}", self.chunks[dim], f"<= {most}")
        for axis, bounds in self.box.items():
            key = f"sweep.box.{axis}"
            if axis not in DESIGN_AXES:
                _fail(key, bounds, f"a box side for one of {', '.join(DESIGN_AXES)}")
            if len(getattr(self, axis)) < 2:
                _fail(
                    key,
                    bounds,
                    f"left out when sweep.{axis} has a single value (the "
                    "axis is fixed, it is never refined)",
                )
            if not isinstance(bounds, list) or len(bounds) != 2:
                _fail(key, bounds, "a pair [lo, hi]")
            grid = getattr(self, axis)
            lo = _number(f"{key}[0]", bounds[0], positive=axis == "stiffness_ratio")
            hi = _number(f"{key}[1]", bounds[1], positive=axis == "stiffness_ratio")
            if lo > min(grid) or hi < max(grid):
                _fail(
                    key, bounds, f"a box around the starting grid ({min(grid):g} to {max(grid):g})"
                )
        # as numbers of one type: [0, 0.05] and [0.0, 0.05] are one box (one hash)
        object.__setattr__(self, "box", {a: [float(v) for v in b] for a, b in self.box.items()})
        k, g = (len(getattr(self, a)) for a in DESIGN_AXES)
        random = any(c.random for c in self.selected_cases().values())
        points = self.screen_sampler.points
        first = k * g * (self.screen_n0 * points if random else 1)
        if self.max_runs < first:
            unit = f" x {points} points" if points > 1 else ""
            each = (
                f"screen_n0 {self.screen_n0}{unit}"
                if random
                else "one run each: no selected case has an uncertain field"
            )
            _fail(
                "sweep.max_runs",
                self.max_runs,
                f">= the screening's first {first} runs ({k} x {g} designs x {each})",
            )

    @property
    def screen_sampler(self) -> Sampling:
        """How the screening's samples are drawn: replicates of ``screen_points``-point
        nets (rqmc), or plain draws."""
        return PLAIN if self.sampling == "mc" else Sampling("rqmc", self.screen_points)

    @property
    def unit(self) -> int:
        """The runs of one unit: the points of a replicate with rqmc, else 1."""
        return self.sampler.points

    def _resolved(self) -> dict[str, Any]:
        box = {a: [float(min(getattr(self, a))), float(max(getattr(self, a)))] for a in DESIGN_AXES}
        box.update({a: [float(v) for v in b] for a, b in self.box.items()})
        return {
            **super()._resolved(),
            "c_elec": float(self.c_elec),  # it decides feasibility, so what is computed
            "box": box,
            **{k: getattr(self, k) for k in ADAPTIVE_SETTINGS if k != "alpha_split"},
            "alpha_split": {k: float(self.alpha_split[k]) for k in ALPHA_SPLIT},
            # the chance constraint decides feasibility; a study of the mean's hashes as
            # before it was a choice
            **(
                {
                    "constraint": "probability",
                    "risk": self.risk,
                    "risk_tolerance": self.risk_tolerance,
                }
                if self.constraint == "probability"
                else {}
            ),
        }
