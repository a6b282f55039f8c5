"""Execution: each task solves one block with ``solver.simulate_batch`` and writes its chunk.

``SerialExecutor`` runs the plan in this process (for debugging, and as the oracle the
Dask executor is tested against); ``DaskExecutor`` farms the same tasks to a
``distributed.Client``.  Both mark a block done only after its data is written, and both
report progress as runs done out of runs to do.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

import solver

from . import store
from .config import solver_options
from .plan import Block, Plan, base_parameters, block_runs


@dataclass(frozen=True)
class BlockDone:
    index: int
    n_runs: int
    n_failed: int  # runs whose status is not OK
    seconds: float


def solve_block(plan: Plan, block: Block, solver_cfg: dict[str, Any]) -> dict[str, np.ndarray]:
    """The block's arrays (shape = the block's region), fill values where nothing runs."""
    columns, idx = block_runs(plan, block)
    shape = block.shape()
    out = {v.name: np.full(shape, v.fill, dtype=v.dtype) for v in store.variables(plan)}
    if len(idx[0]) == 0:
        return out
    res = solver.simulate_batch(
        columns,
        base=base_parameters(plan),
        method=solver_cfg["method"],
        impact_power=solver_cfg["impact_power"],
        T=solver_cfg["T"],
        **solver_options(solver_cfg),
    )
    for name in (
        "pi_imp",
        "pi_elec",
        "n_imp",
        "n_slide",
        "slide_time",
        "max_penetration",
        "n_steps",
        "status",
    ):
        out[name][idx] = getattr(res, name)
    if plan.kind == "robust":
        for name in ("k_h1", "k_i", "c_i"):
            out[name][idx] = columns[name]
    return out


def run_block(
    url: str, store_id: str, plan: Plan, block: Block, solver_cfg: dict[str, Any]
) -> BlockDone:
    """Solve one block and write it.  Runs on a worker; everything it gets is plain data."""
    t0 = time.perf_counter()
    arrays = solve_block(plan, block, solver_cfg)
    store.write_block(url, store_id, plan, block, arrays)
    status = arrays["status"]
    n_failed = int(np.count_nonzero(status > 0))
    return BlockDone(block.index, block.n_runs, n_failed, time.perf_counter() - t0)


def warm_kernels(method: str) -> str:
    """Compile (or load from numba's cache) the kernels a task will call."""
    solver.simulate_batch({"gap": [0.01]}, T=1e-3, method=method)
    return method


OnDone = Callable[[BlockDone], None]


def _outcome(fn: Callable[..., BlockDone], *args: Any) -> BlockDone | Exception:
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - reported by _record, the block left undone
        return exc


def _record(url: str, store_id: str, outcomes: Iterable[tuple[Block, BlockDone | Exception]],
            on_done: OnDone) -> list[tuple[int, BaseException]]:  # fmt: skip
    """Mark each block done after its data is written (the task returned); collect the
    blocks whose task raised, which stay undone for the next run."""
    errors: list[tuple[int, BaseException]] = []
    for block, outcome in outcomes:
        if isinstance(outcome, Exception):
            errors.append((block.index, outcome))
            continue
        store.mark_done(url, store_id, [block.index])
        on_done(outcome)
    return errors


class SerialExecutor:
    """Run the blocks one after the other in this process."""

    def run(
        self,
        url: str,
        store_id: str,
        plan: Plan,
        blocks: Iterable[Block],
        solver_cfg: dict[str, Any],
        on_done: OnDone,
    ) -> list[tuple[int, BaseException]]:
        warm_kernels(solver_cfg["method"])
        outcomes = ((b, _outcome(run_block, url, store_id, plan, b, solver_cfg)) for b in blocks)
        return _record(url, store_id, outcomes, on_done)


class DaskExecutor:
    """Submit one task per block to a ``distributed.Client``; mark blocks done as they
    complete.  Numerical failures are statuses inside the cube; a task that raises (a bug,
    a store error) is reported and its block stays undone for the next run."""

    def __init__(self, client, retries: int = 2):
        self.client = client
        self.retries = retries

    def warm(self, method: str) -> None:
        """Compile here first (numba's on-disk cache is then warm, and no two workers
        compile at once), then load the kernels once in every worker."""
        warm_kernels(method)
        self.client.run(warm_kernels, method)

    def run(
        self,
        url: str,
        store_id: str,
        plan: Plan,
        blocks: Iterable[Block],
        solver_cfg: dict[str, Any],
        on_done: OnDone,
        warm: bool = True,
    ) -> list[tuple[int, BaseException]]:
        from distributed import as_completed

        if warm:
            self.warm(solver_cfg["method"])
        light = dataclasses.replace(plan, blocks=())  # what a task needs, a few kB
        futures = {
            self.client.submit(
                run_block,
                url,
                store_id,
                light,
                b,
                solver_cfg,
                pure=False,
                retries=self.retries,
                key=f"block-{b.index}-{time.time_ns()}",
            ): b
            for b in blocks
        }
        outcomes = ((futures[f], _outcome(f.result)) for f in as_completed(futures))
        return _record(url, store_id, outcomes, on_done)
