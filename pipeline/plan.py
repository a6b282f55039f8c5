"""Planning: a validated sweep configuration becomes a cube layout and blocks of runs.

Pure functions of typed values: no Dask, no Zarr.  A block is one chunk of the cube, so each
task writes exactly one chunk of every variable and no two tasks share one.  What a block
computes (its parameter columns) is also a pure function of the plan and the block, so the
serial and the Dask executors, and a restart, compute the same thing.

The layouts of the grid studies (their coordinates, and the runs of a block) are here;
each study of ``pipeline.studies`` makes its plan from its own with ``grid_plan``, and
nothing here asks which kind a sweep is.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import solver

from .config import SweepConf
from .sampling import (
    PAPER_VARIABLES,
    PLAIN,
    Sampling,
    Uncertainty,
)


@dataclass(frozen=True)
class Block:
    index: int
    region: tuple[slice, ...]  # one slice per dimension of the cube, chunk-aligned
    n_runs: int  # runs actually computed (a deterministic case computes one sample)

    def shape(self) -> tuple[int, ...]:
        return tuple(s.stop - s.start for s in self.region)


Columns = dict[str, np.ndarray]
BlockRuns = tuple[Columns, tuple[np.ndarray, ...]]  # simulate_batch columns, run indices


@dataclass(frozen=True)
class Plan:
    """The cube (dims, coordinates, chunks), its blocks, and what a block needs to compute
    its runs: the base parameters, the study's function that gives a block's runs and,
    for a study under uncertainty, the cases and the sampling."""

    kind: str  # the study's name: in messages, the cube's title and its format
    dims: tuple[str, ...]
    coords: dict[str, np.ndarray]
    chunks: tuple[int, ...]
    blocks: tuple[Block, ...]
    base: solver.Parameters  # every run's parameters before the swept and sampled ones
    runs: Callable[[Plan, Block], BlockRuns]  # a block's runs (a module-level function)
    sampled: tuple[str, ...] = ()  # the sampled inputs stored beside the results
    cases: tuple[tuple[str, Uncertainty], ...] = ()  # the uncertainty cases, in cube order
    seed: int = 0  # the root of every sample's SeedSequence
    common_random_numbers: bool = True
    sampling: Sampling = PLAIN  # plain draws, or replicates of RQMC nets
    designs: tuple[tuple[float, float], ...] = ()  # one design per case (a Sobol study)
    # the runs of a region: every cell, or the samples each case computes (``_count_runs``)
    count: Callable[[Plan, tuple[slice, ...]], int] | None = None

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(self.coords[d]) for d in self.dims)

    @property
    def n_runs(self) -> int:
        return sum(b.n_runs for b in self.blocks)

    def computed_samples(self, case: str) -> int:
        """Samples computed for a case: one if it has no uncertainty, else all."""
        return len(self.coords["sample"]) if self.case(case).random else 1

    def case(self, name: str) -> Uncertainty:
        return dict(self.cases)[name]


def grid_plan(
    sweep: SweepConf,
    coords: dict[str, np.ndarray],
    runs: Callable[[Plan, Block], BlockRuns],
    *,
    sampled: tuple[str, ...] = (),
    cases: tuple[tuple[str, Uncertainty], ...] = (),
    seed: int = 0,
    common_random_numbers: bool = True,
    sampling: Sampling = PLAIN,
    designs: tuple[tuple[float, float], ...] = (),
    count: Callable[[Plan, tuple[slice, ...]], int] | None = None,
) -> Plan:
    """The cube and its blocks for a validated sweep configuration, from its study's
    coordinates and runs.  A chunk with nothing to run (a deterministic case's extra
    samples) is no block: it stays at the fill values."""
    dims = sweep.dims
    shape = tuple(len(coords[d]) for d in dims)
    chunks = tuple(min(int(sweep.chunks.get(d, n)), n) for d, n in zip(dims, shape, strict=True))
    plan = Plan(
        sweep.kind,
        dims,
        coords,
        chunks,
        (),
        sweep.base,
        runs,
        sampled,
        cases,
        seed,
        common_random_numbers,
        sampling,
        designs,
        count,
    )
    blocks: list[Block] = []
    starts = [range(0, n, c) for n, c in zip(shape, chunks, strict=True)]
    for corner in itertools.product(*starts):
        region = tuple(
            slice(a, min(a + c, n)) for a, c, n in zip(corner, chunks, shape, strict=True)
        )
        n_runs = (count or _count_runs)(plan, region)
        if n_runs:
            blocks.append(Block(len(blocks), region, n_runs))
    return dataclasses.replace(plan, blocks=tuple(blocks))


def sampled_fields(sweep) -> tuple[str, ...]:
    """The sampled inputs a cube stores beside its results: the paper's three, then every
    other field a selected case draws."""
    return PAPER_VARIABLES + tuple(f for f in sweep.uncertain_fields if f not in PAPER_VARIABLES)


def _count_runs(plan: Plan, region: tuple[slice, ...]) -> int:
    """The runs of a region: every cell, or, along the cases, only the samples a case
    computes."""
    n = math.prod(s.stop - s.start for s in region)
    if not plan.cases:
        return n
    per_case = n // (region[0].stop - region[0].start) // (region[3].stop - region[3].start)
    return sum(
        per_case * len(range(region[3].start, min(region[3].stop, plan.computed_samples(c))))
        for c in plan.coords["case"][region[0]]
    )


def sampled_columns(
    base: solver.Parameters,
    ratio: np.ndarray,
    gap: np.ndarray,
    draws: dict[str, np.ndarray],
) -> dict[str, np.ndarray]:
    """The parameter columns of runs at designs (ratio, gap) with standardised draws G of
    the uncertain variables (docs/MODEL.md section 7: a field = its nominal x G, k_h1's
    nominal the design's ratio x m_h): the one column builder of every study, the grid's
    blocks and the adaptive study's runs alike."""
    shape = np.shape(draws["k_h1"])
    out = {
        name: (ratio * base.m_h if name == "k_h1" else getattr(base, name)) * g
        for name, g in draws.items()
    }
    out["gap"] = np.broadcast_to(np.asarray(gap, dtype=np.float64), shape).copy()
    return out


def block_runs(plan: Plan, block: Block) -> BlockRuns:
    """The block's runs: ``simulate_batch`` columns and, for each run, its index within the
    block along every dimension (the plan's study says how)."""
    return plan.runs(plan, block)
