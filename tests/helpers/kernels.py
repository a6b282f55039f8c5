"""The numba kernels compiled once per test process, one process at a time (conftest)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from pathlib import Path

import solver
from solver import _cache


@contextlib.contextmanager
def one_compiler():
    where = _cache.enable() or Path(tempfile.gettempdir())
    where.mkdir(parents=True, exist_ok=True)
    with open(where / f".compile-{os.getuid()}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def compile_kernels() -> None:
    solver.simulate(T=1e-3)
    solver.simulate(T=1e-3, method="paper_rk4")
    solver.simulate(T=1e-3, audit=True)
    solver.simulate_batch({"gap": [0.01]}, T=1e-3)
    solver.simulate_batch({"gap": [0.01]}, T=1e-3, method="paper_rk4")
    solver.simulate(T=1e-3, integrator="ark548")
    solver.simulate_batch({"gap": [0.01]}, T=1e-3, integrator="ark548")
