"""What the adaptive study's tests share: a small real study, the inputs of a plan, a
cube's answer and rounds, and a synthetic truth the procedure runs against."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr
import zarr

import solver
from pipeline.sampling import PLAIN, RESCREEN_STREAM, SELECT_STREAM, Sampling, Uncertainty
from pipeline.sampling import replicate_means as unit_means
from pipeline.studies.adaptive.procedure import Procedure, Stage, schedule, stacked
from pipeline.studies.adaptive.selection import Rule

# A small real study: 3 x 3 designs, one refinement level, the deterministic case and the
# noisiest one, short runs, few looks (fewer, larger rounds: 9 for kh1_04 rather than 17).
SMALL = [
    "sweep=adaptive",
    "sweep.sampling=mc",  # the store's machinery on plain draws; RQMC_SMALL below
    "sweep.select=[deterministic,kh1_04]",
    "sweep.stiffness_ratio=[957,1580,2360]",
    "sweep.gap=[0.006,0.011,0.018]",
    "sweep.n0=8",
    "sweep.screen_n0=8",
    "sweep.batch=8",
    "sweep.growth=1.0",
    "sweep.screen_looks=4",
    "sweep.looks=5",
    "sweep.max_runs=1200",
    "sweep.refine_levels=1",
    "solver.T=1.0",
    "report=false",
    "progress=false",
]


def adaptive_optimum(url: str) -> dict:
    return json.loads(zarr.open_group(url, mode="r").attrs["optimum"])


def rounds_stored(url: str) -> int:
    try:
        return int((zarr.open_group(url, mode="r")["round_runs"][:] >= 0).sum())
    except Exception:  # noqa: BLE001 - not created yet
        return 0


def plan_inputs(plan) -> dict[str, np.ndarray]:
    """The sampled K_h1, K_i and C_i of every run of a grid plan, over the plan's shape,
    from its blocks' parameter columns."""
    from pipeline.plan import block_runs

    inputs = {v: np.full(plan.shape, np.nan) for v in ("k_h1", "k_i", "c_i")}
    for block in plan.blocks:
        columns, idx = block_runs(plan, block)
        at = tuple(i + r.start for i, r in zip(idx, block.region, strict=True))
        for v in inputs:
            inputs[v][at] = columns[v]
    return inputs


class Synthetic:
    """A selection problem with a known truth and no ODE: J(k, g) a closed form, noise
    shared by all designs at a sample of a stage (as common random numbers make it) plus
    each design's own, and E{pi_elec} rising with k so that the bound cuts off the
    unconstrained maximum.  Each stage draws its own noise (the selection's samples are
    fresh).  ``tail``: ``normal`` noise, or ``lognormal`` (skewness 6, as heavy as the
    model's paired differences, docs/ADAPTIVE.md section 7).  Plays the part of
    ``adaptive.Runs``."""

    def __init__(
        self,
        proc: Procedure,
        seed: int,
        common: float = 40.0,
        own: float = 8.0,
        tail: str = "normal",
    ):
        self.proc, self.seed, self.common, self.own, self.tail = proc, seed, common, own, tail
        self.n_max = [st.schedule[-1] for st in proc.stages]
        self.points = [st.sampling.points for st in proc.stages]
        rng = np.random.default_rng([seed, 0])
        stages = range(len(proc.stages))
        self.shared = [self._units(rng, s) for s in stages]
        self.shared_e = [self._units(rng, s) for s in stages]
        self.data: dict = {}

    def _noise(self, rng, n: int) -> np.ndarray:
        z = rng.normal(size=n)
        if self.tail == "normal":
            return z
        x = np.exp(z) - np.exp(0.5)  # lognormal, centred: skewness 6.2
        return x / np.sqrt((np.e - 1.0) * np.e)

    def _units(self, rng, stage: int) -> np.ndarray:
        """Unit-variance noise per sample.  In units of several points it is mostly the
        unit's own (correlation 0.9 within a unit), so that statistics that took the points
        for independent units would understate the noise by a factor of about the points."""
        n_max, points = self.n_max[stage], self.points[stage]
        if points == 1:
            return self._noise(rng, n_max)
        unit = np.repeat(self._noise(rng, n_max // points), points)
        return np.sqrt(0.9) * unit + np.sqrt(0.1) * self._noise(rng, n_max)

    @staticmethod
    def truth(k: float, g: float) -> tuple[float, float]:
        J = 100.0 - 20.0 * (k - 2.6) ** 2 - 20.0 * (g - 1.4) ** 2  # a plateau within delta
        return J, 3.0 + 1.25 * k  # E{pi_elec}: c_elec = 6 puts the bound at k = 2.4

    def register(self, keys):
        pass

    def obtain(self, requests):
        for case, key, _n in requests:
            if (case, key) not in self.data:
                s = key[2]
                J, E = self.truth(*self.proc.lattice.coords(key))
                rng = np.random.default_rng([self.seed, 1, key[0] + 10_000, key[1] + 10_000, s])
                own = self._noise(rng, self.n_max[s])
                imp = J + self.common * self.shared[s] + self.own * own
                noisy = float(self.own > 0)
                elec = E + noisy * (0.2 * self.shared_e[s] + 0.05 * rng.normal(size=self.n_max[s]))
                self.data[case, key] = (imp, elec)
        return 0

    def matrices(self, case, keys, counts):
        s = keys[0][2]
        rows = [(*self.data[case, k], np.ones(self.n_max[s], bool)) for k in keys]
        return unit_means(*stacked(rows, counts), self.points[s])


def procedure(
    lattice,
    case: Uncertainty,
    rule: Rule,
    *,
    pcs: float = 0.95,
    max_runs: int = 20_000,
    n0: int = 10,
    batch: int = 10,
    growth: float = 0.25,
    sampling: Sampling = PLAIN,
    screen: Sampling = PLAIN,
    screen_looks: int = 8,
    looks: int = 12,
    select_at: int = 4,
    rescreen: float = 0.0,
    feasible: float = 0.15,
) -> Procedure:
    """The procedure ``make_procedure`` builds, for a synthetic case: a screening of the
    grid, a rescreening if it has a share, and a selection, each on fresh samples."""
    alpha = 1.0 - pcs
    first = schedule(n0, batch, growth, max_runs, screen.points, screen_looks)
    last = schedule(n0, batch, growth, max_runs, sampling.points, looks)
    specs = [("screen", 0.4, False, screen, None, first)]
    if rescreen:
        specs.append(("rescreen", rescreen, True, screen, RESCREEN_STREAM, first[:4]))
    specs.append(("select", 0.6 - rescreen, not rescreen, sampling, SELECT_STREAM, last))
    stages = tuple(
        Stage.sharing(name, refine, units, stream, sched, alpha * share, feasible)
        for name, share, refine, units, stream, sched in specs
    )
    return Procedure(
        (("syn", case),),
        lattice,
        stages,
        alpha,
        max_runs,
        select_at,
        solver.Parameters(),
        0,
        {"syn": rule},
    )


def grid_cube(imp, elec, cases, stiffness_ratio, gap) -> xr.Dataset:
    """A grid cube of synthetic runs (case, stiffness_ratio, gap, sample), every run OK and
    every case uncertain: what the analysis reads of a robust cube."""
    dims = ("case", "stiffness_ratio", "gap", "sample")
    return xr.Dataset(
        {
            "pi_imp": (dims, imp),
            "pi_elec": (dims, elec),
            "status": (dims, np.zeros(np.shape(imp), np.int8)),
        },
        coords={
            "case": cases,
            "stiffness_ratio": stiffness_ratio,
            "gap": gap,
            "sample": np.arange(np.shape(imp)[3]),
            "cov_k_i": ("case", [0.1] * len(cases)),
        },
    )
