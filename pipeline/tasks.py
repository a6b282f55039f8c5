"""The worker tasks: what a worker does with the runs it is given, the code that decides a
cube's values beside the plan and the sampling (``provenance.DECIDING``).

The grid studies' task solves its blocks with ``solver.simulate_batch`` and writes their
chunks (``run_blocks``); the adaptive study's returns its runs' results, and the driver
stores them (``solve_tasks``).  Everything a task gets is plain data.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

import solver

from . import store
from .plan import Block, Plan, block_runs

RESULT_NAMES = solver.METRICS  # what a worker task returns of each run


@dataclass(frozen=True)
class BlockDone:
    index: int
    n_runs: int
    n_failed: int  # runs whose status is not OK
    seconds: float
    nbytes: tuple[int, ...] = ()  # stored size of each of its chunks (the completion record)


@dataclass(frozen=True)
class BlockFailed:
    """A task that raised (a bug, a store error): its block stays undone for the next run."""

    index: int
    error: BaseException


def solve_block(plan: Plan, block: Block, spec: solver.SolverSpec) -> dict[str, np.ndarray]:
    """The block's arrays (shape = the block's region), fill values where nothing runs."""
    columns, idx = block_runs(plan, block)
    shape = block.shape()
    out = {v.name: np.full(shape, v.fill, dtype=v.dtype) for v in store.variables(plan)}
    if len(idx[0]) == 0:
        return out
    res = solver.simulate_batch(columns, base=plan.base, spec=spec)
    for name in RESULT_NAMES:
        out[name][idx] = getattr(res, name)
    for name in plan.sampled:
        out[name][idx] = columns[name]
    return out


def run_block(target: store.Target, plan: Plan, block: Block, spec: solver.SolverSpec) -> BlockDone:
    """Solve one block and write it.  Runs on a worker; everything it gets is plain data."""
    t0 = time.perf_counter()
    arrays = solve_block(plan, block, spec)
    nbytes = store.write_block(target, plan, block, arrays)
    n_failed = int(np.count_nonzero(arrays["status"] > 0))
    return BlockDone(block.index, block.n_runs, n_failed, time.perf_counter() - t0, nbytes)


def run_blocks(
    target: store.Target, plan: Plan, spec: solver.SolverSpec, blocks: list[Block]
) -> list[BlockDone | BaseException]:
    """Solve and write several blocks (one task); each block's outcome, a ``BlockDone`` or
    the exception it raised.  After a failed write into the store (``StoreWriteError``)
    the task stops and returns what it has: the blocks after it would fail alike (they are
    given to another task), and the ones before it are written."""
    out: list[BlockDone | BaseException] = []
    for b in blocks:
        try:
            out.append(run_block(target, plan, b, spec))
        except Exception as exc:  # noqa: BLE001 - reported per block, the block left undone
            out.append(exc)
            if isinstance(exc, store.StoreWriteError):
                break
    return out


def solve_runs(
    columns: dict[str, np.ndarray], base: solver.Parameters, spec: solver.SolverSpec
) -> dict[str, np.ndarray]:
    """Runs given by their parameter columns: every result column."""
    res = solver.simulate_batch(columns, base=base, spec=spec)
    return {name: np.asarray(getattr(res, name)) for name in RESULT_NAMES}


def solve_tasks(
    base: solver.Parameters,
    spec: solver.SolverSpec,
    tasks: list[tuple[Any, dict[str, np.ndarray]]],
) -> list[dict[str, np.ndarray] | BaseException]:
    """Several sets of runs, each (its key, its parameter columns) (the adaptive study's
    tasks): each set's results, or the exception it raised.  Runs on a worker; everything
    it gets is plain data."""
    out: list[dict[str, np.ndarray] | BaseException] = []
    for _, columns in tasks:
        try:
            out.append(solve_runs(columns, base, spec))
        except Exception as exc:  # noqa: BLE001 - reported by the caller's record
            out.append(exc)
    return out
