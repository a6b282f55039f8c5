"""The adaptive study's procedure (docs/ADAPTIVE.md): its statistics against SciPy, its
lattice, its decisions on their own, and its probability of correct selection on
synthetic problems with a known truth.  The study on the real model, its store, resumes
and report are in test_adaptive_study.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.stats as st
from helpers.adaptive import Synthetic, procedure

from pipeline.sampling import (
    PLAIN,
    Sampling,
    Uncertainty,
)
from pipeline.sampling import replicate_means as unit_means
from pipeline.studies.adaptive.lattice import make_lattice
from pipeline.studies.adaptive.procedure import (
    Procedure,
    answer,
    run_rounds,
    stacked,
)
from pipeline.studies.adaptive.selection import (
    ADVANCED,
    BEATEN,
    EXCLUDED,
    FEASIBLE,
    IN_PLAY,
    INFEASIBLE,
    PENDING,
    Rule,
    assess,
    t_quantile,
    t_quantiles,
)

pytestmark = pytest.mark.kernel_free  # synthetic truths only: no kernel to wait for (conftest)


@pytest.mark.parametrize("dof", [1, 3, 9, 19, 99, 999, 20_000])
@pytest.mark.parametrize("p", [0.25, 0.025, 1e-3, 1e-6, 1e-10, 1e-14])
def test_the_t_quantile_is_the_upper_tail_point(p, dof):
    t = t_quantile(p, dof)
    assert t > 0 and st.t.sf(t, dof) == pytest.approx(p, rel=1e-9)
    assert t_quantiles(np.array([p, p]), np.array([dof, dof])).tolist() == [t, t]


@pytest.mark.parametrize("p", [0.0, 0.5, 0.7, -1e-3])
def test_a_t_quantile_outside_the_upper_half_is_refused(p):
    with pytest.raises(ValueError, match="p must be in"):
        t_quantile(p, 5)


def test_the_lattice_halves_an_irregular_grid_and_its_weights_sum_to_one():
    lat = make_lattice([1.0, 2.0, 4.0], [0.0, 0.1], 2, {"stiffness_ratio": [0.5, 4.0]})
    k = lat.stiffness
    assert [k.value(u) for u in range(0, 9)] == [1, 1.25, 1.5, 1.75, 2, 2.5, 3, 3.5, 4]
    assert k.value(-2) == 0.5 and k.indices[0] == -2 and k.indices[-1] == 8  # box beyond
    assert lat.level_of((4, 0)) == 0 and lat.level_of((2, 0)) == 1 and lat.level_of((1, 0)) == 2
    assert sorted(lat.neighbours((0, 0), 1)) == [(-2, 0), (-2, 2), (0, 2), (2, 0), (2, 2)]
    every = [(a, b) for a in k.indices for b in lat.gap.indices]
    assert sum(lat.weight(d) for d in every) == pytest.approx(1.0, rel=1e-12)
    assert sum(lat.level_sizes) == len(every)


def test_a_coarsened_start_takes_every_other_grid_value_and_refines_to_the_grid():
    lat = make_lattice([1.0, 2.0, 4.0, 5.0, 6.0], [0.0, 0.1, 0.2], 1, None, coarsen=1)
    assert lat.levels == 2 and lat.stiffness.step == 2  # grid value i at index 2 i
    assert sorted({lat.coords(d) for d in lat.start()}) == [
        (k, g) for k in (1.0, 4.0, 6.0) for g in (0.0, 0.2)
    ]
    assert lat.level_of((2, 0)) == 1 and lat.level_of((2, 2)) == 1  # the grid: level 1
    assert lat.level_of((1, 0)) == 2 and lat.coords((1, 0)) == (1.5, 0.0)
    assert sorted(lat.neighbours((0, 0), 1)) == [(0, 2), (2, 0), (2, 2)]
    every = [(a, b) for a in lat.stiffness.indices for b in lat.gap.indices]
    assert sum(lat.weight(d) for d in every) == pytest.approx(1.0, rel=1e-12)
    assert lat.level_sizes == (6, 9, 30)


def test_replicate_means_are_the_units_of_rqmc_runs():
    imp = np.arange(12.0).reshape(2, 6)
    ok = np.ones((2, 6), bool)
    ok[0, :3] = False  # the first replicate of design 0 failed at every point
    ok[1, 4] = False
    u_imp, u_elec, u_ok = unit_means(imp, -imp, ok, 3)
    assert u_ok.tolist() == [[False, True], [True, True]]
    assert u_imp[0, 1] == 4.0 and u_imp[1].tolist() == [7.0, 10.0] and u_elec[1, 1] == -10.0
    assert unit_means(imp, imp, ok, 1)[0] is imp  # plain draws: each sample a unit


def test_the_constraint_logic_on_its_own():
    """A design of high J but infeasible never eliminates and is excluded; one whose
    feasibility is still pending cannot eliminate; a feasible better one does."""
    rng = np.random.default_rng(3)
    r = 60
    common = rng.normal(size=r) * 50.0
    J = np.array([100.0, 500.0, 300.0, 0.0])  # 1: best J, infeasible; 2: pending
    E = np.array([5.0, 9.0, 6.0, 4.0])  # c_elec = 6: design 2 sits on the bound
    imp = J[:, None] + common + rng.normal(size=(4, r))
    elec = E[:, None] + rng.normal(size=(4, r)) * 0.5
    ok = np.ones((4, r), bool)
    a = assess(imp, elec, ok, np.zeros(4, np.int8), np.full(4, 1e-4), Rule(10, 6, 0.01, True))
    assert list(a.feasibility) == [FEASIBLE, INFEASIBLE, PENDING, FEASIBLE]
    assert a.left[1] == EXCLUDED
    assert a.left[0] == IN_PLAY  # only the pending design 2 is better: it cannot eliminate
    assert a.left[3] == BEATEN and a.beaten_by[3] == 0
    assert a.leader == 0 and not a.certified  # design 2 may be feasible and better
    # decisions are final: once declared feasible, design 2 beats design 0
    feas = a.feasibility.copy()
    feas[2] = FEASIBLE
    b = assess(imp, elec, ok, feas, np.full(4, 1e-4), Rule(10, 6, 0.01, True))
    assert b.left[0] == BEATEN and b.beaten_by[0] == 2 and b.leader == 2 and b.certified


def _synthetic_study(random: bool = True, pcs: float = 0.95, levels: int = 1) -> Procedure:
    lattice = make_lattice([1.0, 2.0, 3.0, 4.0], [0.0, 1.0, 2.0, 3.0], levels)
    case = Uncertainty.paper(0.1) if random else Uncertainty()
    return procedure(lattice, case, Rule(10.0, 6.0, 0.05, random), pcs=pcs)


def _correct(proc: Procedure, c, evaluated) -> bool:
    """The guarantee: the answer is declared feasible and within delta of the best J among
    the evaluated designs (the whole grid and the refined ones) whose E{pi_elec} <=
    c_elec - eps."""
    rule = proc.rules["syn"]
    o = answer(proc, c)
    J, E = Synthetic.truth(o.stiffness_ratio, o.gap)
    truths = [Synthetic.truth(*proc.lattice.coords(k)) for k in evaluated]
    best = max(j for j, e in truths if e <= rule.c_elec - rule.elec_tolerance)
    return E <= rule.c_elec + rule.elec_tolerance and J >= best - rule.indifference


@pytest.mark.parametrize("tail", ["normal", "lognormal"])
def test_the_probability_of_correct_selection_reaches_its_target_on_a_known_truth(tail):
    """On normal noise and on lognormal noise of skewness 6 (the model's paired
    differences are that skewed), the answer is within delta of the best of every design
    evaluated, the whole grid and the refined ones, at least as often as the target."""
    proc = _synthetic_study()
    # the problem is what it should be: the bound is active and designs tie within delta
    keys = [(a, b) for a in proc.lattice.stiffness.indices for b in proc.lattice.gap.indices]
    truth = np.array([Synthetic.truth(*proc.lattice.coords(k)) for k in keys])
    assert truth[np.argmax(truth[:, 0]), 1] > 6.0  # the unconstrained maximum is infeasible
    feasible = truth[truth[:, 1] <= 6.0 - 0.05, 0]
    assert (feasible >= feasible.max() - 10.0).sum() >= 3  # ties within delta
    n_rep, correct, certified, runs = 200, 0, 0, []
    for rep in range(n_rep):
        cases = run_rounds(proc, Synthetic(proc, seed=rep, tail=tail), say=lambda line: None)
        c = cases[0]
        certified += c.outcome == "certified"
        correct += _correct(proc, c, c.added)
        runs.append(c.runs)
        # every grid design was evaluated: the certificate covers the whole grid
        assert {k[:2] for k in c.added} >= set(proc.lattice.start())
    p = correct / n_rep
    target = 0.95
    assert p >= target - 3 * np.sqrt(target * (1 - target) / n_rep), (p, certified)
    assert certified == n_rep  # every replication stopped by the rule, within the budget
    assert max(runs) < 20_000


class Slippage(Synthetic):
    """The hardest configuration for a selection at delta: one best design, every other
    one just over delta below it, and a design better still but infeasible.  Without the
    union bound's correction the procedure picks a wrong design often (the test below
    shows it), so this problem can tell."""

    @staticmethod
    def truth(k: float, g: float) -> tuple[float, float]:
        if (k, g) == (2.0, 2.0):
            return 100.0, 5.9  # the best, close to the bound
        if (k, g) == (3.0, 3.0):
            return 130.0, 6.5  # better, but infeasible
        return 100.0 - 10.5, 5.0


def _slippage_pcs(
    n_rep: int = 200, sampling: Sampling = PLAIN, tail: str = "normal"
) -> tuple[float, int, float]:
    """The share of correct selections, the certified count, and the share of answers
    whose 95% interval of J covers the answer's true J."""
    lattice = make_lattice([1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0], 0)
    rule = Rule(10.0, 6.0, 0.05, True)
    proc = procedure(
        lattice,
        Uncertainty.paper(0.1),
        rule,
        max_runs=100_000,
        sampling=sampling,
        screen=sampling,
        looks=20,
    )
    correct = certified = covered = 0
    for rep in range(n_rep):
        c = run_rounds(proc, Slippage(proc, seed=rep, own=30.0, tail=tail), say=lambda s: None)
        o = answer(proc, c[0])
        correct += (o.stiffness_ratio, o.gap) == (2.0, 2.0)
        certified += c[0].outcome == "certified"
        covered += o.J_ci[0] <= Slippage.truth(o.stiffness_ratio, o.gap)[0] <= o.J_ci[1]
    return correct / n_rep, certified, covered / n_rep


@pytest.mark.parametrize(
    "sampling, tail",
    [(PLAIN, "normal"), (Sampling("rqmc", 4), "normal"), (PLAIN, "lognormal")],
    ids=["mc", "rqmc", "mc-lognormal"],
)
def test_the_pcs_target_holds_in_the_slippage_configuration(sampling, tail):
    """With RQMC the units are replicates of 4 points whose noise is mostly shared (100
    replications, for the suite's time).  The answer's 95% interval of J covers its truth
    as often as it should, too (on normal noise: a two-sided t interval on skewed units is
    not exact, and is not claimed to be)."""
    n = 100  # replications, for the suite's time (3 sigma: at least 0.885 correct)
    p, certified, covered = _slippage_pcs(n, sampling, tail)
    assert certified == n
    assert p >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / n), p
    if tail == "normal":
        assert covered >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / n), covered


def test_without_the_union_bound_the_slippage_configuration_fails(monkeypatch):
    """The test above has power: every bound at the bare level alpha misses the target."""
    monkeypatch.setattr(Procedure, "levels", lambda self, stage, members: (0.05, 0.05))
    p, _, _ = _slippage_pcs(100)
    assert p < 0.9, p


def test_taking_the_points_of_a_replicate_for_units_fails_the_target(monkeypatch):
    """The RQMC test above has power: intervals over points, not replicates, are too
    narrow (the bounds at their union levels are so conservative that the selection
    itself survives it)."""

    def points(self, case, keys, counts):
        s = keys[0][2]
        rows = [(*self.data[case, k], np.ones(self.n_max[s], bool)) for k in keys]
        return stacked(rows, counts)

    monkeypatch.setattr(Synthetic, "matrices", points)
    _, _, covered = _slippage_pcs(100, Sampling("rqmc", 4))
    assert covered < 0.85, covered


def test_the_levels_of_all_bounds_sum_to_alpha():
    """The screening's bounds over the grid's designs and its looks, each later stage's
    over the designs handed to it (one fixed design against each other) and its looks:
    with both kinds, alpha in all."""
    proc = _synthetic_study(levels=2)
    n = proc.grid_size
    f0, c0 = proc.levels(0, n)
    total = (f0 + c0) * n * proc.stages[0].looks
    for stage, m in ((1, 9),):
        f, c = proc.levels(stage, m)
        total += (f * m + c * (m - 1)) * proc.stages[stage].looks
    assert total == pytest.approx(proc.alpha, rel=1e-12)


def test_the_deterministic_case_evaluates_the_whole_grid_then_refines_around_the_best():
    proc = _synthetic_study(random=False, levels=2)
    c = run_rounds(proc, Synthetic(proc, seed=0, common=0.0, own=0.0), say=lambda s: None)[0]
    o = answer(proc, c)
    assert c.outcome == "certified" and o.pcs_kind == "exact" and c.level == 2
    # the best feasible point of the finest lattice (spacing 1/4) near the grid's best
    # (k = 2, g = 1) is k = 2.25, g = 1.25
    assert (o.stiffness_ratio, o.gap) == (2.25, 1.25)
    assert o.grid_designs == 16 and o.refined_designs == 16  # 8 at each of two levels
    assert o.runs == 16 + 16
    assert o.pcs_text(0.95) == "exact"
    assert (
        o.claim(0.95) == "exact: the best of the 16 grid designs and the 16 refined ones evaluated"
    )


def test_a_case_stopped_at_the_budget_states_what_is_guaranteed_not_a_plug_in_pcs():
    """The plateau within delta cannot be separated in 2,000 runs: the answer says it is not
    certified, and within how many W of the best it is at the target probability, which is
    true of the truth; the designs it could not separate are named."""
    lattice = make_lattice([1.0, 2.0, 3.0, 4.0], [0.0, 1.0, 2.0, 3.0], 1)
    proc = procedure(lattice, Uncertainty.paper(0.1), Rule(10.0, 6.0, 0.05, True), max_runs=2000)
    c = run_rounds(proc, Synthetic(proc, seed=1, own=60.0), say=lambda s: None)[0]
    o = answer(proc, c)
    assert c.outcome == "budget" and o.pcs_kind == "within" and o.survivors
    text = o.pcs_text(0.95)
    assert text.startswith("not certified: within ") and text.endswith(" W at 0.95"), text
    assert "certified at" not in text and "1.000" not in text
    J, _ = Synthetic.truth(o.stiffness_ratio, o.gap)
    best = max(
        j for j, e in (Synthetic.truth(*proc.lattice.coords(k)) for k in c.added) if e <= 5.95
    )
    assert o.within > proc.rules["syn"].indifference and J >= best - o.within
    tight = dataclasses.replace(o, pcs=0.9999, pcs_kind="certified")
    assert tight.pcs_text(0.9999) == "certified at 0.9999"
    assert tight.claim(0.9999).startswith(
        "certified at 0.9999: within 10 W of the best of the 16 grid designs"
    )
    assert o.claim(0.95).startswith(f"not certified: within {o.within:.1f} W at 0.95 of the best")


def test_the_selection_takes_every_design_in_contention_and_the_lattice_around_each():
    """The screening's survivors and all their neighbours at half the grid's spacing go on
    to the selection, on fresh samples; the screening's entries say so."""
    proc = _synthetic_study(levels=1)
    c = run_rounds(proc, Synthetic(proc, seed=3), say=lambda s: None)[0]
    screened = {k for k in c.added if k[2] == 0}
    selected = {k for k in c.added if k[2] == 1}
    advanced = {k for k, (_, how, _) in c.left.items() if how == ADVANCED and k[2] == 0}
    assert advanced and advanced <= screened
    around = {k[:2] for k in advanced}
    expect = around | {
        n for d in around for n in proc.lattice.neighbours(d, 1) if n not in proc.lattice.start()
    }
    assert {k[:2] for k in selected} == expect
    assert c.refined == len(expect - around)
    assert any("on fresh samples" in e for e in c.events)
