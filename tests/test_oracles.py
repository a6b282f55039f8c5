"""Numerics against oracles: the work-energy balance, an independent SciPy solution,
convergence in the tolerance, the dimensionless form, and docs/MODEL.md section 9."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from helpers.cases import IMPACTING, NO_IMPACT, REFERENCE_ROWS, SLIDING

import solver
from solver import nondim
from solver._model import N_DERIVED, derive, stored_energy
from solver.reference import simulate_scipy

CASES = [NO_IMPACT, IMPACTING, SLIDING]
CASE_IDS = ["no-impact", "impacting", "sliding"]


def _stored(p: solver.Parameters, y: np.ndarray) -> float:
    q = np.empty(N_DERIVED)
    derive(p.as_row(), q)
    return stored_energy(np.ascontiguousarray(y), q)


@functools.cache
def _scipy(p: solver.Parameters, T: float, rtol: float, atol: float = 1e-12):
    return simulate_scipy(p, T=T, rtol=rtol, atol=atol)


# Every oracle holds for each integrator of the event method.
each_integrator = pytest.mark.parametrize("integrator", solver.INTEGRATORS)


@each_integrator
@pytest.mark.parametrize("p", CASES[1:], ids=CASE_IDS[1:])
@pytest.mark.parametrize("rtol", [1e-5, 1e-7, 1e-9])
def test_work_energy_balance(p, rtol, integrator):
    """int nu c dt = dissipation + barrier work + Delta E (docs/MODEL.md section 2)."""
    r = solver.simulate(p, T=1.0, rtol=rtol, audit=True, integrator=integrator)
    e = r.energy
    y0 = np.array([0.0, 0.0, p.nu / p.r, 0.0, 0.0])
    d_stored = _stored(p, r.final_state) - _stored(p, y0)
    residual = e["input"] - (e["dissipated"] + e["barrier"] + d_stored)
    assert e["barrier"] > 0.0 and e["dissipated"] > 0.0
    assert abs(residual) <= max(10 * rtol, 1e-9) * e["input"]
    # and the closed form for int c dt that pi_elec uses agrees with the quadrature
    assert r.pi_elec * 1.0 == pytest.approx(e["input"], rel=1e-12)


@each_integrator
@pytest.mark.parametrize("p", CASES, ids=CASE_IDS)
def test_event_method_matches_scipy_dop853(p, integrator):
    """SciPy DOP853 at rtol 1e-10 on docs/MODEL.md's mass-matrix equations, written separately."""
    ref = _scipy(p, 0.5, 1e-10)
    ev = solver.simulate(p, T=0.5, rtol=1e-9, integrator=integrator)
    assert ev.ok
    assert (ev.n_imp, ev.n_slide) == (ref.n_imp, ref.n_slide)
    assert ev.pi_elec == pytest.approx(ref.pi_elec, rel=1e-8)
    assert ev.pi_imp == pytest.approx(ref.pi_imp, rel=1e-7, abs=1e-9)
    assert ev.pi_imp_position == pytest.approx(ref.pi_imp_position, rel=1e-7, abs=1e-9)
    assert ev.slide_time == pytest.approx(ref.slide_time, abs=1e-8)
    assert ev.max_penetration == pytest.approx(ref.max_penetration, rel=1e-6, abs=1e-12)
    np.testing.assert_allclose(ev.final_state, ref.final_state, rtol=1e-6, atol=1e-9)


def test_the_sliding_case_really_slides_and_the_others_do_not():
    assert solver.simulate(SLIDING, T=0.5).n_slide > 0
    assert solver.simulate(IMPACTING, T=0.5).n_slide == 0
    assert solver.simulate(NO_IMPACT, T=0.5).n_imp == 0


@each_integrator
@pytest.mark.parametrize("p", CASES[1:], ids=CASE_IDS[1:])
def test_metrics_converge_as_rtol_tightens(p, integrator):
    tight = solver.simulate(p, T=1.0, rtol=1e-11, integrator="dopri5")
    rtols = [1e-4, 1e-6, 1e-8]
    errs = []
    for rtol in rtols:
        r = solver.simulate(p, T=1.0, rtol=rtol, integrator=integrator)
        assert (r.n_imp, r.n_slide) == (tight.n_imp, tight.n_slide)
        err = max(abs(r.pi_imp / tight.pi_imp - 1), abs(r.pi_elec / tight.pi_elec - 1))
        errs.append(err)
        assert err <= 20 * rtol  # error in units of the tolerance
    assert errs[0] > errs[1] > errs[2]


def test_paper_scheme_approaches_the_event_solution_as_dt_impact_shrinks():
    exact = solver.simulate(IMPACTING, T=1.0, rtol=1e-11)
    imp, elec = [], []
    for dt_impact in (1e-5, 3e-6, 1e-6):
        r = solver.simulate(IMPACTING, T=1.0, method="paper_rk4", dt_impact=dt_impact)
        assert r.n_imp == exact.n_imp
        imp.append(abs(r.pi_imp / exact.pi_imp - 1))
        elec.append(abs(r.pi_elec / exact.pi_elec - 1))
    assert imp[0] > imp[1] > imp[2]
    assert elec[0] > elec[1] > elec[2]
    assert elec[0] / elec[2] > 5  # first order in dt_impact: the switch inside a step


@pytest.mark.parametrize("p", CASES[1:], ids=CASE_IDS[1:])
def test_the_dimensionless_form_reproduces_the_si_metrics(p):
    scaled = nondim.simulate_scaled(p, T=0.5, rtol=1e-10)
    si = solver.simulate(p, T=0.5, rtol=1e-10)
    assert (scaled.n_imp, scaled.n_slide) == (si.n_imp, si.n_slide)
    assert scaled.pi_imp == pytest.approx(si.pi_imp, rel=1e-7)
    assert scaled.pi_elec == pytest.approx(si.pi_elec, rel=1e-8)
    assert scaled.slide_time == pytest.approx(si.slide_time, abs=1e-8)


def test_dimensionless_scales_and_groups():
    p = solver.Parameters()
    sc = nondim.scales(p)
    assert sc.time == pytest.approx(p.j_m * p.r / p.k_e**2)  # 13 ms
    assert 0.012 < sc.time < 0.014
    g = nondim.groups(p)
    assert g["eps"] == pytest.approx((p.l / p.r) / sc.time)  # 0.61 ms / 13 ms
    assert g["kappa"] == pytest.approx(p.nu / p.k_e * sc.time)
    assert g["gap"] == pytest.approx(p.gap / p.eccentricity)
    y = np.array([0.3, 40.0, 2.0, 0.001, 0.1])
    np.testing.assert_allclose(nondim.from_scaled(nondim.to_scaled(y, p), p), y)
    # and the scaling itself (a pair of identities would pass the round trip above)
    stalled = np.array([0.0, 0.0, p.nu / p.r, 0.0, 0.0])
    np.testing.assert_allclose(nondim.to_scaled(stalled, p), [0, 0, 1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(
        nondim.to_scaled(y, p),
        [0.3, 40 * sc.time, 2 / sc.current, 0.001 / p.eccentricity, 0.1 * sc.time / p.eccentricity],
    )


# Each integrator at the default rtol lands within 1.5e-5 of the reference values
# (scripts/bench_solver.py); the project asks for 1e-4.
ACCURACY = {"ark548": 3e-5, "dopri5": 3e-5}


@pytest.mark.slow
@pytest.mark.parametrize("integrator", solver.INTEGRATORS)
@pytest.mark.parametrize("row", REFERENCE_ROWS, ids=lambda r: f"kh1_mh={r[0]:g}-g={r[1]:g}")
def test_model_md_reference_values(row, integrator):
    ratio, gap, pi_imp, pi_elec, n_imp, n_slide, slide_time = row
    r = solver.simulate(
        solver.Parameters.from_ratios(stiffness_ratio=ratio, gap=gap), T=10.0, integrator=integrator
    )
    assert r.ok
    assert (r.n_imp, r.n_slide) == (n_imp, n_slide)
    assert r.pi_imp == pytest.approx(pi_imp, rel=ACCURACY[integrator])
    assert r.pi_elec == pytest.approx(pi_elec, rel=ACCURACY[integrator])
    assert r.slide_time == pytest.approx(slide_time, abs=1e-4)


def test_the_imex_integrator_is_free_of_the_electrical_step_limit():
    """DOPRI5's steps are capped at ~2 ms by the armature circuit (~5,500 per 10-s run); the
    IMEX step is not (at most 4,000 at the same rtol, 1e-5).  With a tenth of the inductance the
    cap falls tenfold and DOPRI5 needs ~50,000 steps; the IMEX step fewer than 8,000."""
    rows = np.array([r[:2] for r in REFERENCE_ROWS])
    cols = {"stiffness_ratio": rows[:, 0], "gap": rows[:, 1]}
    imex = solver.simulate_batch(cols, T=10.0, integrator="ark548", rtol=1e-5)
    dopri = solver.simulate_batch(cols, T=10.0, integrator="dopri5", rtol=1e-5)
    assert (imex.status == 0).all() and (dopri.status == 0).all()
    assert imex.n_steps.max() <= 4000 and dopri.n_steps.min() > 5000, (imex.n_steps, dopri.n_steps)
    cols["l"] = np.full(len(rows), solver.Parameters().l / 10)
    imex = solver.simulate_batch(cols, T=10.0, integrator="ark548", rtol=1e-5)
    dopri = solver.simulate_batch(cols, T=10.0, integrator="dopri5", rtol=1e-5)
    assert imex.n_steps.max() <= 8000 and dopri.n_steps.min() > 40_000, (
        imex.n_steps,
        dopri.n_steps,
    )
    np.testing.assert_allclose(imex.pi_imp, dopri.pi_imp, rtol=1e-4)
    np.testing.assert_allclose(imex.pi_elec, dopri.pi_elec, rtol=1e-4)


@pytest.mark.slow
def test_model_md_position_form_reference():
    p = solver.Parameters.from_ratios(stiffness_ratio=1485.0, gap=0.010)
    r = solver.simulate(p, T=10.0, impact_power="position")
    assert r.pi_imp == pytest.approx(238_134.8, rel=3e-5)


@pytest.mark.slow
def test_paper_scheme_lands_near_the_first_reference_row():
    """docs/MODEL.md section 5: the paper's scheme (approach 1e-3 m) lands within about 0.5%
    of row 1.  Our impact mean over a run of contact steps (the mean of p at their ends)
    gives -0.51%; the trapezoid over the same points gives +0.71%: the paper's discrete
    mean is not defined precisely enough to pin this below 1%."""
    p = solver.Parameters.from_ratios(stiffness_ratio=1485.0, gap=0.010)
    r = solver.simulate(p, T=10.0, method="paper_rk4")
    assert r.n_imp == 59
    assert r.pi_imp == pytest.approx(3667.676, rel=1e-2)


@pytest.mark.slow
def test_paper_scheme_chatters_where_the_exact_solution_slides():
    """docs/MODEL.md section 2: at 3830 / 0.006, RK4 with dt_impact = 1e-5 counts 14,030 impacts
    where the Filippov solution has 121 and 61 sliding phases; pi_imp agrees to 0.1%."""
    p = solver.Parameters.from_ratios(stiffness_ratio=3830.0, gap=0.006)
    rk4 = solver.simulate(p, T=10.0, method="paper_rk4")
    ev = solver.simulate(p, T=10.0)
    assert rk4.n_imp == 14_030
    assert (ev.n_imp, ev.n_slide) == (121, 61)
    assert rk4.pi_imp == pytest.approx(ev.pi_imp, rel=1e-3)


def test_scipy_with_the_jitted_rhs_is_the_same_model():
    """The benchmark's SciPy runs use the jitted right-hand side; it must agree with the
    independent mass-matrix one."""
    a = simulate_scipy(SLIDING, T=0.3, rtol=1e-10, rhs="numba")
    b = simulate_scipy(SLIDING, T=0.3, rtol=1e-10, rhs="matrix")
    assert (a.n_imp, a.n_slide) == (b.n_imp, b.n_slide)
    assert a.pi_imp == pytest.approx(b.pi_imp, rel=1e-8)
    assert a.pi_elec == pytest.approx(b.pi_elec, rel=1e-10)


@pytest.mark.parametrize(
    "p, T",
    [
        # a contact that ends with S < 0 and v within rounding of 0: once looped until ZENO
        (solver.Parameters(m_c=0.3, m_h=0.5, k_h1=2810.0 * 0.5, gap=0.005), 0.5),
        (
            solver.Parameters.from_ratios(
                stiffness_ratio=3300.0, mass_ratio=0.1, gap=0.004, eccentricity=0.00932
            ),
            0.3,
        ),
    ],
    ids=["robust-2810-0.005", "sensitivity-3300-0.004"],
)
@each_integrator
def test_grazing_switches_complete_and_match_scipy(p, T, integrator):
    ev = solver.simulate(p, T=T, rtol=1e-9, integrator=integrator)
    ref = _scipy(p, T, 1e-10)
    assert ev.ok and solver.simulate(p, T=T, integrator=integrator).ok
    assert (ev.n_imp, ev.n_slide) == (ref.n_imp, ref.n_slide)
    assert ev.pi_imp == pytest.approx(ref.pi_imp, rel=1e-7)
    assert ev.slide_time == pytest.approx(ref.slide_time, abs=1e-8)
