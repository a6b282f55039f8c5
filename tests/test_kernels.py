"""The integrator's pieces alone: controller, switch location and mode classification."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver import Parameters
from solver._event import event_tableau, locate_switch, pi_control, rk_step
from solver._model import (
    CONTACT,
    FREE,
    N_DERIVED,
    SLIDING,
    classify,
    derive,
    hammer_velocity,
    penetration,
    project_angle,
    rhs,
    validity,
)
from solver._tableau import DOPRI5


def _q(**kw):
    q = np.empty(N_DERIVED)
    derive(Parameters(**kw).as_row(), q)
    return q


LOG_1E4 = math.log(1e-4)


@pytest.mark.parametrize("err", [1e-9, 1e-6, 0.1, 0.5, 0.99])  # 1e-9 reaches the cap of 10
def test_controller_grows_accepted_steps_within_bounds(err):
    fac = pi_control(math.log(err), LOG_1E4, 0.2, 0.04, False)
    assert 0.2 <= fac <= 10.0
    assert fac == pytest.approx(min(10.0, 0.9 * err**-0.17 * 1e-4**0.04))


def test_controller_never_grows_right_after_a_rejection():
    assert pi_control(math.log(1e-3), LOG_1E4, 0.2, 0.04, True) == 1.0


@pytest.mark.parametrize("err", [1.5, 10.0, 1e6])
def test_controller_shrinks_rejected_steps_at_most_fivefold(err):
    fac = pi_control(math.log(err), LOG_1E4, 0.2, 0.04, False)
    assert fac == pytest.approx(max(0.2, 0.9 * err**-0.2))
    assert fac < 1.0


def test_step_error_estimate_is_fifth_order_in_h():
    """rk_step returns the squared RMS norm of the embedded estimate, ~ h^10."""
    q = _q()
    y0 = _state(0.7, 0.002, 0.1, 30.0)
    n = len(y0)
    norms = []
    hs = [2e-4, 1e-4, 5e-5]
    for h in hs:
        k = np.zeros((DOPRI5.stages, n))
        rhs(y0, FREE, q, k[0])
        norms.append(
            rk_step(y0, h, FREE, q, DOPRI5.a, DOPRI5.e, k, np.zeros(n), np.ones(n), 1e-6, n)
        )
    slope = np.polyfit(np.log(hs), np.log(norms), 1)[0]
    assert slope == pytest.approx(10.0, abs=0.6)


def test_angle_projection_restores_the_unit_circle():
    y = _state(1.1, 0.0)
    y[5:7] *= 1.0 + 3e-7  # a drift of 6e-7 in r^2
    project_angle(y)
    assert abs(y[5] ** 2 + y[6] ** 2 - 1.0) < 1e-12  # quadratic: O((6e-7)^2)
    project_angle(y)
    assert abs(y[5] ** 2 + y[6] ** 2 - 1.0) < 1e-15
    assert math.atan2(y[5], y[6]) == pytest.approx(1.1, abs=1e-15)


def _state(alpha, h, h_dot=0.0, w=0.0):
    return np.array([alpha, w, 1.0, h, h_dot, math.sin(alpha), math.cos(alpha)])


def test_classify_follows_model_md():
    q = _q(gap=0.0)  # delta = -D + h at alpha = pi, where v = h_dot
    v_tol = 1e-9
    assert classify(_state(math.pi, 0.005, -0.1), q, FREE, v_tol) == CONTACT  # moving in
    assert classify(_state(math.pi, 0.005, +0.1), q, CONTACT, v_tol) == FREE  # moving out
    # at v = 0: S < 0 -> free; 0 < S < -k_i delta -> sliding; S > -k_i delta -> contact
    assert classify(_state(math.pi, -0.001), q, CONTACT, v_tol) == FREE
    assert classify(_state(math.pi, 0.005), q, CONTACT, v_tol) == SLIDING
    assert classify(_state(math.pi, 0.0099999), q, SLIDING, v_tol) == CONTACT


@pytest.mark.parametrize("exclude", [FREE, CONTACT, SLIDING])
@pytest.mark.parametrize("h, valid", [(-0.001, FREE), (0.005, SLIDING), (0.0099999, CONTACT)])
def test_classify_keeps_a_clearly_valid_mode_even_if_just_left(exclude, h, valid):
    assert classify(_state(math.pi, h), _q(gap=0.0), exclude, 1e-9) == valid


def test_classify_breaks_an_exact_tie_away_from_the_mode_just_left():
    q = _q(gap=0.0)
    y = _state(math.pi, 0.0)  # S = 0 exactly, delta = -D: free and sliding both hold
    assert classify(y, q, SLIDING, 1e-9) == FREE  # a sliding exit at F* = 0
    assert classify(y, q, FREE, 1e-9) == SLIDING  # free turning back in at zero force


def test_a_switch_is_located_where_the_validity_function_vanishes():
    q = _q()
    # Free flight toward the barrier at alpha = pi, 0.2 mm from contact.
    y0 = _state(math.pi, -0.0008, -0.5)  # delta = 2e-4 m, v = -0.5 m/s
    n = len(y0)
    k = np.zeros((DOPRI5.stages, n))
    rhs(y0, FREE, q, k[0])
    y1 = np.zeros(n)
    h = 1e-3
    rk_step(y0, h, FREE, q, DOPRI5.a, DOPRI5.e, k, y1, np.ones(n), 1e-6, n)
    g0, g1 = validity(FREE, y0, q), validity(FREE, y1, q)
    assert g0 > 0 >= g1
    out = np.zeros(n)
    tab = event_tableau(DOPRI5)
    theta = locate_switch(y0, k, h, FREE, -1, q, tab, n, g0, g1, 1.0, 1e-15, out)
    assert 0.0 < theta < 1.0
    assert abs(penetration(out, q)) < 1e-12  # the entry is located on delta = 0
    assert hammer_velocity(out, q) < 0.0
    assert theta * h == pytest.approx(2e-4 / 0.5, rel=0.05)  # about delta / |v|
