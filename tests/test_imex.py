"""The IMEX step of the event method (solver/_ark.py): its tables have every order they
claim, coupling conditions included; the step and its Hermite extension converge at their
orders on the model itself, against SciPy; and the circuit is implicit: steps far past the
explicit stability limit stay stable."""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from solver import Parameters, simulate
from solver._ark import ark_step, hermite_dense
from solver._event import event_tableau, rk_step
from solver._model import FREE, N_DERIVED, Q_KE, Q_R, derive, rhs
from solver._tableau import ARK436, ARK548, DOPRI5, AdditiveTableau

PAIRS = [ARK436, ARK548]


# --- order conditions of additive Runge-Kutta pairs ------------------------------------


def _trees(order: int) -> list[tuple]:
    """Rooted trees with ``order`` vertices, each a sorted tuple of its subtrees."""
    if order == 1:
        return [()]

    def parts(n, largest):
        if n == 0:
            yield []
            return
        for p in range(min(n, largest), 0, -1):
            for rest in parts(n - p, p):
                yield [p, *rest]

    out = set()
    for sizes in parts(order - 1, order - 1):
        for children in itertools.product(*[_trees(p) for p in sizes]):
            out.add(tuple(sorted(children)))
    return sorted(out)


def _size(tree) -> int:
    return 1 + sum(_size(c) for c in tree)


def _weights(tree, tables):
    """(Phi, gamma) of ``tree`` for every way of giving each edge one of ``tables``: the
    stage vector of elementary weights and the tree's density."""
    if not tree:
        yield np.ones(tables[0].shape[0]), 1
        return
    per_child = [
        [(a @ phi, g) for phi, g in _weights(child, tables) for a in tables] for child in tree
    ]
    for combo in itertools.product(*per_child):
        phi = np.ones(tables[0].shape[0])
        gamma = _size(tree)
        for v, g in combo:
            phi = phi * v
            gamma *= g
        yield phi, gamma


def _worst_defect(b, tables, order) -> float:
    return max(
        abs(b @ phi - 1.0 / g)
        for p in range(1, order + 1)
        for t in _trees(p)
        for phi, g in _weights(t, tables)
    )


def test_the_tree_count_is_right():
    assert [len(_trees(p)) for p in range(1, 7)] == [1, 1, 2, 4, 9, 20]


@pytest.mark.parametrize("tab", PAIRS, ids=lambda t: t.name)
def test_each_pair_meets_every_order_condition_coupling_included(tab: AdditiveTableau):
    tables = [tab.a, tab.ai]
    assert _worst_defect(tab.b, tables, tab.order) < 1e-14
    assert _worst_defect(tab.b - tab.e, tables, tab.error_order) < 1e-14
    # and no more than that: the checker can fail
    assert _worst_defect(tab.b, tables, tab.order + 1) > 1e-4
    assert _worst_defect(tab.b - tab.e, tables, tab.order) > 1e-4


def test_a_pair_that_is_not_stiffly_accurate_is_refused():
    import dataclasses

    fields = {f.name: getattr(ARK436, f.name) for f in dataclasses.fields(ARK436)}
    ai = ARK436.ai.copy()
    ai[-1, 0] += 1e-3
    ai[-1, 1] -= 1e-3
    with pytest.raises(ValueError, match="stiffly accurate"):
        AdditiveTableau(**{**fields, "ai": ai})


# --- the step on the model -----------------------------------------------------------


@functools.cache
def _start():
    p = Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011)
    return p, simulate(p, T=2.1, integrator="dopri5", rtol=1e-10).final_state


def _setup():
    """The model 2.1 s into a run at the paper's design: mid-flight, on the electrical slow
    manifold (the current settled onto the speed)."""
    p, a = _start()
    q = np.empty(N_DERIVED)
    derive(p.as_row(), q)
    y = np.array([*a, math.sin(a[0]), math.cos(a[0])])
    w_ref = q[0] / q[Q_KE]
    scale = np.array([1.0, w_ref, q[0] / q[Q_R], 0.01, 0.01 * w_ref, 1.0, 1.0])
    return q, y, scale


def _exact(q, y, t):
    def f(_t, yy):
        out = np.zeros(7)
        rhs(yy, FREE, q, out)
        return out

    return solve_ivp(f, (0.0, t), y, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]


def _step(tab, q, y, h):
    et = event_tableau(tab)
    k = np.zeros((et.rows, 7))
    rhs(y, FREE, q, k[0])
    fi = np.zeros(tab.stages)
    y1 = np.zeros(7)
    _, _, scale = _setup()
    err2 = ark_step(y, h, FREE, q, et.a, et.ad, et.b, et.e, et.gamma, k, fi, y1, scale, 1.0, 7)
    return y1, err2, k


def _slope(hs, errs):
    return np.polyfit(np.log(hs), np.log(errs), 1)[0]


@pytest.mark.parametrize("tab", PAIRS, ids=lambda t: t.name)
def test_the_step_has_its_order_where_the_electrical_mode_is_resolved(tab):
    q, y, scale = _setup()
    hs = np.array([4e-4, 2e-4, 1e-4])  # |lambda_f| h <= 0.6
    errs = [np.max(np.abs(_step(tab, q, y, h)[0] - _exact(q, y, h)) / scale) for h in hs]
    assert _slope(hs, errs) == pytest.approx(tab.order + 1, abs=0.6)


@pytest.mark.parametrize("tab", PAIRS, ids=lambda t: t.name)
def test_a_step_ten_times_past_the_explicit_limit_is_stable(tab):
    """DOPRI5 is stable to h ~ 3.3 / 1550 = 2 ms on this model; the IMEX step takes 20 ms
    (|lambda_f| h = 31) with a bounded error, where one DOPRI5 step is off by more than the
    state itself, and at 2 ms its error is DOPRI5's order."""
    q, y, scale = _setup()
    y1, _, _ = _step(tab, q, y, 2e-3)
    assert np.max(np.abs(y1 - _exact(q, y, 2e-3)) / scale) < 3e-5
    y1, _, _ = _step(tab, q, y, 2e-2)
    assert np.max(np.abs(y1 - _exact(q, y, 2e-2)) / scale) < 1e-2
    k = np.zeros((DOPRI5.stages, 7))
    rhs(y, FREE, q, k[0])
    y1 = np.zeros(7)
    rk_step(y, 2e-2, FREE, q, DOPRI5.a, DOPRI5.e, k, y1, scale, 1.0, 7)
    assert np.max(np.abs(y1 - _exact(q, y, 2e-2)) / scale) > 1.0


@pytest.mark.parametrize(
    ("tab", "slopes"),
    [(ARK548, (4.7, 4.0)), (ARK436, (3.9, 3.2))],
    ids=lambda x: getattr(x, "name", ""),
)
def test_the_hermite_extension_converges_inside_the_step(tab, slopes):
    """Inside a step the positions' error falls like h^(p+1) (the ends' own error; the
    quintic's is h^6), the velocities' like h^p: they are the positions' derivatives, so
    the ends' error counts divided by h.  For ARK5(4) (the one offered) that is an extension of
    order 4 in every state; ARK4(3)'s velocities have order 3."""
    q, y, scale = _setup()
    hs = np.array([1e-3, 5e-4, 2.5e-4])
    for theta in (0.37, 0.81):
        pos, vel = [], []
        for h in hs:
            _, _, k = _step(tab, q, y, h)
            out = np.zeros(7)
            hermite_dense(y, k, h, theta, FREE, q, 7, out)
            err = np.abs(out - _exact(q, y, theta * h)) / scale
            pos.append(err[[0, 3]].max())
            vel.append(err[[1, 4]].max())
        assert _slope(hs, pos) > slopes[0]
        assert _slope(hs, vel) > slopes[1]


def test_the_hermite_extension_matches_both_ends_and_is_exact_for_quintic_motion():
    q, y, _ = _setup()
    rng = np.random.default_rng(3)
    ca, ch = rng.normal(size=6), rng.normal(size=6) * 1e-3  # alpha(t), h(t): quintics
    h = 4e-3

    def poly(c, t, d=0):
        return sum(c[i] * math.perm(i, d) * t ** (i - d) for i in range(d, 6))

    def state(t):
        a = poly(ca, t)
        return np.array(
            [a, poly(ca, t, 1), 0.0, poly(ch, t), poly(ch, t, 1), math.sin(a), math.cos(a)]
        )

    def rate(t):
        return np.array(
            [poly(ca, t, 1), poly(ca, t, 2), 0.0, poly(ch, t, 1), poly(ch, t, 2), 0.0, 0.0]
        )

    k = np.zeros((event_tableau(ARK548).rows, 7))
    k[0], k[-2], k[-1] = rate(0.0), state(h), rate(h)
    y0 = state(0.0)
    for theta in (0.0, 0.2, 0.5, 0.9, 1.0):
        out = np.zeros(7)
        hermite_dense(y0, k, h, theta, FREE, q, 7, out)
        want = state(theta * h)
        assert out[[0, 1, 3, 4, 5, 6]] == pytest.approx(
            want[[0, 1, 3, 4, 5, 6]], rel=1e-10, abs=1e-13
        )
