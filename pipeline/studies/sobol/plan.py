"""The Sobol study's layout: its cube (case, column, sample) and the runs of a block, at
each case's design, in Saltelli's radial design (docs/MODEL.md section 7).  It decides
values: the code version digests it (``DECIDING`` in this package's ``__init__``)."""

from __future__ import annotations

import numpy as np

from ...plan import Block, BlockRuns, Plan, grid_plan, sampled_columns
from ...sampling import Uncertainty, columns_of, sobol_draws
from .conf import SobolSweep


def sobol_plan(sweep: SobolSweep) -> Plan:
    """The Sobol-index cube: per case at its design, the columns A, B and A with each
    input's column from B, at ``samples`` points (replicates of ``points``); a case does not
    run the columns of inputs it does not draw."""
    cases = tuple(sweep.selected_cases().items())
    coords = {
        "case": np.asarray(sweep.selected, dtype=object),
        "column": np.asarray(columns_of(sweep.fields), dtype=object),
        "sample": np.arange(sweep.samples, dtype=np.int64),
    }
    return grid_plan(
        sweep,
        coords,
        sobol_runs,
        sampled=sweep.fields,
        cases=cases,
        seed=sweep.seed,
        sampling=sweep.sampler,
        designs=tuple(
            (float(sweep.designs[c][0]), float(sweep.designs[c][1])) for c in sweep.selected
        ),
        count=_sobol_count,
    )


def _runs_column(uncertainty: Uncertainty, column: str) -> bool:
    """Whether a case runs a column: A and B always, A with an input's column from B only
    for the inputs it draws."""
    return not column.startswith("AB:") or column[3:] in uncertainty.uncertain


def _sobol_count(plan: Plan, region: tuple[slice, ...]) -> int:
    c_sl, col_sl, s_sl = region
    columns = plan.coords["column"][col_sl]
    n = s_sl.stop - s_sl.start
    return sum(
        n * sum(_runs_column(plan.case(c), str(col)) for col in columns)
        for c in plan.coords["case"][c_sl]
    )


def sobol_runs(plan: Plan, block: Block) -> BlockRuns:
    """The block's (case, column, sample) runs at each case's design: every sampled field
    its nominal value times the column's draw (1 for a field the case does not draw), by
    the one column builder (``sampled_columns``)."""
    base = plan.base
    c_sl, col_sl, s_sl = block.region
    cols: dict[str, list[np.ndarray]] = {name: [] for name in (*plan.sampled, "k_h1", "gap")}
    index: list[list[np.ndarray]] = [[], [], []]
    samples = np.arange(s_sl.start, s_sl.stop)
    for ci, case in enumerate(plan.coords["case"][c_sl]):
        uncertainty = plan.case(case)
        ratio, gap = plan.designs[c_sl.start + ci]
        for j, column in enumerate(plan.coords["column"][col_sl]):
            if not _runs_column(uncertainty, str(column)):
                continue
            g = sobol_draws(
                plan.seed, str(case), uncertainty, str(column), samples, plan.sampling.points
            )
            ones = np.ones(len(samples))
            draw = {f: g.get(f, ones) for f in cols if f != "gap"}
            for f, column_values in sampled_columns(base, ratio, gap, draw).items():
                cols[f].append(column_values)
            for lst, arr in zip(
                index,
                (np.full(len(samples), ci), np.full(len(samples), j), samples - s_sl.start),
                strict=True,
            ):
                lst.append(arr)
    columns = {k: np.concatenate(v) if v else np.empty(0) for k, v in cols.items()}
    idx = tuple(np.concatenate(v).astype(np.intp) if v else np.empty(0, np.intp) for v in index)
    return columns, idx
