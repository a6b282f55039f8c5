"""The studies' configuration classes, one per kind, with their rules: the grids, the
uncertainty cases and their laws, the sampling, the adaptive procedure's settings, the
bound, the chunks and the limits on sizes."""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from omegaconf import MISSING

import solver

from ..sampling import ALIASES, LAWS, NOT_UNCERTAIN, PLAIN, Law, Sampling, Uncertainty
from ..sampling import SCHEMES as SAMPLINGS
from .rules import (
    ConfigError,
    _closest,
    _count,
    _fail,
    _grid,
    _number,
    _plain_name,
    _ReadOnly,
)

DESIGN_AXES = ("stiffness_ratio", "gap")

CONSTRAINTS = (
    "mean",
    "probability",
)  # what sweep.constraint bounds: E{pi_elec}, or P(pi_elec > c_elec)


# A grid plan's limits (docs/SCALING.md): past them a plan is refused with its figures unless
# sweep.allow_large is set; past the hard limit on blocks the driver cannot hold it at all.
PLAN_RUNS = 1_000_000_000  # about 330 core-hours of the event method, a 90 GB robust cube


PLAN_BLOCKS = 1_000_000  # the driver holds one small record per block (about 0.5 GB here)


HARD_BLOCKS = 10_000_000


MAX_POINTS = 4096  # the points of an RQMC replicate (a Sobol net of 2^12 points)


@dataclass
class Linspace(_ReadOnly):
    """``num`` values from ``start`` to ``stop``, both included (numpy.linspace)."""

    start: float = MISSING
    stop: float = MISSING
    num: int = MISSING

    def __post_init__(self) -> None:
        self._seal()

    def check(self, key: str, unit: str) -> None:
        _number(f"{key}.start", self.start, positive=True, unit=unit)
        _number(f"{key}.stop", self.stop, positive=True, unit=unit)
        _count(f"{key}.num", self.num)
        if self.stop < self.start or (self.num > 1 and self.stop == self.start):
            _fail(
                f"{key}.stop",
                self.stop,
                f"> start ({self.start}) when num > 1, >= start when num = 1",
            )


UNCERTAIN_FIELDS = tuple(f for f in solver.FIELDS if f not in NOT_UNCERTAIN)


MIN_COV = 1e-6  # below it a Gamma's shape 1/cov^2 overflows its draws


_CASE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,63}")


def _law(key: str, raw: Any) -> Law:
    """A law of sweep.cases.<case>.<field> or sweep.uncertain.<field>: {law, cov}."""
    rule = f"a law {{law: {'|'.join(LAWS)}, cov: a coefficient of variation}}"
    if not isinstance(raw, Mapping):
        _fail(key, raw, rule)
    for k, v in raw.items():
        if k not in ("law", "cov"):
            _fail(
                f"{key}.{k}",
                v,
                f"left out: a law has the keys law and cov{_closest(str(k), ('law', 'cov'))}",
            )
    law = raw.get("law", "gamma")
    if law not in LAWS:
        _fail(f"{key}.law", law, f"one of {', '.join(LAWS)}")
    if "cov" not in raw:  # a law named without its spread is a slip, not a constant
        _fail(f"{key}.cov", None, "given with the law (0: the field at its nominal value)")
    cov = _number(f"{key}.cov", raw["cov"])
    if 0.0 < cov < MIN_COV:
        _fail(f"{key}.cov", cov, f"0 or >= {MIN_COV:g} (a smaller spread is no spread)")
    if law == "uniform" and cov > 1.0 / math.sqrt(3.0):
        _fail(f"{key}.cov", cov, "<= 0.577 for a uniform law (1/sqrt(3): its draws stay above 0)")
    if cov > 1.0:
        # beyond 1 a Gamma's draws pile up at 0 (a zero stiffness), a normal's truncation
        # takes a sixth of its mass: the rule is 0 <= cov <= 1
        _fail(f"{key}.cov", cov, "<= 1 (a coefficient of variation)")
    return Law(law, cov)


def _laws(key: str, raw: Any) -> dict[str, Law]:
    """{field: law} of a case or of sweep.uncertain, each field one of solver.Parameters'."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        _fail(
            key,
            raw,
            "a mapping of solver.Parameters fields to laws, such as {r: {law: normal, cov: 0.05}}",
        )
    out = {}
    for name, law in raw.items():
        if name in NOT_UNCERTAIN:
            _fail(
                f"{key}.{name}", law, "left out: the gap is a design variable, not an uncertain one"
            )
        if name not in solver.FIELDS:
            _fail(
                f"{key}.{name}",
                law,
                f"a solver.Parameters field ({', '.join(UNCERTAIN_FIELDS)})"
                + _closest(str(name), solver.FIELDS),
            )
        out[name] = _law(f"{key}.{name}", law)
    return out


@dataclass
class SweepConf(_ReadOnly):
    """What every study computes over: the design grid (the starting grid of an adaptive
    study), the fixed parameters and the chunks.  Each kind of study has its own subclass
    (``RobustSweep``, ``SensitivitySweep``, ``AdaptiveSweep``) with its own fields and
    rules; ``load`` chooses it from ``kind`` (the study registry's ``SWEEPS``)."""

    DIMS: ClassVar[tuple[str, ...]] = ()  # the cube's dimensions, in order
    LEFT_TO_THE_SWEEP: ClassVar[tuple[str, ...]] = ()  # fields that may not be fixed
    WHY_NOT_FIXED: ClassVar[str] = ""
    # the version of its kind's cube format (``store.format_of``), and the first versions
    # whose root attributes are sealed and whose arrays' metadata is (older cubes are refused
    # as earlier formats).  v4: each case's laws as cov_<field> and law_<field> (v3: the kind
    # in the format, every chunk checksummed); v5: the root attributes sealed; v6: the
    # arrays' metadata sealed (the root's ``layout``)
    FORMAT: ClassVar[int] = 6
    SEALED_SINCE: ClassVar[int] = 5
    LAYOUT_SINCE: ClassVar[int] = 6

    name: str = MISSING
    kind: str = MISSING  # a kind of the study registry (pipeline.studies.registry.SWEEPS)
    stiffness_ratio: list[float] = MISSING  # k_h1/m_h, rad^2/s^2
    gap: list[float] = MISSING  # g, m
    # fixed physical parameters (solver.Parameters fields) for every run of the sweep
    fixed: dict[str, float] = field(default_factory=dict)
    # chunk (and task) size along each dimension of the cube
    chunks: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _plain_name("sweep.name", self.name)
        _grid("sweep.stiffness_ratio", self.stiffness_ratio, positive=True, unit="rad^2/s^2")
        _grid("sweep.gap", self.gap, positive=False, unit="m")
        for name, value in self.fixed.items():
            if name not in solver.FIELDS:
                _fail(
                    f"sweep.fixed.{name}",
                    value,
                    f"a solver.Parameters field ({', '.join(solver.FIELDS)})",
                )
            try:
                solver.Parameters(**{name: value})
            except ValueError as exc:
                raise ConfigError(f"sweep.fixed.{name}: {exc}") from None
        for k in self.LEFT_TO_THE_SWEEP:
            if k in self.fixed:
                _fail(f"sweep.fixed.{k}", self.fixed[k], self.WHY_NOT_FIXED)
        for dim, size in self.chunks.items():
            if dim not in self.dims:
                _fail(
                    f"sweep.chunks.{dim}", size, f"a chunk size for one of {', '.join(self.dims)}"
                )
            _count(f"sweep.chunks.{dim}", size)
        self._check()
        self._seal()

    def _check(self) -> None:
        """The kind's own rules."""

    @property
    def dims(self) -> tuple[str, ...]:
        """The cube's dimensions, in order."""
        return self.DIMS

    @property
    def base(self) -> solver.Parameters:
        """The parameters every run starts from: the defaults with ``fixed`` applied."""
        return solver.Parameters(**self.fixed)

    def resolved(self) -> dict[str, Any]:
        """What of the sweep determines the cube's values, as plain data (see
        ``result_config``)."""
        return {
            "kind": self.kind,
            "stiffness_ratio": [float(x) for x in self.stiffness_ratio],
            "gap": [float(x) for x in self.gap],
            "chunks": {d: int(self.chunks.get(d, 0)) for d in self.dims},
            "fixed": dataclasses.asdict(self.base),
            **self._resolved(),
        }

    def _resolved(self) -> dict[str, Any]:
        """The kind's own part of ``resolved``."""
        return {}


class _GridSize:
    """A grid plan's size by arithmetic, and its limits (docs/SCALING.md)."""

    CELL_BYTES: ClassVar[int] = 0  # the cube's bytes per cell, uncompressed

    def _shape(self) -> tuple[list[int], int]:
        raise NotImplementedError

    def _blocks(self, chunk: list[int], grid: list[int]) -> int:
        return math.prod(grid)

    def size(self) -> tuple[int, int, int]:
        """A grid plan's (runs, blocks, cells), by arithmetic: nothing is allocated."""
        shape, runs = self._shape()
        chunk = [min(int(self.chunks.get(d, n)), n) for d, n in zip(self.dims, shape, strict=True)]
        grid = [-(-n // c) for n, c in zip(shape, chunk, strict=True)]
        return runs, self._blocks(chunk, grid), math.prod(shape)

    def _check_size(self) -> None:
        runs, blocks, cells = self.size()
        figures = (
            f"{runs:,} runs in {blocks:,} blocks, a cube of about "
            f"{cells * self.CELL_BYTES / 1e9:,.1f} GB uncompressed"
        )
        if blocks > HARD_BLOCKS:
            _fail(
                "sweep.chunks",
                dict(self.chunks),
                f"large enough for at most {HARD_BLOCKS:,} blocks (the plan has {figures}; "
                "a block is a chunk of the cube: enlarge them)",
            )
        if (runs > PLAN_RUNS or blocks > PLAN_BLOCKS) and not self.allow_large:
            raise ConfigError(
                f"`sweep` plans {figures}, beyond the limits of {PLAN_RUNS:,} runs and "
                f"{PLAN_BLOCKS:,} blocks (docs/SCALING.md); reduce it (sweep.samples, the "
                "grids), enlarge sweep.chunks, or set sweep.allow_large=true to run it anyway"
            )


@dataclass
class UncertainSweep(SweepConf):
    """A study of designs under uncertainty (robust, adaptive): the uncertainty cases, the
    sampling, and the bound on E{pi_elec}."""

    LEFT_TO_THE_SWEEP: ClassVar[tuple[str, ...]] = ("k_h1", "gap")
    WHY_NOT_FIXED: ClassVar[str] = "left to the sweep (it is a design variable)"

    # the uncertainty cases: name -> {field: {law, cov}} (docs/MODEL.md section 7); a field
    # a case leaves out is at its nominal value (sweep.fixed, or the default)
    cases: dict[str, Any] = field(default_factory=dict)
    uncertain: dict[str, Any] = field(default_factory=dict)  # laws every case has too
    select: list[str] | None = None  # the cases to compute, in order; null: every case
    samples: int = 100  # per design (an adaptive study: the grid study it is set beside)
    seed: int = 0
    common_random_numbers: bool = True
    c_elec: float = 6.0  # W, the bound on E{pi_elec}
    # mean: E{pi_elec} <= c_elec; probability: P(pi_elec > c_elec) <= risk (a chance
    # constraint, as a motor's rating is)
    constraint: str = "mean"
    risk: float = 0.05
    sampling: str = "mc"  # mc: plain draws; rqmc: replicates of scrambled Sobol nets
    points: int = 16  # rqmc: the points of a replicate (a power of 2)

    def _check(self) -> None:
        if self.constraint not in CONSTRAINTS:
            _fail("sweep.constraint", self.constraint, f"one of {', '.join(CONSTRAINTS)}")
        if (
            isinstance(self.risk, bool)
            or not isinstance(self.risk, (int, float))
            or not 0.0 < self.risk < 1.0
        ):
            _fail("sweep.risk", self.risk, "a probability > 0 and < 1")
        _count("sweep.samples", self.samples)
        _count("sweep.seed", self.seed, minimum=0)
        if self.sampling not in SAMPLINGS:
            _fail("sweep.sampling", self.sampling, f"one of {', '.join(SAMPLINGS)}")
        if self.sampling == "rqmc":
            if _count("sweep.points", self.points, minimum=2) & (self.points - 1):
                _fail("sweep.points", self.points, "a power of 2 (the points of a Sobol net)")
            if self.points > MAX_POINTS:
                _fail("sweep.points", self.points, f"<= {MAX_POINTS}")
        _number("sweep.c_elec", self.c_elec, positive=True, unit="W")
        if not isinstance(self.cases, Mapping):
            _fail(
                "sweep.cases",
                self.cases,
                "the table of uncertainty cases, {name: {field: {law, cov}}} (to compute some "
                "of them, name them in sweep.select, as in sweep.select=[ki_ci,kh1_04])",
            )
        shared = _laws("sweep.uncertain", self.uncertain)
        table: dict[str, Uncertainty] = {}
        for name, laws in self.cases.items():
            key = f"sweep.cases.{name}"
            if name in ALIASES:
                _fail(
                    "sweep.cases", name, f"a config key: the paper's {name!r} is {ALIASES[name]!r}"
                )
            if not isinstance(name, str) or not _CASE_NAME.fullmatch(name):
                _fail(
                    "sweep.cases",
                    name,
                    "a case name of up to 64 letters, digits, '_' and '-', starting with a "
                    "letter or '_' (a config key)",
                )
            merged = {**shared, **_laws(key, laws)}
            table[name] = Uncertainty(
                tuple((f, merged[f]) for f in solver.FIELDS if f in merged and merged[f].random)
            )
            for f, law in merged.items():
                if law.random and getattr(self.base, f) == 0.0:
                    _fail(
                        f"{key}.{f}.cov" if f in (laws or {}) else f"sweep.uncertain.{f}.cov",
                        law.cov,
                        f"0: the nominal {f} is 0 (a law multiplies it; set sweep.fixed.{f})",
                    )
        if not table:
            _fail("sweep.cases", dict(self.cases), "a table of at least one case")
        if self.select is None:
            selected = list(table)
        else:
            if not isinstance(self.select, list) or not self.select:
                _fail(
                    "sweep.select",
                    self.select,
                    "a non-empty list of case names, or null for every case",
                )
            selected = [ALIASES.get(str(c), str(c)) for c in self.select]
            for c in selected:
                if c not in table:
                    _fail(
                        "sweep.select",
                        c,
                        f"a case of sweep.cases ({', '.join(table)}){_closest(c, table)}",
                    )
            if len(set(selected)) != len(selected):
                _fail("sweep.select", self.select, "a list without repeated names")
        object.__setattr__(self, "_table", table)
        object.__setattr__(self, "_selected", tuple(selected))

    @property
    def case_table(self) -> dict[str, Uncertainty]:
        """Every case of ``sweep.cases`` (with ``sweep.uncertain``'s laws), by name."""
        return self._table  # type: ignore[attr-defined]

    @property
    def selected(self) -> tuple[str, ...]:
        """The names of the cases computed, in the cube's order."""
        return self._selected  # type: ignore[attr-defined]

    @property
    def uncertain_fields(self) -> tuple[str, ...]:
        """Every field some selected case draws, in the order of solver.FIELDS."""
        drawn = {f for c in self.selected for f in self.case_table[c].uncertain}
        return tuple(f for f in solver.FIELDS if f in drawn)

    @property
    def bound(self) -> str:
        """The bound on the electric power, as the reports write it."""
        if self.constraint == "probability":
            return f"P(pi_elec > {self.c_elec:g} W) <= {self.risk:g}"
        return f"E{{pi_elec}} <= {self.c_elec:g} W"

    def grid_runs(self, case: str) -> int:
        """The runs a grid study of the starting designs takes for ``case``: every design
        at ``samples`` samples, or at one if the case has no uncertainty (what an adaptive
        study's runs are set beside)."""
        designs = len(self.stiffness_ratio) * len(self.gap)
        return designs * (self.samples if self.case_table[case].random else 1)

    def selected_cases(self) -> dict[str, Uncertainty]:
        """The selected cases, in the order of ``selected``."""
        return {c: self.case_table[c] for c in self.selected}

    @property
    def sampler(self) -> Sampling:
        """How the samples are drawn (``pipeline.sampling``)."""
        if self.sampling == "mc":
            return PLAIN
        return Sampling(self.sampling, self.points)

    def _resolved(self) -> dict[str, Any]:
        # plain draws add nothing: a plain-Monte-Carlo study hashes as before sampling was
        # a choice
        drawn = {} if self.sampling == "mc" else {"sampling": self.sampling, "points": self.points}
        return {
            "cases": {
                c: {f: dataclasses.asdict(v.law(f)) for f in v.uncertain}
                for c, v in self.selected_cases().items()
            },
            "case_order": list(self.selected),  # the cube's case axis: its order matters
            "seed": self.seed,
            **drawn,
        }
