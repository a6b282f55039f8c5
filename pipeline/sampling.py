"""The uncertainty model (docs/MODEL.md section 7): a case gives some fields of
``solver.Parameters`` a law, and every run of the case draws them, by plain Monte Carlo
(``mc``) or by randomised quasi-Monte Carlo (``rqmc``).

An uncertain field is its nominal value (the design's for k_h1, else ``sweep.fixed`` or
the default) times a standardised multiplier G of mean 1 and coefficient of variation
``cov``, under one of ``LAWS``: ``gamma`` (shape 1/cov^2, scale cov^2: the paper's),
``lognormal``, ``normal`` (truncated to G > 0, every field being positive or
non-negative) or ``uniform`` (on 1 -/+ sqrt(3) cov).  cov = 0 means the constant nominal.

Every draw comes from its own ``numpy.random.SeedSequence(seed, spawn_key=key)`` with
key = (case, variable, sample) and, without common random numbers, the design's flat index.
A sample is then the same whatever block, worker or restart computes it, and, with common
random numbers, sample s uses the same G at every design, so differences between designs
are not Monte Carlo noise.  The case enters the key through a CRC of its name (the paper's
cases through their printed names, ``PAPER_NAMES``), and the variable as its index in
``PAPER_VARIABLES`` or, for any other field, a CRC of its name; so selecting a subset of
cases does not change their samples.  A Gamma draw is numpy's ``Generator.gamma``; any
other law maps one ``Generator.random`` through its inverse CDF.

With RQMC the samples come in replicates of ``points`` (a power of 2): sample s is point
s mod points of replicate s // points.  A replicate is a Sobol net in the case's variables
(``Uncertainty.variables``: the paper's three, then the case's other uncertain fields in
the order of ``solver.FIELDS``), scrambled (Owen's nested scrambling with digital shift,
``scipy.stats.qmc.Sobol``) from ``SeedSequence(seed, spawn_key=(case, replicate))``, and
the design's flat index too without common random numbers; each coordinate u goes through
the law's inverse CDF, G = F^-1(u).  Replicates are independent, and each point of one is
uniform on the cube, so a replicate's mean is an unbiased estimate, and replicate means
are the independent units of every statistic (docs/MODEL.md section 7).  More replicates
extend a study without changing its earlier samples.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from functools import cached_property

import numpy as np

# The paper's uncertain variables, in the order of their draws' keys and of every net's
# first coordinates: a case of the paper draws exactly what it drew before laws were a choice
PAPER_VARIABLES = ("k_i", "c_i", "k_h1")
VARIABLES = PAPER_VARIABLES  # the paper's; a case's own are ``Uncertainty.variables``
SCHEMES = ("rqmc", "mc")
LAWS = ("gamma", "lognormal", "normal", "uniform")
# The paper's cases by their config names, and the names the paper prints them under (with
# dots, which a config key cannot have): the printed names are aliases, and key the draws
PAPER_NAMES = {"all_01": "all_0.1", "kh1_04": "kh1_0.4"}
ALIASES = {printed: name for name, printed in PAPER_NAMES.items()}
# The field a case may not make uncertain: the design's gap (which may be 0)
NOT_UNCERTAIN = ("gap",)
SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class Sampling:
    """How the samples of a study are drawn: ``mc``, each sample its own unit, or ``rqmc``,
    replicates of ``points`` samples, each replicate's mean one unit."""

    scheme: str = "mc"
    points: int = 1

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ValueError(f"sampling must be one of {', '.join(SCHEMES)}; got {self.scheme!r}")
        if self.scheme == "mc" and self.points != 1:
            raise ValueError(f"plain Monte Carlo has 1 point per unit; got {self.points}")
        if self.points < 1 or self.points & (self.points - 1):
            raise ValueError(f"points per replicate must be a power of 2; got {self.points}")


@dataclass(frozen=True)
class Law:
    """The standardised multiplier G of an uncertain field: mean 1 (before a normal's
    truncation at 0) and coefficient of variation ``cov``, under ``law``."""

    law: str = "gamma"
    cov: float = 0.0

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"law must be one of {', '.join(LAWS)}; got {self.law!r}")
        most = 1.0 / SQRT3 if self.law == "uniform" else 1.0
        if not (math.isfinite(self.cov) and 0.0 <= self.cov <= most):
            raise ValueError(f"cov must be >= 0 and <= {most:.4g}; got {self.cov!r}")

    @property
    def random(self) -> bool:
        return self.cov != 0.0

    def dist(self):
        """G as a frozen ``scipy.stats`` distribution (cov > 0)."""
        from scipy import stats

        d = self.cov
        if self.law == "gamma":
            return stats.gamma(1.0 / d**2, scale=d**2)
        if self.law == "lognormal":
            s = math.sqrt(math.log1p(d**2))
            return stats.lognorm(s, scale=math.exp(-0.5 * s**2))
        if self.law == "normal":
            return stats.truncnorm(-1.0 / d, math.inf, loc=1.0, scale=d)
        return stats.uniform(1.0 - SQRT3 * d, 2.0 * SQRT3 * d)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """G = F^-1(u), by the special functions ``dist()``'s ppf uses (scipy.special: a
        worker that draws need not import scipy.stats)."""
        from scipy.special import gammaincinv, ndtr, ndtri

        # a point exactly at 0 would give G = 0 (or below, by rounding): every field must
        # stay positive, so u is kept off 0
        u = np.maximum(np.asarray(u, dtype=np.float64), np.finfo(np.float64).tiny)
        d = self.cov
        if not self.random:
            return np.ones(u.shape)
        if self.law == "uniform":
            return np.maximum(1.0 + SQRT3 * d * (2.0 * u - 1.0), np.finfo(np.float64).tiny)
        if self.law == "gamma":
            return gammaincinv(1.0 / d**2, u) * d**2
        if self.law == "lognormal":
            s = math.sqrt(math.log1p(d**2))
            return np.exp(s * ndtri(u) - 0.5 * s**2)
        below = ndtr(-1.0 / d)  # the parent normal's mass below G = 0, cut away
        return np.maximum(1.0 + d * ndtri(below + u * (1.0 - below)), np.finfo(np.float64).tiny)

    def draw(self, rng: np.random.Generator) -> float:
        """One G from ``rng``: a Gamma draw as numpy makes it, else the inverse CDF of one
        uniform."""
        if self.law == "gamma":
            return rng.gamma(1.0 / self.cov**2, self.cov**2)
        return float(self.ppf(rng.random()))

    def describe(self) -> str:
        return f"{self.law} {self.cov:g}" if self.random else "constant"


CONSTANT = Law()


@dataclass(frozen=True)
class Uncertainty:
    """A case: the laws of its uncertain fields (``solver.Parameters`` names, in the order
    of ``solver.FIELDS``: the configuration checks and orders them), every other field at
    its nominal value."""

    laws: tuple[tuple[str, Law], ...] = ()

    def __post_init__(self) -> None:
        for name, _ in self.laws:
            if name in NOT_UNCERTAIN:
                raise ValueError(f"{name!r} is not a field a case can make uncertain")

    @classmethod
    def of(cls, **laws: Law) -> Uncertainty:
        return cls(tuple(laws.items()))

    @classmethod
    def paper(cls, delta_ki: float = 0.0, delta_ci: float = 0.0, delta_kh1: float = 0.0):
        """A case of the paper: Gamma K_i, C_i and K_h1 of these coefficients of variation."""
        covs = {"k_i": delta_ki, "c_i": delta_ci, "k_h1": delta_kh1}
        return cls.of(**{k: Law(cov=d) for k, d in covs.items() if d})

    def law(self, name: str) -> Law:
        return dict(self.laws).get(name, CONSTANT)

    def delta(self, name: str) -> float:
        """The coefficient of variation of ``name`` (0: at its nominal value)."""
        return self.law(name).cov

    @property
    def random(self) -> bool:
        return any(law.random for _, law in self.laws)

    @cached_property
    def uncertain(self) -> tuple[str, ...]:
        """The fields this case draws, in the order of its laws."""
        return tuple(f for f, law in self.laws if law.random)

    @cached_property
    def variables(self) -> tuple[str, ...]:
        """The coordinates of the case's RQMC nets: the paper's three (drawn or not, so
        that the paper's cases draw what they did), then its other uncertain fields."""
        return PAPER_VARIABLES + tuple(f for f in self.uncertain if f not in PAPER_VARIABLES)

    def describe(self) -> str:
        return ", ".join(f"{f} {self.law(f).describe()}" for f in self.uncertain) or "none"


def case_key(name: str) -> int:
    return zlib.crc32(PAPER_NAMES.get(name, name).encode("utf-8"))


def variable_key(name: str) -> int:
    if name in PAPER_VARIABLES:
        return PAPER_VARIABLES.index(name)
    return zlib.crc32(name.encode("utf-8"))


def standard_draws(
    seed: int,
    case: str,
    variable: str,
    law: Law | float,
    samples: np.ndarray,
    design: np.ndarray | None = None,
    stream: int | None = None,
) -> np.ndarray:
    """G for each entry of ``samples`` (and of ``design``, broadcast with it, when draws
    are not common to all designs); a number for ``law`` is a Gamma law's cov.  A
    ``stream`` is a last element of every key (``draws``)."""
    law = law if isinstance(law, Law) else Law(cov=float(law))
    samples = np.asarray(samples, dtype=np.int64)
    if not law.random:
        shape = (
            samples.shape
            if design is None
            else np.broadcast_shapes(samples.shape, np.shape(design))
        )
        return np.ones(shape)
    base = (case_key(case), variable_key(variable))
    tail = () if stream is None else (int(stream),)
    if design is None:
        keys = [base + (int(s),) + tail for s in samples.ravel()]
        out_shape = samples.shape
    else:
        s_b, d_b = np.broadcast_arrays(samples, np.asarray(design, dtype=np.int64))
        keys = [
            base + (int(s), int(d)) + tail for s, d in zip(s_b.ravel(), d_b.ravel(), strict=True)
        ]
        out_shape = s_b.shape
    out = np.empty(len(keys))
    for i, key in enumerate(keys):
        out[i] = law.draw(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key)))
    return out.reshape(out_shape)


PLAIN = Sampling()  # plain Monte Carlo, the paper's
# The adaptive study's selection stage: draws independent of its screening's (and of every
# grid study's), so that what the screening chose is independent of the data that decides
# among it (docs/ADAPTIVE.md section 7)
SELECT_STREAM = zlib.crc32(b"select")
RESCREEN_STREAM = zlib.crc32(b"rescreen")  # the screening of the refined designs
CONFIRM_STREAM = zlib.crc32(b"confirm")  # the selection among the designs refined last


def _sobol_net(seed: int, key: tuple[int, ...], points: int, dims: int) -> np.ndarray:
    """The scrambled Sobol net of a replicate: (points, dims) uniforms in (0, 1)."""
    from scipy.stats import qmc

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
    return qmc.Sobol(d=dims, scramble=True, rng=rng).random_base2(int(math.log2(points)))


def draws(
    sampling: Sampling,
    seed: int,
    case: str,
    uncertainty: Uncertainty,
    samples: np.ndarray,
    design: np.ndarray | None = None,
    fields: tuple[str, ...] | None = None,
    stream: int | None = None,
) -> dict[str, np.ndarray]:
    """G of each of ``fields`` (default: the case's ``variables``; 1 where the case leaves
    one at its nominal value) for each entry of ``samples`` (and of ``design``, broadcast
    with it, when draws are not common to all designs), under ``sampling``.  ``stream``
    (None: the study's own) keys a stream of draws independent of the study's: the
    adaptive study's selection stage draws its fresh samples from ``SELECT_STREAM``."""
    fields = uncertainty.variables if fields is None else fields
    if sampling.scheme == "mc":
        return {
            v: standard_draws(seed, case, v, uncertainty.law(v), samples, design, stream)
            for v in fields
        }
    samples = np.asarray(samples, dtype=np.int64)
    if design is None:
        s_b, d_b = samples, None
    else:
        s_b, d_b = np.broadcast_arrays(samples, np.asarray(design, dtype=np.int64))
    flat_s = s_b.ravel()
    flat_d = None if d_b is None else d_b.ravel()
    replicate, point = np.divmod(flat_s, sampling.points)
    keys = replicate[:, None] if flat_d is None else np.stack([replicate, flat_d], axis=1)
    coords = uncertainty.variables
    u = np.empty((len(flat_s), len(coords)))
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).ravel()
    for i, key in enumerate(unique):
        at = inverse == i
        tail = () if stream is None else (int(stream),)
        net = _sobol_net(
            seed, (case_key(case), *(int(k) for k in key), *tail), sampling.points, len(coords)
        )
        u[at] = net[point[at]]
    out = {}
    for v in fields:
        law = uncertainty.law(v)
        g = law.ppf(u[:, coords.index(v)]) if law.random else np.ones(len(flat_s))
        out[v] = g.reshape(s_b.shape)
    return out


# --- the nets of a Sobol-index study (pipeline.analysis.sobol_indices) -----------------------

SOBOL_KEY = zlib.crc32(b"sobol")  # its nets' own stream, apart from a study's samples


def columns_of(fields: tuple[str, ...]) -> tuple[str, ...]:
    """The columns of a Sobol-index study of these inputs: A, B, and for each input i the
    matrix A with its column i from B (Saltelli's radial design)."""
    return ("A", "B", *(f"AB:{f}" for f in fields))


def sobol_draws(
    seed: int, case: str, uncertainty: Uncertainty, column: str, samples, points: int
) -> dict[str, np.ndarray]:
    """G of each of the case's uncertain fields for ``samples`` of one column of a
    Sobol-index study.  Sample s is point s mod ``points`` of replicate s // ``points``: a
    scrambled Sobol net of 2d coordinates (d the case's uncertain fields, in their order)
    from ``SeedSequence(seed, spawn_key=(case, replicate, SOBOL_KEY))``, its first d the
    matrix A, its last d the matrix B; column ``AB:f`` is A with f's coordinate from B.
    Each coordinate goes through its law's inverse CDF."""
    fields = uncertainty.uncertain
    d = len(fields)
    samples = np.asarray(samples, dtype=np.int64).ravel()
    replicate, point = np.divmod(samples, points)
    u = np.empty((len(samples), d))
    for r in np.unique(replicate):
        at = replicate == r
        net = _sobol_net(seed, (case_key(case), int(r), SOBOL_KEY), points, 2 * d)
        a, b = net[point[at], :d], net[point[at], d:]
        if column == "A":
            u[at] = a
        elif column == "B":
            u[at] = b
        else:
            i = fields.index(column.removeprefix("AB:"))
            a = a.copy()
            a[:, i] = b[:, i]
            u[at] = a
    return {f: uncertainty.law(f).ppf(u[:, j]) for j, f in enumerate(fields)}


def replicate_means(imp: np.ndarray, elec: np.ndarray, ok: np.ndarray, points: int):
    """The independent units of runs along the last axis: plain draws (``points`` 1) as
    they are; RQMC replicates of ``points`` samples as the means of their OK points, a
    replicate OK when one of its points is (0.0 where none is).  A last replicate short of
    its points is left out.  The one rule of every statistic, on a grid cube
    (``analysis.unit_means``) as in the adaptive procedure."""
    if points == 1:
        return imp, elec, ok
    n = imp.shape[-1] // points
    shape = (*imp.shape[:-1], n, points)
    okr = ok[..., : n * points].reshape(shape)
    count = okr.sum(axis=-1)
    mean = [
        np.where(okr, x[..., : n * points].reshape(shape), 0.0).sum(axis=-1) / np.maximum(count, 1)
        for x in (imp, elec)
    ]
    return mean[0], mean[1], count > 0
