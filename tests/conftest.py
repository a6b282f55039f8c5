"""Shared fixtures.  The numba kernels compile once per session (and load from the on-disk
cache after the first session), on the first call below.  Under pytest-xdist the workers
take turns, by a file lock beside the cache: the first compiles, the others load what it
cached (numba's cache is not safe against processes compiling the same kernel at once)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from pathlib import Path

import pytest

import solver
from solver import _cache

# docs/MODEL.md section 9: (k_h1/m_h, g, pi_imp W, pi_elec W, impacts, sliding phases, slide s)
REFERENCE_ROWS = [
    (1485.0, 0.010, 3667.676, 3.383125, 59, 0, 0.0),
    (1580.0, 0.011, 3595.536, 3.345681, 59, 0, 0.0),
    (2788.0, 0.008, 3147.669, 3.158372, 60, 60, 1.2770),
    (3830.0, 0.006, 2617.267, 2.888043, 121, 61, 2.0151),
]

# Short-horizon cases (T = 0.5 s) that exercise each regime.
NO_IMPACT = solver.Parameters.from_ratios(stiffness_ratio=703.0, gap=0.038)
IMPACTING = solver.Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011)
SLIDING = solver.Parameters.from_ratios(stiffness_ratio=3830.0, gap=0.006)


@contextlib.contextmanager
def _one_compiler():
    where = _cache.enable() or Path(tempfile.gettempdir())
    where.mkdir(parents=True, exist_ok=True)
    with open(where / f".compile-{os.getuid()}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    with _one_compiler():
        _compile()


def _compile() -> None:
    solver.simulate(T=1e-3)
    solver.simulate(T=1e-3, method="paper_rk4")
    solver.simulate(T=1e-3, audit=True)
    solver.simulate_batch({"gap": [0.01]}, T=1e-3)
    solver.simulate_batch({"gap": [0.01]}, T=1e-3, method="paper_rk4")
    solver.simulate(T=1e-3, integrator="ark548")
    solver.simulate_batch({"gap": [0.01]}, T=1e-3, integrator="ark548")
