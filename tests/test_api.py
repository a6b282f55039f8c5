"""The public API: errors for bad calls, statuses for failed runs, batch = single runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.cases import IMPACTING, SLIDING

import solver
from solver import Status


def test_unknown_method_lists_the_valid_ones():
    with pytest.raises(ValueError, match="`method` must be one of event, paper_rk4; got 'rk45'"):
        solver.simulate(method="rk45")


def test_unknown_impact_power_lists_the_valid_ones():
    with pytest.raises(ValueError, match="penetration, position, barrier_force; got 'kinetic'"):
        solver.simulate(impact_power="kinetic")


@pytest.mark.parametrize(
    "method, option, valid",
    [("event", "dt_free", "rtol"), ("paper_rk4", "rtol", "dt_impact")],
    ids=["paper-option-to-event", "event-option-to-paper"],
)
def test_unknown_options_list_the_valid_ones(method, option, valid):
    with pytest.raises(TypeError, match=f"unknown option.*'{option}'.*valid options:.*{valid}"):
        solver.simulate(method=method, **{option: 1e-4})


@pytest.mark.parametrize("T", [0.0, -1.0, math.nan, math.inf, "long"])
def test_bad_duration(T):
    with pytest.raises(ValueError, match="`T` must be finite and > 0 s"):
        solver.simulate(T=T)


@pytest.mark.parametrize(
    "method, kw, field",
    [
        ("event", {"rtol": 0.5}, "rtol"),
        ("event", {"rtol": "tight"}, "rtol"),
        ("event", {"max_steps": 0}, "max_steps"),
        ("event", {"max_steps": 2.5}, "max_steps"),
        ("event", {"max_switches": True}, "max_switches"),
        ("event", {"max_switches": 2**64}, "max_switches"),  # beyond the kernels' int64
        ("event", {"max_steps": math.inf}, "max_steps"),
        ("event", {"max_step": -1.0}, "max_step"),
        ("paper_rk4", {"dt_free": -1e-4}, "dt_free"),
        ("paper_rk4", {"dt_impact": math.nan}, "dt_impact"),
        ("paper_rk4", {"approach": -1e-3}, "approach"),
    ],
)
def test_bad_option_values_name_the_option(method, kw, field):
    with pytest.raises(ValueError, match=f"`{field}` must be"):
        solver.simulate(method=method, **kw)


@pytest.mark.parametrize("method", solver.METHODS)
def test_a_run_out_of_steps_says_so(method):
    r = solver.simulate(IMPACTING, method=method, T=0.5, max_steps=50)
    assert r.status is Status.MAX_STEPS and not r.ok
    assert math.isnan(r.pi_imp) and math.isnan(r.pi_elec)
    assert "max_steps" in r.message
    assert r.n_steps == 50 and r.t_end < 0.5


def test_too_many_switches_is_zeno_not_a_hang():
    r = solver.simulate(SLIDING, T=0.5, max_switches=4)
    assert r.status is Status.ZENO
    assert r.n_switches == 5
    assert "max_switches" in r.message


@pytest.mark.parametrize("method", solver.METHODS)
def test_batch_rows_equal_single_runs(method):
    ratios = np.array([1580.0, 3830.0, 703.0])
    gaps = np.array([0.011, 0.006, 0.038])
    b = solver.simulate_batch({"stiffness_ratio": ratios, "gap": gaps}, T=0.5, method=method)
    for i in range(3):
        p = solver.Parameters.from_ratios(stiffness_ratio=ratios[i], gap=gaps[i])
        r = solver.simulate(p, T=0.5, method=method)
        assert (b.pi_imp[i], b.pi_elec[i], b.n_imp[i], b.n_slide[i], b.n_steps[i]) == (
            r.pi_imp,
            r.pi_elec,
            r.n_imp,
            r.n_slide,
            r.n_steps,
        )
        assert b.slide_time[i] == r.slide_time and b.max_penetration[i] == r.max_penetration
    assert b.status.tolist() == [0, 0, 0]


@pytest.mark.parametrize(
    "method, failure",
    [("event", Status.MAX_STEPS), ("paper_rk4", Status.UNSTABLE)],
    ids=["event-runs-out-of-steps", "paper-rk4-above-its-stability-bound"],
)
def test_one_failing_row_leaves_the_others_untouched(method, failure):
    # A barrier damped so hard (c_i = 1e9 N s/m) that contact needs ~1e-9 s steps: the
    # adaptive explicit method spends its budget; the fixed-step one would blow up, so the
    # run is not made (its dt_impact is above RK4's bound on the contact).
    c_i = np.array([1e3, 1e9, 1e3])
    extra = (
        {"max_steps": 300_000, "integrator": "dopri5"}
        if method == "event"
        else {"max_steps": 60_000}
    )
    b = solver.simulate_batch({"c_i": c_i}, base=IMPACTING, method=method, T=0.5, **extra)
    assert b.status.tolist() == [Status.OK, failure, Status.OK]
    assert np.isnan(b.pi_imp[1]) and np.isnan(b.pi_elec[1])
    assert b.pi_imp[0] == b.pi_imp[2] and b.pi_imp[0] > 0
    assert b.messages()[1] == solver.MESSAGES[failure]
    extra.pop("max_steps")
    good = solver.simulate(IMPACTING, method=method, T=0.5, **extra)
    assert b.pi_imp[0] == good.pi_imp and b.pi_elec[0] == good.pi_elec


def test_batch_refuses_bad_columns_before_any_work():
    with pytest.raises(ValueError, match="row 2: `gap` must be finite and >= 0 m"):
        solver.simulate_batch({"gap": [0.01, 0.02, -0.01]})


@pytest.mark.parametrize("method", solver.METHODS)
def test_recording_does_not_change_the_run(method):
    plain = solver.simulate(SLIDING, method=method, T=0.3)
    rec = solver.simulate(SLIDING, method=method, T=0.3, record=True)
    assert rec.pi_imp == plain.pi_imp and rec.n_steps == plain.n_steps
    tr = rec.trajectory
    assert tr.t[0] == 0.0 and tr.t[-1] == pytest.approx(0.3, abs=1e-12)
    assert np.all(np.diff(tr.t) >= 0.0)
    columns = (tr.t, tr.alpha, tr.alpha_dot, tr.current, tr.h, tr.h_dot, tr.mode, tr.barrier_force)
    assert len({len(c) for c in columns}) == 1
    assert set(np.unique(tr.mode)) <= {0, 1, 2}
    assert np.all(tr.barrier_force[tr.mode == 0] == 0.0)
    fb = tr.barrier_force[tr.mode != 0]
    assert np.all(fb >= -1e-12 * fb.max())  # >= 0 up to rounding at a sliding exit (F* = 0)
    if method == "event":
        assert 2 in tr.mode  # this design slides during the start-up transient


def test_the_position_form_is_the_formula_as_printed():
    pen = solver.simulate(IMPACTING, T=0.5)
    pos = solver.simulate(IMPACTING, T=0.5, impact_power="position")
    assert pos.pi_imp == pen.pi_imp_position and pen.pi_imp == pos.pi_imp_penetration
    assert pos.pi_imp > 10 * pen.pi_imp  # grows with g regardless of the impact (docs/MODEL.md s3)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"T": True}, "T"),
        ({"max_step": True}, "max_step"),
        ({"audit": "no"}, "audit"),
        ({"max_steps": 1.5e6 + 0.5}, "max_steps"),
    ],
)
def test_booleans_strings_and_fractions_are_not_numbers(kw, field):
    with pytest.raises(ValueError, match=f"`{field}` must be"):
        solver.simulate(**kw)


def test_integral_floats_and_numpy_scalars_are_numbers():
    r = solver.simulate(IMPACTING, T=np.float32(0.05), rtol=np.float32(1e-5), max_steps=1e6)
    assert r.ok
    assert solver.simulate(IMPACTING, T=0.05, method="paper_rk4", approach=0.0).ok


@pytest.mark.parametrize("bad", [True, "2.4", None])
def test_parameters_refuse_non_numbers(bad):
    with pytest.raises(ValueError, match="`nu` must be a real number"):
        solver.Parameters(nu=bad)


def test_a_non_numeric_column_is_named():
    with pytest.raises(ValueError, match="column `gap` must hold real numbers"):
        solver.parameter_rows({"gap": ["a"]})


def test_absurd_parameters_are_value_errors_as_documented():
    with pytest.raises(ValueError, match="`k_i` must be finite and > 0"):
        solver.Parameters(k_i=10**400)  # beyond a float
    with pytest.raises(ValueError, match="column `gap` must hold real numbers"):
        solver.simulate_batch({"gap": [True, False]})  # as Parameters refuses booleans
