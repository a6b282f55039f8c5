"""The grid studies' layouts: the robust cube (case, stiffness_ratio, gap, sample) and the
sensitivity cube (mass_ratio, stiffness_ratio, gap, eccentricity), and the runs of a block
of each, by the one column builder (``plan.sampled_columns``).  It decides values: the code
version digests it (``DECIDING`` in this package's ``__init__``)."""

from __future__ import annotations

import numpy as np

from ...plan import Block, BlockRuns, Plan, grid_plan, sampled_columns, sampled_fields
from ...sampling import draws
from .conf import RobustSweep, SensitivitySweep


def robust_coords(sweep: RobustSweep) -> dict[str, np.ndarray]:
    return {
        "case": np.asarray(sweep.selected, dtype=object),  # Zarr v3 variable-length UTF-8
        "stiffness_ratio": np.asarray(sweep.stiffness_ratio, dtype=np.float64),
        "gap": np.asarray(sweep.gap, dtype=np.float64),
        "sample": np.arange(sweep.samples, dtype=np.int64),
    }


def sensitivity_coords(sweep: SensitivitySweep) -> dict[str, np.ndarray]:
    e = sweep.eccentricity
    return {
        "mass_ratio": np.asarray(sweep.mass_ratio, dtype=np.float64),
        "stiffness_ratio": np.asarray(sweep.stiffness_ratio, dtype=np.float64),
        "gap": np.asarray(sweep.gap, dtype=np.float64),
        "eccentricity": np.linspace(e.start, e.stop, e.num),
    }


def robust_plan(sweep: RobustSweep) -> Plan:
    """The robust cube: every design at the samples of each case (one for a case without
    uncertainty), the draws keyed by the seed."""
    return grid_plan(
        sweep,
        robust_coords(sweep),
        robust_runs,
        sampled=sampled_fields(sweep),
        cases=tuple(sweep.selected_cases().items()),
        seed=sweep.seed,
        common_random_numbers=bool(sweep.common_random_numbers),
        sampling=sweep.sampler,
    )


def sensitivity_plan(sweep: SensitivitySweep) -> Plan:
    """The sensitivity cube: one deterministic run at every point of the four grids."""
    return grid_plan(sweep, sensitivity_coords(sweep), sensitivity_runs)


def sensitivity_runs(plan: Plan, block: Block) -> BlockRuns:
    """Every cell of the block is one run at its grid point."""
    grids = [plan.coords[d][r] for d, r in zip(plan.dims, block.region, strict=True)]
    idx = np.indices(block.shape()).reshape(len(plan.dims), -1)
    values = {d: g[i] for d, g, i in zip(plan.dims, grids, idx, strict=True)}
    columns = {
        "mass_ratio": values["mass_ratio"],
        "stiffness_ratio": values["stiffness_ratio"],
        "gap": values["gap"],
        "eccentricity": values["eccentricity"],
    }
    return columns, tuple(idx)


def robust_runs(plan: Plan, block: Block) -> BlockRuns:
    """The block's (case, design, sample) runs: every design at the samples its case
    computes, the draws keyed by (case, variable, sample) (plain draws) or by (case,
    replicate) and the point (RQMC), and by design too without common random numbers."""
    base = plan.base
    c_sl, k_sl, g_sl, s_sl = block.region
    n_gap = len(plan.coords["gap"])
    cols: dict[str, list[np.ndarray]] = {name: [] for name in (*plan.sampled, "gap")}
    index: list[list[np.ndarray]] = [[], [], [], []]
    for ci, case in enumerate(plan.coords["case"][c_sl]):
        uncertainty = plan.case(case)
        stop = min(s_sl.stop, plan.computed_samples(case))
        if stop <= s_sl.start:
            continue
        k_loc, g_loc, s_loc = np.meshgrid(
            np.arange(k_sl.stop - k_sl.start),
            np.arange(g_sl.stop - g_sl.start),
            np.arange(stop - s_sl.start),
            indexing="ij",
        )
        k_loc, g_loc, s_loc = k_loc.ravel(), g_loc.ravel(), s_loc.ravel()
        sample = s_sl.start + s_loc
        design = None
        if not plan.common_random_numbers:
            design = (k_sl.start + k_loc) * n_gap + (g_sl.start + g_loc)
        draw = draws(plan.sampling, plan.seed, str(case), uncertainty, sample, design, plan.sampled)
        ratio = plan.coords["stiffness_ratio"][k_sl.start + k_loc]
        built = sampled_columns(base, ratio, plan.coords["gap"][g_sl.start + g_loc], draw)
        for name, column in built.items():
            cols[name].append(column)
        for lst, arr in zip(index, (np.full_like(k_loc, ci), k_loc, g_loc, s_loc), strict=True):
            lst.append(arr)
    columns = {k: np.concatenate(v) if v else np.empty(0) for k, v in cols.items()}
    idx = tuple(np.concatenate(v).astype(np.intp) if v else np.empty(0, np.intp) for v in index)
    return columns, idx
