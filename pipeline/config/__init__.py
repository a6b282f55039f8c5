"""The configuration: its schema and its value rules are one set of dataclasses.

Hydra composes ``conf/`` against these dataclasses, which checks the types and refuses
unknown keys.  ``load`` then turns the composed configuration (or any plain mapping of the
same shape) into instances of them, once, at the entry point; each dataclass checks its own
values in ``__post_init__`` and raises ``ConfigError`` naming the key, the value and the
rule.  Both happen before any store is touched or any worker starts.  Past ``load`` the
layers pass typed objects: a ``Config`` to the entry point, a ``SweepConf`` to planning, a
frozen ``solver.SolverSpec`` (``Config.spec``: the solver's settings and the model's
switches, resolved once) to the executors.
Nothing of Hydra or OmegaConf reaches the workers.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, ClassVar

from omegaconf import MISSING

import solver

from .provenance import config_hash
from .sampling import ALIASES, LAWS, NOT_UNCERTAIN, PLAIN, Law, Sampling, Uncertainty
from .sampling import SCHEMES as SAMPLINGS
from .selection import CONSTRAINTS

CLUSTER_KINDS = ("local", "address", "slurm", "serial")
ACTIONS = ("run", "report", "export")
EXPORT_FORMATS = ("csv", "parquet")  # action=export (pipeline/export.py)
DESIGN_AXES = ("stiffness_ratio", "gap")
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
# A grid plan's limits (docs/SCALING.md): past them a plan is refused with its figures unless
# sweep.allow_large is set; past the hard limit on blocks the driver cannot hold it at all.
PLAN_RUNS = 1_000_000_000  # about 330 core-hours of the event method, a 90 GB robust cube
PLAN_BLOCKS = 1_000_000  # the driver holds one small record per block (about 0.5 GB here)
HARD_BLOCKS = 10_000_000
MAX_POINTS = 4096  # the points of an RQMC replicate (a Sobol net of 2^12 points)
MAX_REFINE_LEVELS = 6  # 1/64 of the starting spacing; each level quadruples the lattice
MAX_LOOKS = 100  # looks a stage may spend its alpha over
# The options a SolverConf can set, per method, as the solver defines them (null takes the
# solver's default, which lives only in solver.EVENT_OPTIONS / solver.PAPER_OPTIONS).  The
# energy audit is for single runs only (solver.simulate), never a sweep's.
_METHOD_OPTIONS = {
    method: tuple(k for k in solver.method_options(method) if k != "audit")
    for method in solver.METHODS
}


# A Dask scheduler address: SCHEME://HOST:PORT (HOST a name, an IPv4 or a [IPv6] address).
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[\w.-]+):\d{1,5}")


class ConfigError(ValueError):
    """A configuration value breaks a rule; the message names the key, value and rule."""


# --- value rules -----------------------------------------------------------------------------


def _fail(key: str, value: Any, rule: str) -> None:
    raise ConfigError(f"`{key}` must be {rule}; got {value!r}")


def _number(key: str, value: Any, *, positive: bool = False, unit: str = "") -> float:
    u = f" {unit}" if unit else ""
    rule = f"finite and > 0{u}" if positive else f"finite and >= 0{u}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(key, value, f"a number, {rule}")
    if not math.isfinite(value) or (value <= 0 if positive else value < 0):
        _fail(key, value, rule)
    return float(value)


def _grid(key: str, values: Any, *, positive: bool, unit: str) -> list[float]:
    if not isinstance(values, list) or not values:
        _fail(key, values, "a non-empty list of numbers")
    out = [_number(f"{key}[{i}]", v, positive=positive, unit=unit) for i, v in enumerate(values)]
    if len(set(out)) != len(out):
        _fail(key, values, "a list without repeated values")
    return out


def _plain_name(key: str, value: Any) -> None:
    """A name that becomes a file name: letters, digits, ``-``, ``_`` and ``.``, no path."""
    if not isinstance(value, str) or not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}", value):
        _fail(
            key,
            value,
            "a plain name of up to 64 letters, digits, '_', '-' and '.', not starting with "
            "'.' or '-' (it names the store's file; set `store` to put it elsewhere)",
        )


def _text(key: str, value: Any) -> None:
    """Text that reaches a shell script or a command line: no control characters (a newline
    would start a line of its own in the job script)."""
    if value is not None and re.search(r"[\x00-\x1f\x7f]", str(value)):
        _fail(key, value, "text without control characters (newlines, tabs, escapes)")


def _path(key: str, value: Any) -> None:
    """A path or URL the user gives: not empty (null takes the default), no control
    characters."""
    if value is not None and not str(value).strip():
        _fail(key, value, "a path or URL, or null for the default (an empty value is neither)")
    _text(key, value)


# The dashboard's address: HOST:PORT, or :PORT or PORT alone (both on every interface; 0 for
# any free port).
_DASHBOARD = re.compile(r"(?:(?:\[[0-9A-Fa-f:.]+\]|[\w.-]+)?:)?\d{1,5}")


_TIME_RULE = "a SLURM time: MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS"


def slurm_seconds(text: str) -> int | None:
    """Seconds of a SLURM time limit (``sbatch --time``'s formats), or None if it is not
    one."""
    m = re.fullmatch(r"(?:(\d+)-)?(\d+)(?::(\d+))?(?::(\d+))?", str(text).strip())
    if m is None:
        return None
    days, a, b, c = (int(g) if g is not None else None for g in m.groups())
    if days is None:  # M, M:S, H:M:S
        h, mi, s = (0, a, b or 0) if c is None else (a, b, c)
    else:  # D-H, D-H:M, D-H:M:S
        h, mi, s = a, b or 0, c or 0
    return (((days or 0) * 24 + h) * 60 + mi) * 60 + s


INT64_MAX = 2**63 - 1  # every count is stored, or reaches the kernels, as an int64


def _count(key: str, value: Any, minimum: int = 1, maximum: int = INT64_MAX) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        most = "2**63 - 1" if maximum == INT64_MAX else str(maximum)
        _fail(key, value, f"an integer >= {minimum} and <= {most}")
    return value


# A local cluster's workers are processes of this machine: more than this many per core
# only share the cores (and each takes its memory)
WORKERS_PER_CORE = 8


# --- the schema ------------------------------------------------------------------------------


class _ReadOnly:
    """Read-only once built and checked: a value changed afterwards would bypass its rule
    and disagree with what was resolved from it (``Config.spec``, the hash).  Make a
    changed copy with ``dataclasses.replace``, which checks it anew."""

    def _seal(self) -> None:
        object.__setattr__(self, "_sealed", True)

    def __setattr__(self, name: str, value: Any) -> None:
        if self.__dict__.get("_sealed"):
            raise dataclasses.FrozenInstanceError(
                f"the configuration is read-only once loaded; use dataclasses.replace to "
                f"change `{name}`"
            )
        object.__setattr__(self, name, value)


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


def _closest(word: str, names) -> str:
    close = difflib.get_close_matches(word, list(names), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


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
    rules; ``load`` chooses it from ``kind`` (``SWEEPS``)."""

    DIMS: ClassVar[tuple[str, ...]] = ()  # the cube's dimensions, in order
    LEFT_TO_THE_SWEEP: ClassVar[tuple[str, ...]] = ()  # fields that may not be fixed
    WHY_NOT_FIXED: ClassVar[str] = ""

    name: str = MISSING
    kind: str = MISSING  # robust | sensitivity | adaptive (SWEEPS)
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


@dataclass
class AdaptiveSweep(UncertainSweep):
    """The adaptive robust optimisation (docs/ADAPTIVE.md): the starting grid is
    stiffness_ratio x gap, refined around the survivors within ``box``."""

    DIMS: ClassVar[tuple[str, ...]] = ("case", "design", "sample")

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


@dataclass
class SobolSweep(_GridSize, UncertainSweep):
    """Sobol indices of the uncertain inputs (docs/MODEL.md section 7): at one design per
    case, first-order and total indices of pi_imp and pi_elec, from replicates of
    scrambled Sobol nets in Saltelli's radial design (columns A, B and one per input)."""

    DIMS: ClassVar[tuple[str, ...]] = ("case", "column", "sample")
    CELL_BYTES: ClassVar[int] = 69

    kind: str = "sobol"
    # case -> [k_h1/m_h, g]; a case left out takes its optimum from an adaptive cube
    # (optimum_from, or the newest finished one in results/ with the same case and solver)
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
SWEEPS: dict[str, type[SweepConf]] = {
    c.kind: c  # type: ignore[misc] - each class's default kind
    for c in (RobustSweep, SensitivitySweep, AdaptiveSweep, SobolSweep)
}


@dataclass
class SolverConf(_ReadOnly):
    """How each run is solved.  An option left null takes the solver's default."""

    method: str = "event"
    T: float = 10.0  # s
    impact_power: str = "penetration"
    integrator: str | None = None  # event: dopri5 (default) | ark548
    rtol: float | None = None  # event
    max_steps: int | None = None
    max_switches: int | None = None  # event
    max_step: float | None = None  # event, s
    dt_free: float | None = None  # paper_rk4, s
    dt_impact: float | None = None  # paper_rk4, s
    approach: float | None = None  # paper_rk4, m

    def __post_init__(self) -> None:
        if self.method not in solver.METHODS:
            _fail("solver.method", self.method, f"one of {', '.join(solver.METHODS)}")
        own = _METHOD_OPTIONS[self.method]
        for names in _METHOD_OPTIONS.values():
            for k in names:
                if getattr(self, k) is not None and k not in own:
                    takes = ", ".join(own)
                    _fail(
                        f"solver.{k}",
                        getattr(self, k),
                        f"unset for method {self.method!r} (it takes {takes})",
                    )
        self.resolve(None)  # validated here, once
        self._seal()

    def resolve(self, model: dict[str, str] | None) -> solver.SolverSpec:
        """The settings resolved by the solver, defaults filled in, with the model's
        switches: what every run uses (``Config.spec``)."""
        options = {k: getattr(self, k) for k in _METHOD_OPTIONS[self.method]}
        options = {k: v for k, v in options.items() if v is not None}
        try:
            return solver.solver_spec(
                self.method, self.impact_power, self.T, model=model, **options
            )
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"solver: {exc}") from None


@dataclass
class ModelConf(_ReadOnly):
    """Which form of the model: each switch selects the corrected form or one the paper
    prints (docs/MODEL.md section 3; ``solver.MODEL_SWITCHES``)."""

    rail_friction: str = "dissipative"  # dissipative | printed (eq. 11 as printed)
    contact_velocity: str = "exact"  # exact | printed (eq. 13's velocity decides contact)

    def __post_init__(self) -> None:
        for name, choices in solver.MODEL_SWITCHES.items():
            if getattr(self, name) not in choices:
                _fail(f"model.{name}", getattr(self, name), f"one of {', '.join(choices)}")
        self._seal()

    def as_dict(self) -> dict[str, str]:
        return {name: getattr(self, name) for name in solver.MODEL_SWITCHES}


@dataclass
class ClusterConf(_ReadOnly):
    """Where the tasks run."""

    kind: str = "local"  # local | address | slurm | serial (no Dask, in this process)
    n_workers: int | None = None  # local: default one per core; slurm: number of jobs
    address: str | None = None  # address: tcp://HOST:PORT of a running dask scheduler
    # address and slurm: how long to wait (s) to reach the scheduler, then for its first
    # worker, before stopping with an error (a scheduler with no workers waits forever)
    worker_timeout: float = 60.0
    # where the dashboard listens: loopback by default (an SSH tunnel reaches it); ":8787"
    # opens it on every interface; null starts none (docs/OPERATIONS.md)
    dashboard_address: str | None = "127.0.0.1:8787"
    # slurm (dask_jobqueue.SLURMCluster)
    queue: str | None = None
    account: str | None = None
    cores: int = 1
    processes: int = 1
    memory: str = "4GB"
    walltime: str = "01:00:00"
    # how long each worker runs before it leaves its job, so that it leaves on its own and
    # not when SLURM kills the job: null is the walltime less a margin (a tenth of it, 20 s
    # to 10 min); 0 keeps it until the job ends.  Ended jobs are replaced meanwhile.
    lifetime: str | None = None
    interface: str | None = None  # network interface of scheduler and workers: ib0, lo
    job_extra_directives: list[str] = field(default_factory=list)
    # slurm: TLS between scheduler, workers and client, with self-signed certificates made
    # for the run and written for the workers to tls_dir, which their nodes must see
    tls: bool = False
    tls_dir: str = "~/.cache/vibro-rdo/tls"
    dry_run: bool = False  # print the job script and exit

    def __post_init__(self) -> None:
        if self.kind not in CLUSTER_KINDS:
            _fail("cluster.kind", self.kind, f"one of {', '.join(CLUSTER_KINDS)}")
        if self.n_workers is not None:
            _count("cluster.n_workers", self.n_workers)
            cores = os.cpu_count() or 1
            if self.kind == "local" and self.n_workers > WORKERS_PER_CORE * cores:
                _fail(
                    "cluster.n_workers",
                    self.n_workers,
                    f"at most {WORKERS_PER_CORE * cores} for a local cluster "
                    f"({WORKERS_PER_CORE} worker processes per core of this machine's {cores})",
                )
        if self.kind == "address" and not self.address:
            _fail("cluster.address", self.address, "tcp://HOST:PORT of a running dask scheduler")
        if self.address is not None and not _ADDRESS.fullmatch(str(self.address)):
            _fail(
                "cluster.address",
                self.address,
                "SCHEME://HOST:PORT of a running dask scheduler (e.g. tcp://10.0.0.5:8786; "
                "scheme tcp, tls, ucx, ws or wss)",
            )
        _count("cluster.cores", self.cores)
        _count("cluster.processes", self.processes)
        d = self.dashboard_address
        if d is not None and not (
            _DASHBOARD.fullmatch(str(d)) and int(re.split(r"[:\]]", str(d))[-1]) <= 65535
        ):
            _fail(
                "cluster.dashboard_address",
                d,
                "HOST:PORT, or :PORT or PORT (these two on every interface), with PORT in "
                "0..65535 (0: any free port), or null for no dashboard",
            )
        if self.tls and self.kind != "slurm":
            _fail(
                "cluster.tls",
                self.tls,
                "false except with cluster=slurm (a local cluster stays on loopback; for a "
                "scheduler of your own, start it with TLS and give its tls:// address)",
            )
        _path("cluster.tls_dir", self.tls_dir)
        for key in ("queue", "account", "interface", "memory", "walltime", "lifetime"):
            _text(f"cluster.{key}", getattr(self, key))
        if not isinstance(self.job_extra_directives, list):
            _fail("cluster.job_extra_directives", self.job_extra_directives, "a list of text")
        for i, line in enumerate(self.job_extra_directives):
            _text(f"cluster.job_extra_directives[{i}]", line)
        t = self.worker_timeout
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t <= 3600:
            _fail("cluster.worker_timeout", t, "a number of seconds in (0, 3600]")
        self.worker_timeout = float(t)
        if not re.fullmatch(r"\d+(\.\d+)?\s*([kmgtp]i?)?b?", str(self.memory).strip(), re.I):
            _fail("cluster.memory", self.memory, "a size such as 4GB, 500MB or 2GiB")
        if not (wall := slurm_seconds(self.walltime)):
            _fail("cluster.walltime", self.walltime, f"{_TIME_RULE}, above 0")
        if self.lifetime is not None:
            life = slurm_seconds(self.lifetime)
            if life is None or life >= wall:
                _fail(
                    "cluster.lifetime",
                    self.lifetime,
                    f"null, 0 or {_TIME_RULE}, below `cluster.walltime` {self.walltime!r}",
                )
        self._seal()

    def worker_lifetime(self) -> tuple[int, int] | None:
        """(lifetime, stagger) in seconds for each worker of a SLURM job, or None to keep
        it until the job ends.  A worker leaves at lifetime +/- stagger: at most a quarter
        of the way into the margin left before the walltime."""
        wall = slurm_seconds(self.walltime) or 0
        if self.lifetime is None:
            margin = min(max(wall // 10, min(20, wall // 2)), 600)
        else:
            life = slurm_seconds(self.lifetime) or 0
            if life == 0:
                return None
            margin = wall - life
        return wall - margin, min(margin, wall - margin) // 4


@dataclass
class Config(_ReadOnly):
    """The whole job."""

    sweep: SweepConf = MISSING
    solver: SolverConf = MISSING
    cluster: ClusterConf = MISSING
    model: ModelConf = field(default_factory=ModelConf)
    store: str | None = None  # local path or fsspec URL; null -> results/<sweep>-<hash>.zarr
    overwrite: bool = False
    progress: bool = True
    action: str = "run"  # run | report | export
    report: bool = True  # the main job writes a report at its end
    report_dir: str | None = None
    format: str = "csv"  # action=export: csv | parquet
    export_path: str | None = None  # action=export: null -> beside the store, as <store>.<format>

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            _fail("action", self.action, f"one of {', '.join(ACTIONS)}")
        _path("store", self.store)
        _path("report_dir", self.report_dir)
        if self.format not in EXPORT_FORMATS:
            _fail("format", self.format, f"one of {', '.join(EXPORT_FORMATS)}")
        if self.action == "export" and self.format == "parquet":
            import importlib.util

            if importlib.util.find_spec("pyarrow") is None:
                _fail(
                    "format",
                    self.format,
                    "csv without pyarrow (parquet needs it: pip install -e '.[parquet]')",
                )
        _path("export_path", self.export_path)
        _ = self.spec  # resolved once, here
        # the steps no run of the sweep can take: its parameters, at its softest suspension
        # (the longest period, so the most lenient bound on T)
        base = self.sweep.base
        softest = dataclasses.replace(base, k_h1=min(self.sweep.stiffness_ratio) * base.m_h)
        try:
            solver.check_steps(self.spec, softest)
        except ValueError as exc:
            raise ConfigError(re.sub(r"`(\w+)`", r"`solver.\1`", str(exc))) from None
        self._seal()

    @cached_property
    def spec(self) -> solver.SolverSpec:
        """The solver's settings and the model's switches, resolved: what every run uses."""
        return self.solver.resolve(self.model.as_dict())

    def store_path(self) -> str:
        """``store``, or results/<sweep>-<hash>.zarr: the same command finds the same store
        (and resumes); a changed configuration gets a store of its own."""
        name = f"{self.sweep.name}-{config_hash(self)[:10]}.zarr"
        return self.store or str(Path("results") / name)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (what a cube records as its configuration).  The cases computed are
        named in order (``sweep.select``): a mapping's order does not survive every JSON
        writer."""
        out = dataclasses.asdict(self)
        if isinstance(self.sweep, UncertainSweep):
            out["sweep"]["select"] = list(self.sweep.selected)
        return out


def register() -> None:
    """Put the schema in Hydra's ConfigStore: ``schema`` (conf/config.yaml loads it) and
    each kind's sweep schema as ``sweep/<kind>_schema`` (conf/sweep/<kind>.yaml loads it),
    so that Hydra refuses a key the kind does not have."""
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    store = ConfigStore.instance()
    store.store(name="schema", node=Config)
    for kind, cls in SWEEPS.items():
        node = OmegaConf.structured(cls)
        if issubclass(cls, UncertainSweep):
            # a case of one's own, and a law of one's own, are set from the command line
            # without Hydra's `+`: sweep.cases.mine.r.cov=0.05 (the laws are checked by
            # UncertainSweep)
            for key in ("cases", "uncertain", "designs"):
                if key in node:
                    OmegaConf.set_struct(node[key], False)
        store.store(group="sweep", name=f"{kind}_schema", node=node)


def sweep_class(cfg: Any) -> type[SweepConf]:
    """The configuration class of a composed configuration's (or a mapping's) sweep, chosen
    by its ``kind``; ``ConfigError`` if it names no kind of study."""
    sweep = cfg.get("sweep") if hasattr(cfg, "get") else None
    kind = sweep.get("kind", MISSING) if hasattr(sweep, "get") else MISSING
    if kind not in SWEEPS:
        _fail("sweep.kind", kind, f"one of {', '.join(SWEEPS)}")
    return SWEEPS[kind]


def load(cfg: Any) -> Config:
    """A composed configuration (an OmegaConf ``DictConfig``) or a plain mapping of the same
    shape, as a validated ``Config``.  Raises ``ConfigError`` for a bad value; for a key
    the schema does not know or a value of the wrong type, ``ConfigError`` too (Hydra
    reports those at composition already)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if isinstance(cfg, Config):
        return cfg
    try:
        if OmegaConf.is_config(cfg):
            # as plain data: a key Hydra let in with `+` must meet the schema here too
            cfg = OmegaConf.to_container(cfg, resolve=True)
        schema = OmegaConf.merge(
            OmegaConf.structured(Config), {"sweep": OmegaConf.structured(sweep_class(cfg))}
        )
        merged = OmegaConf.merge(schema, cfg)
        OmegaConf.resolve(merged)
        out = OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None)
        where = f"`{key}`: " if key else ""
        raise ConfigError(f"{where}{str(exc).splitlines()[0]}") from None
    assert isinstance(out, Config)
    return out


def load_recorded(raw: dict[str, Any]) -> Config:
    """The configuration a cube records (its ``config`` attribute, as plain data), typed.
    A cube made before each kind of study had its own class records the fields of every
    kind; the ones its kind does not have are left out (they had their defaults and
    decided nothing)."""
    raw = dict(raw)
    sweep = dict(raw.get("sweep") or {})
    known = {f.name for f in dataclasses.fields(sweep_class(raw))}
    raw["sweep"] = {k: v for k, v in sweep.items() if k in known}
    return load(raw)
