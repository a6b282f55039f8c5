"""The Runge-Kutta tables check themselves, and DOPRI5 has the orders it claims."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from solver._event import dense_eval, event_tableau
from solver._tableau import DOPRI5, RK4, ButcherTableau


def _one_step(tab: ButcherTableau, f, y0: np.ndarray, h: float):
    k = np.zeros((tab.stages, len(y0)))
    for i in range(tab.stages):
        k[i] = f(y0 + h * tab.a[i, :i] @ k[:i])
    return y0 + h * tab.b @ k, h * tab.e @ k, k


def _f(y):  # y' = A y with a rotation and a decay: exp known in closed form
    return np.array([-0.3 * y[0] + 2.0 * y[1], -2.0 * y[0] - 0.3 * y[1]])


def _exact(y0, t):
    c, s = np.cos(2.0 * t), np.sin(2.0 * t)
    return np.exp(-0.3 * t) * np.array([c * y0[0] + s * y0[1], -s * y0[0] + c * y0[1]])


def _slope(hs, errs):
    return np.polyfit(np.log(hs), np.log(errs), 1)[0]


@pytest.mark.parametrize("tab", [DOPRI5, RK4], ids=lambda t: t.name)
def test_local_error_has_the_claimed_order(tab):
    y0 = np.array([1.0, 0.5])
    hs = np.array([0.2, 0.1, 0.05, 0.025])
    errs = [np.linalg.norm(_one_step(tab, _f, y0, h)[0] - _exact(y0, h)) for h in hs]
    assert _slope(hs, errs) == pytest.approx(tab.order + 1, abs=0.3)


def test_embedded_error_estimate_is_fourth_order():
    y0 = np.array([1.0, 0.5])
    hs = np.array([0.2, 0.1, 0.05, 0.025])
    ests = [np.linalg.norm(_one_step(DOPRI5, _f, y0, h)[1]) for h in hs]
    assert _slope(hs, ests) == pytest.approx(DOPRI5.error_order + 1, abs=0.3)


def test_dense_output_is_fourth_order_inside_the_step():
    y0 = np.array([1.0, 0.5])
    hs = np.array([0.2, 0.1, 0.05, 0.025])
    errs = []
    for h in hs:
        _, _, k = _one_step(DOPRI5, _f, y0, h)
        out = np.zeros(2)
        dense_eval(y0, k, h, 0.37, DOPRI5.dense, 2, out)
        errs.append(np.linalg.norm(out - _exact(y0, 0.37 * h)))
    assert _slope(hs, errs) == pytest.approx(5.0, abs=0.3)


def test_dense_output_reaches_the_step_end():
    y0 = np.array([1.0, 0.5])
    y1, _, k = _one_step(DOPRI5, _f, y0, 0.1)
    out = np.zeros(2)
    dense_eval(y0, k, 0.1, 1.0, DOPRI5.dense, 2, out)
    np.testing.assert_allclose(out, y1, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"c": np.array([0.0, 0.2, 0.3, 0.8, 8 / 9, 1.0, 0.9])}, "row sums"),
        ({"b": DOPRI5.b * 1.01}, "sum to 1"),
        ({"e": DOPRI5.e + 1e-3}, "sum to 0"),
        ({"a": DOPRI5.a + np.triu(np.ones((7, 7)))}, "strictly lower"),
        ({"dense": DOPRI5.dense * 1.1}, "theta = 1"),
    ],
    ids=["c-inconsistent", "b-not-normalised", "e-not-zero-sum", "implicit", "bad-dense"],
)
def test_a_broken_tableau_is_refused(change, message):
    fields = {f.name: getattr(DOPRI5, f.name) for f in dataclasses.fields(DOPRI5)}
    fields = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in fields.items()}
    with pytest.raises(ValueError, match=message):
        ButcherTableau(**{**fields, **change})


def test_the_event_integrator_refuses_a_tableau_that_is_not_fsal():
    with pytest.raises(ValueError, match="needs an FSAL tableau.*'rk4' is not FSAL"):
        event_tableau(RK4)


def test_the_event_integrator_refuses_a_pair_without_an_error_estimate():
    fields = {f.name: getattr(DOPRI5, f.name) for f in dataclasses.fields(DOPRI5)}
    no_error = ButcherTableau(**{**fields, "name": "dopri5-no-error", "e": np.zeros(7)})
    with pytest.raises(ValueError, match="embedded error estimate; 'dopri5-no-error' has none"):
        event_tableau(no_error)


def test_dopri5_is_accepted_as_it_is():
    tab = event_tableau(DOPRI5)
    assert tab.a is DOPRI5.a and tab.e is DOPRI5.e and tab.dense is DOPRI5.dense
    assert tab.expo == DOPRI5.controller_exponent == 0.2
