"""Grazing contacts (docs/MODEL.md section 2): a contact that begins and ends between two
step ends must not be missed.  Designs at the onset of impacting, where every contact is
shallow, against a reference whose steps are shorter than any contact."""

from __future__ import annotations

import numpy as np
import pytest

import solver

# (k_h1/m_h, g): the two designs where the default once missed contacts (13 of 19 and 19 of
# 30 impacts), and three at the onset of impacting, found by bisection on g, whose deepest
# contact is 1-2 micrometres.
ISSUE = [(957.0, 0.0692), (1760.0, 0.038)]
ONSET = [(957.0, 0.0692632), (1580.0, 0.0430094), (1950.0, 0.0338232)]
DESIGNS = ISSUE + ONSET


def _design(k: float, g: float) -> solver.Parameters:
    return solver.Parameters.from_ratios(stiffness_ratio=k, gap=g)


# Each integrator of the event method, at its own default rtol (solver.DEFAULT_RTOL), and the
# tighter rtol at which it is within 5e-5 of the reference.
each_integrator = pytest.mark.parametrize("integrator", solver.INTEGRATORS)
TIGHT = {"dopri5": 1e-7, "ark548": 1e-8}


@pytest.fixture(scope="module")
def reference():
    """rtol 1e-9 and steps of at most 20 us: shorter than any contact of these designs."""
    return {d: solver.simulate(_design(*d), rtol=1e-9, max_step=2e-5) for d in DESIGNS}


@each_integrator
@pytest.mark.parametrize("design", DESIGNS, ids=[f"{k:g}-{g:g}" for k, g in DESIGNS])
def test_grazing_designs_have_exact_counts_at_default_options(design, reference, integrator):
    ref, got = reference[design], solver.simulate(_design(*design), integrator=integrator)
    assert ref.ok and got.ok and ref.n_imp >= 1
    assert (got.n_imp, got.n_slide) == (ref.n_imp, ref.n_slide)
    # pi_imp at default is as accurate as the penetrations allow: the tolerance on h is
    # rtol * Delta = 1e-7 m, against contacts 1-2 um deep at the onset (tens of um in ISSUE)
    rel = 3e-4 if design in ISSUE else 5e-3
    assert got.pi_imp == pytest.approx(ref.pi_imp, rel=rel)
    tight = solver.simulate(_design(*design), rtol=TIGHT[integrator], integrator=integrator)
    assert tight.pi_imp == pytest.approx(ref.pi_imp, rel=5e-5)


@each_integrator
@pytest.mark.parametrize("design", DESIGNS, ids=[f"{k:g}-{g:g}" for k, g in DESIGNS])
def test_counts_do_not_change_as_the_tolerance_is_loosened(design, integrator):
    rtols = sorted({1e-8, 1e-7, 1e-6, solver.DEFAULT_RTOL[integrator]})
    counts = {
        rtol: (r.n_imp, r.n_slide)
        for rtol in rtols
        for r in [solver.simulate(_design(*design), rtol=rtol, integrator=integrator)]
    }
    assert len(set(counts.values())) == 1, counts


@each_integrator
def test_a_contact_far_shorter_than_a_free_step_is_found(integrator):
    """At (957, 0.0692632) the shortest contact lasts about 1/70 of a free step: it begins
    and ends between two step ends, where neither end shows it."""
    r = solver.simulate(_design(*ONSET[0]), record=True, integrator=integrator)
    tr = r.trajectory
    t, m = tr.t, tr.mode
    starts = np.flatnonzero((m[1:] == 1) & (m[:-1] != 1)) + 1
    ends = np.flatnonzero((m[:-1] == 1) & (m[1:] != 1)) + 1
    durations = t[ends[: len(starts)]] - t[starts[: len(ends)]]
    free_steps = np.diff(t)[(m[:-1] == 0) & (m[1:] == 0)]
    assert len(starts) == r.n_imp == 19
    assert durations.min() < np.median(free_steps) / 50


@each_integrator
@pytest.mark.parametrize("velocity", ["exact", "printed"])
def test_grazing_under_each_contact_velocity(velocity, integrator):
    """The printed velocity bounds contact by delta = 0 as well: its shallow contacts are
    found too (counts against the same short-step reference)."""
    p = _design(*ONSET[1])
    model = {"contact_velocity": velocity}
    ref = solver.simulate(p, rtol=1e-9, max_step=2e-5, model=model)
    got = solver.simulate(p, model=model, integrator=integrator)
    assert (got.n_imp, got.n_slide) == (ref.n_imp, ref.n_slide)


def test_a_free_hammer_inside_the_barrier_is_not_a_hidden_contact():
    """After a sliding exit the hammer is free inside the barrier (delta < 0, v rising from
    0): delta is no edge of the free region there, and taking its minimum for a hidden
    contact looped between free and sliding at one instant until the step budget ran out
    (found by scripts/bench_solver.py).  docs/MODEL.md section 2's sliding design."""
    for integrator in solver.INTEGRATORS:
        r = solver.simulate(_design(3830.0, 0.006), integrator=integrator)
        assert r.ok and (r.n_imp, r.n_slide) == (121, 61)
        assert r.n_steps < 10_000
