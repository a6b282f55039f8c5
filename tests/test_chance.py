"""The chance constraint P(pi_elec > c_elec) <= risk (sweep.constraint=probability): its
binomial bounds against SciPy's exact test, the grid analysis and the adaptive study on
synthetic problems with known answers, and whether each says that the bound binds."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from helpers.adaptive import Synthetic, grid_cube, procedure
from helpers.configs import make
from scipy import stats

from pipeline.analysis import Bound, robust_optimum
from pipeline.config import ConfigError
from pipeline.sampling import Uncertainty
from pipeline.studies.adaptive.lattice import make_lattice
from pipeline.studies.adaptive.procedure import answer, exceedances, run_rounds
from pipeline.studies.adaptive.selection import Rule, binomial_bounds

pytestmark = pytest.mark.kernel_free  # synthetic truths only (conftest)


@pytest.mark.parametrize("k, n", [(0, 10), (3, 100), (50, 100), (99, 100), (100, 100), (7, 2048)])
def test_the_binomial_bounds_are_scipys_exact_interval(k, n):
    want = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    lo, hi = binomial_bounds(np.array([k]), np.array([n]), np.array([0.025]))
    assert lo[0] == pytest.approx(want.low, abs=1e-12)
    assert hi[0] == pytest.approx(want.high, abs=1e-12)


def _grid_cube() -> xr.Dataset:
    """Three designs along k, one gap, 100 plain samples of one uncertain case: J rises
    with k, E{pi_elec} = 3 W everywhere, and 0, 3 and 10 of the 100 runs above 4 W."""
    n = 100
    elec = np.full((1, 3, 1, n), 3.0)
    for i, over in enumerate((0, 3, 10)):
        elec[0, i, 0, :over] = 4.5
        elec[0, i, 0, over : 2 * over] = 1.5  # the mean stays 3 W
    imp = np.broadcast_to(np.array([100.0, 200.0, 300.0])[None, :, None, None], elec.shape)
    imp = imp + np.random.default_rng(1).normal(0, 1, elec.shape)
    return grid_cube(imp, elec, ["syn"], [1.0, 2.0, 3.0], [0.01])


def test_the_grid_answer_meets_the_chance_constraint_and_says_it_binds():
    ds = _grid_cube()
    mean = robust_optimum(ds, 4.0)[0]
    assert mean.stiffness_ratio == 3.0 and mean.binds is False  # every mean is 3 W
    chance = robust_optimum(ds, Bound(4.0, "probability", 0.05))[0]
    assert chance.stiffness_ratio == 2.0 and chance.P_elec == pytest.approx(0.03)
    want = stats.binomtest(3, 100).proportion_ci(method="exact")
    assert (chance.P_elec_lo, chance.P_elec_hi) == pytest.approx((want.low, want.high))
    assert chance.binds is True and chance.largest == pytest.approx(0.10)
    assert chance.largest_at == (3.0, 0.01)
    m, lo, hi = chance.margin(Bound(4.0, "probability", 0.05))
    assert m == pytest.approx(0.02) and lo == pytest.approx(0.05 - want.high)
    text = chance.binding_text(Bound(4.0, "probability", 0.05))
    assert text.startswith("P(pi_elec > 4 W) <= 0.05 binds: the best J of all designs")
    low = Bound(1.0, "probability", 0.05)  # nearly every run is above 1 W
    none = robust_optimum(ds, low)[0]
    assert not none.found and "no design has P(pi_elec > 1 W) <= 0.05" in none.why_none(low)


class Chance(Synthetic):
    """J rises with k and peaks at g = 2; pi_elec = 3 W + 0.2 k W x a shared standard
    normal, so E{pi_elec} = 3 W at every design while P(pi_elec > 3.5 W) = 1 - Phi(2.5 / k):
    0.006, 0.106, 0.202 and 0.266 for k = 1 to 4.  Under a risk of 0.05 only k = 1 is
    feasible; under the mean's bound of 3.5 W every design is."""

    @staticmethod
    def truth(k: float, g: float) -> tuple[float, float]:
        return 100.0 + 40.0 * k - 40.0 * (g - 2.0) ** 2, 3.0

    @staticmethod
    def risk(k: float) -> float:
        return float(stats.norm.sf(2.5 / k))

    def obtain(self, requests):
        for case, key, _n in requests:
            if (case, key) not in self.data:
                s = key[2]  # each stage its own, fresh noise
                k, g = self.proc.lattice.coords(key)
                J, E = self.truth(k, g)
                rng = np.random.default_rng([self.seed, 1, key[0] + 10_000, key[1] + 10_000, s])
                own = rng.normal(size=self.n_max[s])
                imp = J + self.common * self.shared[s] + self.own * own
                elec = E + 0.2 * k * self.shared_e[s]
                self.data[case, key] = (imp, elec)
        return 0

    def exceedances(self, case, keys, counts):
        s = keys[0][2]
        rows = [(self.data[case, k][1], np.ones(self.n_max[s], bool)) for k in keys]
        return exceedances(rows, counts, self.proc.rules[case].c_elec)


def _chance_study(constraint: str):
    """A zero-exceedance design is declared feasible at a level L once its N runs make the
    Clopper-Pearson bound 1 - L^(1/N) fall below risk + eps, at N of about ln(1/L) / 0.06:
    the screening's schedule must reach it (13 looks, 380 samples)."""
    lattice = make_lattice([1.0, 2.0, 3.0, 4.0], [0.0, 1.0, 2.0, 3.0], 1)
    rule = Rule(10.0, 3.5, 0.02, True, constraint, 0.05)
    return procedure(
        lattice, Uncertainty.paper(0.1), rule, screen_looks=13, looks=20, max_runs=60_000
    )


def test_the_adaptive_study_picks_the_best_design_within_the_risk():
    """The guarantee: the answer's true risk is within the tolerance of the bound, and its
    J within delta of the best J among the designs whose risk is below the bound less the
    tolerance: k = 1 (risk 0.006); k = 1.5 (0.048) may go either way, k = 2 (0.106) not."""
    proc = _chance_study("probability")
    rule = proc.rules["syn"]
    n_rep, covered, picked = 20, 0, set()
    for rep in range(n_rep):
        c = run_rounds(proc, Chance(proc, seed=rep), say=lambda line: None)[0]
        o = answer(proc, c)
        k, g = o.stiffness_ratio, o.gap
        picked.add((k, g))
        assert Chance.risk(k) <= rule.risk + rule.elec_tolerance, (rep, k, g)
        safe = [
            Chance.truth(*proc.lattice.coords(d))[0]
            for d in c.added
            if Chance.risk(proc.lattice.coords(d)[0]) <= rule.risk - rule.elec_tolerance
        ]
        assert Chance.truth(k, g)[0] >= max(safe) - rule.indifference, rep
        assert o.P_elec is not None and o.P_elec_ci[0] <= o.P_elec <= o.P_elec_ci[1]
        covered += o.P_elec_ci[0] <= Chance.risk(k) <= o.P_elec_ci[1]
    assert picked <= {(1.0, 2.0), (1.5, 2.0)}
    assert covered >= n_rep - 3  # the 95% interval of the answer's risk covers its truth
    # the same problem under the mean's bound: every design feasible, the best J wins
    mean = _chance_study("mean")
    c = run_rounds(mean, Chance(mean, seed=0), say=lambda line: None)[0]
    o = answer(mean, c)
    assert (o.stiffness_ratio, o.gap) == (4.0, 2.0) and o.P_elec is None


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["sweep.constraint=quantile"], r"`sweep.constraint` must be one of mean, probability"),
        (["sweep.risk=1.5"], r"`sweep.risk` must be a probability > 0 and < 1; got 1.5"),
        (
            ["sweep.constraint=probability", "sweep.risk=0.01", "sweep.risk_tolerance=0.02"],
            r"`sweep.risk_tolerance` must be < sweep.risk \(0.01\)",
        ),
    ],
)
def test_a_bad_chance_constraint_is_named(overrides, message):
    with pytest.raises(ConfigError, match=message):
        make("sweep=adaptive", *overrides)


def test_the_chance_constraint_decides_the_adaptive_studys_hash_and_rules():
    from pipeline.provenance import config_hash
    from pipeline.studies.adaptive.procedure import make_procedure

    mean = make("sweep=adaptive")
    chance = make("sweep=adaptive", "sweep.constraint=probability", "sweep.c_elec=4")
    assert config_hash(chance) != config_hash(make("sweep=adaptive", "sweep.c_elec=4"))
    assert config_hash(make("sweep=adaptive", "sweep.risk=0.2")) == config_hash(mean)
    rule = make_procedure(chance.sweep).rules["kh1_04"]
    assert (rule.constraint, rule.risk, rule.elec_tolerance) == ("probability", 0.05, 0.01)
    assert chance.sweep.bound == "P(pi_elec > 4 W) <= 0.05"


def test_the_adaptive_counts_are_of_ok_runs_only():
    """A replicate with a failed point counts its OK points, not the replicate's size."""
    elec = np.array([5.0, 1.0, 5.0, 1.0, 5.0, 1.0])
    ok = np.array([True, True, False, True, True, False])
    k, n = exceedances([(elec, ok)], [6], 4.0)
    assert (k[0], n[0]) == (2, 4)
    k, n = exceedances([(elec, ok)], [2], 4.0)  # the first 2 samples only
    assert (k[0], n[0]) == (1, 2)
