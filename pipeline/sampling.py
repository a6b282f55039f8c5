"""The uncertainty model (docs/MODEL.md section 7): Gamma variables K_i, C_i and K_h1.

With mean mu and coefficient of variation delta, a Gamma variable has shape 1/delta^2 and
scale mu delta^2; delta = 0 means the constant mu.  We draw the standardised variable
G = K / mu (shape 1/delta^2, scale delta^2, mean 1) and multiply by the mean.

Every draw comes from its own ``numpy.random.SeedSequence(seed, spawn_key=key)`` with
key = (case, variable, sample) and, without common random numbers, the design's flat index.
A sample is then the same whatever block, worker or restart computes it, and, with common
random numbers, sample s uses the same G at every design, so differences between designs
are not Monte Carlo noise.  The case enters the key through a CRC of its name, so selecting
a subset of cases does not change their samples.
"""

from __future__ import annotations

import zlib

import numpy as np

VARIABLES = ("k_i", "c_i", "k_h1")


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
