"""The uncertainty model (docs/MODEL.md section 7): Gamma variables K_i, C_i and K_h1,
sampled by plain Monte Carlo (``mc``) or by randomised quasi-Monte Carlo (``rqmc``).

With mean mu and coefficient of variation delta, a Gamma variable has shape 1/delta^2 and
scale mu delta^2; delta = 0 means the constant mu.  We draw the standardised variable
G = K / mu (shape 1/delta^2, scale delta^2, mean 1) and multiply by the mean.

Every draw comes from its own ``numpy.random.SeedSequence(seed, spawn_key=key)`` with
key = (case, variable, sample) and, without common random numbers, the design's flat index.
A sample is then the same whatever block, worker or restart computes it, and, with common
random numbers, sample s uses the same G at every design, so differences between designs
are not Monte Carlo noise.  The case enters the key through a CRC of its name, so selecting
a subset of cases does not change their samples.

With RQMC the samples come in replicates of ``points`` (a power of 2): sample s is point
s mod points of replicate s // points.  A replicate is a Sobol net in the three variables
(in the order of ``VARIABLES``), scrambled (Owen's nested scrambling with digital shift,
``scipy.stats.qmc.Sobol``) from ``SeedSequence(seed, spawn_key=(case, replicate))``, and
the design's flat index too without common random numbers; each coordinate u goes through
the Gamma inverse CDF, G = F^-1(u).  Replicates are independent, and each point of one is
uniform on the cube, so a replicate's mean is an unbiased estimate, and replicate means
are the independent units of every statistic (docs/MODEL.md section 7).  More replicates
extend a study without changing its earlier samples.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

VARIABLES = ("k_i", "c_i", "k_h1")
SCHEMES = ("rqmc", "mc")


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


def case_key(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


def standard_draws(
    seed: int,
    case: str,
    variable: str,
    delta: float,
    samples: np.ndarray,
    design: np.ndarray | None = None,
) -> np.ndarray:
    """G for each entry of ``samples`` (and of ``design``, broadcast with it, when draws
    are not common to all designs)."""
    samples = np.asarray(samples, dtype=np.int64)
    if delta == 0.0:
        shape = (
            samples.shape
            if design is None
            else np.broadcast_shapes(samples.shape, np.shape(design))
        )
        return np.ones(shape)
    shape = 1.0 / delta**2
    scale = delta**2
    base = (case_key(case), VARIABLES.index(variable))
    if design is None:
        keys = [base + (int(s),) for s in samples.ravel()]
        out_shape = samples.shape
    else:
        s_b, d_b = np.broadcast_arrays(samples, np.asarray(design, dtype=np.int64))
        keys = [base + (int(s), int(d)) for s, d in zip(s_b.ravel(), d_b.ravel(), strict=True)]
        out_shape = s_b.shape
    out = np.empty(len(keys))
    for i, key in enumerate(keys):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
        out[i] = rng.gamma(shape, scale)
    return out.reshape(out_shape)


PLAIN = Sampling()  # plain Monte Carlo, the paper's


def _sobol_net(seed: int, key: tuple[int, ...], points: int) -> np.ndarray:
    """The scrambled Sobol net of a replicate: (points, 3) uniforms in (0, 1)."""
    from scipy.stats import qmc

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
    return qmc.Sobol(d=len(VARIABLES), scramble=True, rng=rng).random_base2(int(math.log2(points)))


def _gamma_ppf(u: np.ndarray, delta: float) -> np.ndarray:
    """G = F^-1(u) for the standardised Gamma variable (shape 1/delta^2, scale delta^2)."""
    if delta == 0.0:
        return np.ones(np.shape(u))
    from scipy.stats import gamma

    return gamma.ppf(u, 1.0 / delta**2, scale=delta**2)


def draws(
    sampling: Sampling,
    seed: int,
    case: str,
    deltas,
    samples: np.ndarray,
    design: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """G of every variable for each entry of ``samples`` (and of ``design``, broadcast with
    it, when draws are not common to all designs), under ``sampling``; ``deltas.delta(v)``
    gives each variable's coefficient of variation."""
    if sampling.scheme == "mc":
        return {
            v: standard_draws(seed, case, v, deltas.delta(v), samples, design) for v in VARIABLES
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
    u = np.empty((len(flat_s), len(VARIABLES)))
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).ravel()
    for i, key in enumerate(unique):
        at = inverse == i
        net = _sobol_net(seed, (case_key(case), *(int(k) for k in key)), sampling.points)
        u[at] = net[point[at]]
    return {
        v: _gamma_ppf(u[:, j], deltas.delta(v)).reshape(s_b.shape) for j, v in enumerate(VARIABLES)
    }
