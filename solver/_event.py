"""The event-located integrator: an embedded Runge-Kutta pair, a PI step-size controller,
and a driver that finds mode switches by root-finding on the dense output.

Three pieces, each testable alone (``rk_step``, ``pi_control``, ``integrate``):

* the step computes y1 and the embedded error estimate from a tableau (``_tableau``): any
  explicit embedded pair that is FSAL and has a continuous extension (``rk_step``,
  ``dense_eval``), or an additive IMEX pair implicit in the armature circuit (``_ark``);
  ``event_tableau`` checks;
* the controller accepts or rejects and picks the next step;
* the driver, after each accepted step, evaluates the current mode's validity function
  (``_model.validity``).  If it is <= 0 at the step end, the switch time is the root of the
  validity function along the step's dense output (Illinois regula falsi), the state there
  is the dense output, and the next mode is decided from that state (``_model.classify``).

Metrics are exact functionals of the state at the switch times, so they need no extra
quadrature states (``close_phase``, ``_output.write_metrics``):

* impact j's mean penetration-form power: (1/(t_e-t_b)) int k_i delta v dt
  = k_i (delta_e^2 - delta_b^2) / (2 (t_e - t_b)), because delta' = v (``_model``);
  position form: k_i ((delta_e-g)^2 - (delta_b-g)^2) / (2 (t_e - t_b)).
  The barrier-force form adds the damper's (1/(t_e-t_b)) int c_i v^2 dt, which has no
  closed form: when asked for (``EventOptions.barrier_power``), 3-point Gauss-Legendre on
  each contact step's dense output (``_v2_integral``).  v^2 is not a polynomial of degree
  <= 5 in theta (v is a product of states), so the rule is not exact, but its error is of
  high order in the step; the default path pays one untaken branch per step.
* pi_elec = (nu/T) int c dt, and integrating l c' = nu - r c - k_e alpha' over [0, T] gives
  int c dt = (nu T - k_e (alpha(T) - alpha(0)) - l (c(T) - c(0))) / r.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from . import _layout as L
from ._ark import _GAUSS_W, _GAUSS_X, ark_step, explicit_stage, hermite_dense
from ._cache import kernel
from ._model import (
    CONTACT,
    FREE,
    N_DERIVED,
    N_STATE,
    Q_CI,
    Q_CINT,
    Q_D,
    Q_GAP,
    Q_KE,
    Q_KH1,
    Q_KH3,
    Q_KI,
    Q_NU,
    Q_R,
    Q_VMIX,
    SLIDING,
    classify,
    derive,
    hammer_velocity,
    hold_sliding,
    initial_state,
    penetration,
    project_angle,
    rates,
    suspension_force,
    validity,
)
from ._model import eval_rhs as _eval_rhs
from ._output import Tally, deeper, no_recorder, record, write_metrics
from ._tableau import AdditiveTableau, ButcherTableau

N_AUDIT = 3  # audit quadratures, after the N_STATE integrated states


class EventTableau(NamedTuple):
    """A method as the kernel takes it (``event_tableau``).  kind 0 (EXPLICIT): an explicit
    embedded pair whose last stage is f(y1) (FSAL) and whose continuous extension locates
    the switches (``rk_step``, ``dense_eval``).  kind 1 (IMEX): an additive pair, implicit
    in the electrical block, with the Hermite extension (``_ark``), as an ``ImexTableau``.
    Either way ``k`` has ``rows`` rows, the first f(y0) and the last f(y1) once a step is
    accepted."""

    kind: int
    a: np.ndarray  # (s, s) the explicit table
    ad: np.ndarray  # (s, s) implicit minus explicit table (IMEX; empty otherwise)
    b: np.ndarray  # (s,)
    e: np.ndarray  # (s,) error weights b - b_hat
    gamma: float  # the implicit diagonal (IMEX)
    dense: np.ndarray  # (s, d) dense-output coefficients (EXPLICIT; empty otherwise)
    expo: float  # the controller exponent 1 / (error_order + 1)
    rows: int  # rows of the stage array k


class EventOptions(NamedTuple):
    """A run's settings as the kernel takes them (the facade validates them).  The energy
    audit is not one of them: it is a constant of each driver (``DRIVERS``), so a run without
    it compiles none of the audit's branches."""

    t_end: float  # s
    rtol: float
    max_steps: int
    max_switches: int
    h_max: float  # s
    beta: float  # the PI controller's beta
    velocity_mix: float  # 0: the exact v decides contact; 1: eq. (13)'s printed velocity
    barrier_power: bool  # integrate int c_i v^2 dt over impacts (the barrier-force form)


class ImexTableau(EventTableau):
    """An ``EventTableau`` of kind IMEX.  Its own class is its own numba type, so each kernel
    that takes a tableau is compiled for the one continuous extension its kind has
    (``continuous``), and an explicit run compiles no Hermite extension."""

    __slots__ = ()


EXPLICIT = 0
IMEX = 1


def _frozen(arr: np.ndarray) -> np.ndarray:
    out = np.ascontiguousarray(arr, dtype=np.float64)
    out.setflags(write=False)  # one numba type for every method's arrays
    return out


def event_tableau(tab: ButcherTableau | AdditiveTableau) -> EventTableau:
    """Check that the driver can step with ``tab`` and return its kernel arrays.

    For an explicit pair the driver reuses the last stage as the next step's first
    (``k[0] = k[s-1]`` after an accepted step), so it needs an FSAL pair; it also needs an
    error estimate and a dense output to locate switches on.  An additive pair brings its
    own f(y1) and continuous extension (``_ark``)."""
    if isinstance(tab, AdditiveTableau):
        s = tab.stages
        return ImexTableau(
            IMEX,
            _frozen(tab.a),
            _frozen(np.tril(tab.ai - tab.a, -1)),
            _frozen(tab.b),
            _frozen(tab.e),
            tab.gamma,
            _frozen(np.zeros((0, 0))),
            tab.controller_exponent,
            s + 2,
        )
    if not tab.fsal:
        raise ValueError(
            f"the event integrator needs an FSAL tableau (its last stage f(y1) is reused as "
            f"the next step's first); {tab.name!r} is not FSAL"
        )
    if tab.error_order < 1 or not np.any(tab.e):
        raise ValueError(
            f"the event integrator needs an embedded error estimate; {tab.name!r} has none"
        )
    return EventTableau(
        EXPLICIT,
        _frozen(tab.a),
        _frozen(np.zeros((0, 0))),
        _frozen(tab.b),
        _frozen(tab.e),
        0.0,
        _frozen(tab.dense),
        tab.controller_exponent,
        tab.stages,
    )


@kernel(inline="always", fastmath={"contract"})
def rk_step(y, h, mode, q, a, e, k, ytmp, scale, rtol, n):
    """One step of the embedded pair from y with k[0] = f(y).  Writes the stages into k and
    y1 into ytmp (the last stage's argument, FSAL); returns the *square* of the RMS error
    norm over the states but alpha, each weighted by rtol * max(scale_m, |y_m|, |y1_m|)
    (the controller needs only its log).  alpha itself is left out: its magnitude grows
    without bound, and its error shows in sin and cos alpha, which are weighted by rtol
    absolutely (scale 1).

    Inlined with ``n`` a constant at each call site, so the loops have fixed trip counts:
    that halves the cost of a step against a runtime ``n`` (``scripts/bench_solver.py``)."""
    s = a.shape[0]
    for i in range(1, s):
        explicit_stage(y, h, a, k, i, n, ytmp)
        _eval_rhs(ytmp, mode, q, n, k[i])
    err2 = 0.0
    for m in range(1, N_STATE):
        acc = 0.0
        for j in range(s):
            acc += e[j] * k[j, m]
        sc = rtol * max(scale[m], abs(y[m]), abs(ytmp[m]))
        r = h * acc / sc
        err2 += r * r
    return err2 / (N_STATE - 1)  # the squared norm: the controller needs only its log


@kernel(fastmath={"contract"})
def pi_control(log_err, log_err_prev, expo, beta, rejected_last):
    """Step factor of Gustafsson's PI controller as in Hairer's DOPRI5, from the logs of
    this and the last accepted step's error norms: 0.9 err^-(expo - 0.75 beta)
    err_prev^beta on acceptance (err <= 1), clamped to [0.2, 10] and to <= 1 right after a
    rejection; 0.9 err^-expo (>= 0.2) on rejection.  Logs, because the caller keeps
    log(err) for the next step: one log and one exp per step instead of two powers."""
    if log_err <= 0.0:
        e = max(log_err, -23.0)  # err >= 1e-10
        fac = 0.9 * math.exp(beta * log_err_prev - (expo - 0.75 * beta) * e)
        fac = min(10.0, max(0.2, fac))
        if rejected_last:
            fac = min(1.0, fac)
        return fac
    return max(0.2, 0.9 * math.exp(-expo * log_err))


@kernel(fastmath={"contract"})
def dense_eval(y0, k, h, theta, dense, n, out):
    """The continuous extension y(t0 + theta h) = y0 + h sum_i b_i(theta) k_i."""
    for m in range(n):
        out[m] = y0[m]
    d = dense.shape[1]
    for i in range(k.shape[0]):
        bi = 0.0
        th = theta
        for j in range(d):
            bi += dense[i, j] * th
            th *= theta
        if bi != 0.0:
            for m in range(n):
                out[m] += h * bi * k[i, m]


def continuous(tab, y0, k, h, theta, mode, q, n, out):
    """The method's continuous extension y(t0 + theta h) on an accepted step in ``mode``:
    ``dense_eval`` for an explicit pair, ``hermite_dense`` for an ``ImexTableau``.  In
    compiled code the tableau's type chooses (``_continuous``)."""
    if isinstance(tab, ImexTableau):
        hermite_dense(y0, k, h, theta, mode, q, n, out)
    else:
        dense_eval(y0, k, h, theta, tab.dense, n, out)


@overload(continuous, jit_options={"fastmath": {"contract"}, "error_model": "numpy"})
def _continuous(tab, y0, k, h, theta, mode, q, n, out):
    """``continuous`` in compiled code, chosen when the caller is typed: a kernel compiled
    for an explicit tableau holds no IMEX extension, and the other way round."""
    if getattr(tab, "instance_class", None) is ImexTableau:

        def imex(tab, y0, k, h, theta, mode, q, n, out):
            hermite_dense(y0, k, h, theta, mode, q, n, out)

        return imex

    def explicit(tab, y0, k, h, theta, mode, q, n, out):
        dense_eval(y0, k, h, theta, tab.dense, n, out)

    return explicit


@kernel(fastmath={"contract"})
def _boundary(mode, which, y, q):
    """The function whose root is the switch: ``mode``'s validity, or (which >= 0) one edge
    of its region (``_edge``), for an exit hidden inside a step."""
    if which < 0:
        return validity(mode, y, q)
    return _edge(which, y, y, q)[0]


@kernel(fastmath={"contract"})
def locate_switch(y0, k, h, mode, which, q, tab, n, g0, g1, th_hi, t_tol, out):
    """Root of ``validity(mode)`` (which < 0) or of edge ``which`` of its region along the
    dense output, with g(0) = g0 > 0 >= g1 = g(th_hi), th_hi in (0, 1] (below 1 for an
    exit hidden inside the step).

    Illinois regula falsi; returns theta of the bracket's invalid end (g <= 0) so the state
    handed to the classifier has really left ``mode``'s region; ``out`` holds that state.
    """
    lo = 0.0
    hi = th_hi
    glo = g0
    ghi = g1
    side = 0
    for _ in range(200):
        if (hi - lo) * h <= t_tol:
            break
        th = (lo * ghi - hi * glo) / (ghi - glo)
        if not (lo < th < hi):
            th = 0.5 * (lo + hi)
        continuous(tab, y0, k, h, th, mode, q, n, out)
        gt = _boundary(mode, which, out, q)
        if gt > 0.0:
            lo = th
            glo = gt
            if side == -1:
                ghi *= 0.5
            side = -1
        else:
            hi = th
            ghi = gt
            if side == 1:
                glo *= 0.5
            side = 1
            if gt == 0.0:
                break
    continuous(tab, y0, k, h, hi, mode, q, n, out)
    return hi


@kernel(fastmath={"contract"})
def _v2_integral(y0, k, h, theta, tab, q, tmp):
    """int v^2 dt (m^2/s) over [t0, t0 + theta h] of a step, on its dense output: 3-point
    Gauss-Legendre."""
    acc = 0.0
    contact, n = np.int64(CONTACT), np.int64(N_STATE)  # not literals (``integrate``)
    for i in range(3):
        continuous(tab, y0, k, h, theta * _GAUSS_X[i], contact, q, n, tmp)
        v = hammer_velocity(tmp, q)
        acc += _GAUSS_W[i] * v * v
    return acc * theta * h


_INV_PHI = 0.6180339887498949  # golden section


@kernel(fastmath={"contract"})
def _edge(which, y, f, q):
    """(value, rate) of one edge of a mode's region, from a state y and its rates f: the
    edges a trajectory can cross and cross back within one step (a hidden exit).
    0: delta (free; its rate is v), 1: -v (contact, exact velocity), 2: S (the sliding
    band's lower edge), 3: -k_i delta - S (its upper edge), 4: -delta (contact under the
    printed velocity, where delta = 0 bounds it)."""
    d = q[Q_D]
    v = hammer_velocity(y, q)
    if which == 0:
        return penetration(y, q), v
    if which == 4:
        return -penetration(y, q), -v
    if which == 1:
        dv = f[4] - d * (f[1] * y[5] + y[1] * y[1] * y[6])
        return -v, -dv
    ds = q[Q_CINT] * f[4] + (q[Q_KH1] + 3.0 * q[Q_KH3] * y[3] * y[3]) * y[4]
    if which == 2:
        return suspension_force(y, q), ds
    return -q[Q_KI] * penetration(y, q) - suspension_force(y, q), -q[Q_KI] * v - ds


@kernel(fastmath={"contract"})
def _hermite_minimum(c0, c1, m0, m1):
    """The minimum over (0, 1) of the cubic with values c0, c1 and slopes m0 < 0 < m1 at
    theta = 0, 1: its error against the step's smooth edge is O(h^4), far below the
    margin the caller leaves (a tenth of h times the edge's rate)."""
    a = 6.0 * c0 + 3.0 * m0 - 6.0 * c1 + 3.0 * m1
    b = -6.0 * c0 - 4.0 * m0 + 6.0 * c1 - 2.0 * m1
    if abs(a) < 1e-300:
        th = -m0 / b
    else:
        disc = math.sqrt(max(b * b - 4.0 * a * m0, 0.0))
        th = (-b + disc) / (2.0 * a) if a > 0.0 else (-b - disc) / (2.0 * a)
        if not (0.0 < th < 1.0):
            th = -m0 / (m1 - m0)
    t2 = th * th
    t3 = t2 * th
    return (
        (2.0 * t3 - 3.0 * t2 + 1.0) * c0
        + (t3 - 2.0 * t2 + th) * m0
        + (-2.0 * t3 + 3.0 * t2) * c1
        + (t3 - t2) * m1
    )


@kernel(fastmath={"contract"})
def _edge_minimum(which, y0, k, h, tab, q, tmp):
    """theta of the smallest value of edge ``which`` along the step (golden section on the
    dense output; the caller has seen that edge fall at the step start and rise at its
    end), and that value."""
    free, n = np.int64(FREE), np.int64(N_STATE)  # not literals (``integrate``)
    lo = 0.0
    hi = 1.0
    a = hi - _INV_PHI * (hi - lo)
    b = lo + _INV_PHI * (hi - lo)
    continuous(tab, y0, k, h, a, free, q, n, tmp)
    fa = _edge(which, tmp, tmp, q)[0]
    continuous(tab, y0, k, h, b, free, q, n, tmp)
    fb = _edge(which, tmp, tmp, q)[0]
    for _ in range(40):
        if (hi - lo) * h <= 1e-9 * h + 1e-15:
            break
        if fa <= 0.0 or fb <= 0.0:
            break  # already below the edge: that is all the caller needs
        if fa < fb:
            hi = b
            b = a
            fb = fa
            a = hi - _INV_PHI * (hi - lo)
            continuous(tab, y0, k, h, a, free, q, n, tmp)
            fa = _edge(which, tmp, tmp, q)[0]
        else:
            lo = a
            a = b
            fa = fb
            b = lo + _INV_PHI * (hi - lo)
            continuous(tab, y0, k, h, b, free, q, n, tmp)
            fb = _edge(which, tmp, tmp, q)[0]
    return (a, fa) if fa < fb else (b, fb)


@kernel(fastmath={"contract"})
def may_hide_exit(mode, y0, y1, k, q):
    """The cheap first test of ``hidden_exit``, at each step's end: can an edge of
    the mode's region have a minimum inside this step?  Free: delta > 0 at the start and v
    (its rate) rising through 0; contact and sliding: an edge's rate changing sign the same
    way, from the stages.  The same conditions as ``hidden_exit``'s, which repeats them
    with the values it needs next; the caller has already seen v rise through 0 for free
    (from the v it carries from step to step)."""
    if mode == FREE:
        return (
            penetration(y0, q) > 0.0
            and hammer_velocity(y0, q) < 0.0
            and hammer_velocity(y1, q) > 0.0
        )
    if mode == CONTACT:
        if q[Q_VMIX] != 0.0:  # edge -delta, rate -v
            return hammer_velocity(y0, q) > 0.0 > hammer_velocity(y1, q)
        # edge -v, rate -v': v' = h'' - D (alpha'' sin + alpha_dot^2 cos), from the stages
        s = k.shape[0]
        d = q[Q_D]
        a0 = k[0, 4] - d * (k[0, 1] * y0[5] + y0[1] * y0[1] * y0[6])
        a1 = k[s - 1, 4] - d * (k[s - 1, 1] * y1[5] + y1[1] * y1[1] * y1[6])
        return a0 > 0.0 > a1
    if q[Q_VMIX] != 0.0:
        return False  # sliding on the printed velocity: its edges are not tracked
    # sliding: S' = c_int h'' + (k_h1 + 3 k_h3 h^2) h_dot, for the edges S and -k_i delta - S
    s = k.shape[0]
    ds0 = q[Q_CINT] * k[0, 4] + (q[Q_KH1] + 3.0 * q[Q_KH3] * y0[3] * y0[3]) * y0[4]
    ds1 = q[Q_CINT] * k[s - 1, 4] + (q[Q_KH1] + 3.0 * q[Q_KH3] * y1[3] * y1[3]) * y1[4]
    if ds0 < 0.0 < ds1:
        return True
    return -q[Q_KI] * hammer_velocity(y0, q) - ds0 < 0.0 < -q[Q_KI] * hammer_velocity(y1, q) - ds1


@kernel(fastmath={"contract"})
def hidden_exit(mode, y0, y1, k, h, tab, q, tmp):
    """(theta, edge, value at the step start, value at theta) for an edge of ``mode``'s
    region crossed inside an accepted step whose ends are both inside it (a grazing contact
    that begins and ends between two step ends): theta in (0, 1) is a point beyond the
    edge, so the crossing is the edge's root in (0, theta).  (0.0, -1, 0.0, 0.0) if none.

    Each edge that can be crossed and crossed back (``_edge``) is checked from what the
    step already has: its value and rate at both ends (the rates are the first and last
    stages, FSAL).  Only an edge positive at the step start (free inside the barrier with
    v > 0 holds by v, not by delta) that falls at the start and rises at the end, and whose
    values could reach 0 within the step at the larger end rate (a bound with a 1.5 margin),
    is searched on the dense output (``_edge_minimum``); the search is done only then, so a
    step pays a few multiplications.  ``tmp`` is scratch."""
    s = k.shape[0]
    printed = q[Q_VMIX] != 0.0
    first = 0
    last = 0
    if mode == FREE:
        first = 0
        last = 0
    elif mode == CONTACT:
        first = 4 if printed else 1
        last = first
    elif printed:
        return 0.0, -1, 0.0, 0.0  # sliding on the printed velocity: edges not tracked here
    else:
        first = 2
        last = 3
    for which in range(first, last + 1):
        c0, r0 = _edge(which, y0, k[0], q)
        c1, r1 = _edge(which, y1, k[s - 1], q)
        if not (r0 < 0.0 < r1 and c0 > 0.0):
            continue  # no interior minimum, or the region holds by another edge here
        if min(c0, c1) - 1.5 * h * max(-r0, r1) > 0.0:
            continue  # it cannot reach 0 within this step
        if _hermite_minimum(c0, c1, h * r0, h * r1) > 0.1 * h * max(-r0, r1):
            continue  # its cubic through the ends' values and rates stays well above 0
        th, c = _edge_minimum(which, y0, k, h, tab, q, tmp)
        if c <= 0.0:
            return th, which, c0, c
    return 0.0, -1, 0.0, 0.0


@kernel(fastmath={"contract"})
def close_phase(tally, mode, t_b, t_e, delta_b, delta_e, ki, gap, damper):
    """``tally`` with the contact or sliding phase [t_b, t_e] counted, if it lasted: it ends
    at t_e (a switch, or the end of the run); delta_b, delta_e are the penetrations (m) at
    its ends, and ``damper`` the phase's int c_i v^2 dt (J; 0 unless integrated).

    An impact's mean penetration-form power is exact from its ends, because delta' = v:
    (1/(t_e-t_b)) int k_i delta v dt = k_i (delta_e^2 - delta_b^2) / (2 (t_e - t_b)); the
    position form is k_i ((delta_e-g)^2 - (delta_b-g)^2) / (2 (t_e - t_b)); the
    barrier-force form, the whole power (k_i delta + c_i v) v the barrier absorbs, is the
    penetration form plus damper / (t_e - t_b)."""
    if t_e > t_b:
        if mode == CONTACT:
            dur = t_e - t_b
            pen = ki * (delta_e * delta_e - delta_b * delta_b) / (2.0 * dur)
            pos = ki * ((delta_e - gap) ** 2 - (delta_b - gap) ** 2) / (2.0 * dur)
            return Tally(
                tally.n_imp + 1.0,
                tally.n_slide,
                tally.sum_pen + pen,
                tally.sum_pos + pos,
                tally.slide_time,
                tally.max_pen,
                tally.sum_bar + pen + damper / dur,
            )
        if mode == SLIDING:
            return Tally(
                tally.n_imp,
                tally.n_slide + 1.0,
                tally.sum_pen,
                tally.sum_pos,
                tally.slide_time + (t_e - t_b),
                tally.max_pen,
                tally.sum_bar,
            )
    return tally


def _driver(imex, audit):
    """The driver for one kind of method, with or without the energy audit: ``imex`` and
    ``audit`` are constants of the compiled code, so the explicit driver carries no IMEX
    step (which nearly doubled its compile time) and a driver without the audit none of its
    branches; the tableau's type picks the continuous extension (``continuous``)."""

    @kernel(fastmath={"contract"})
    def integrate(p, tab, opts, rec, out):
        """Integrate one run (parameter row ``p``) from paper eq. (14) to ``opts.t_end`` with
        the ``EventTableau`` tab, and the energy audit's quadratures if the driver's
        ``audit``; record it into the ``Recorder`` rec (capacity 0: count the rows only) and
        write its metrics into the output row ``out``."""
        a, e, expo = tab.a, tab.e, tab.expo
        t_end, rtol, h_max = opts.t_end, opts.rtol, opts.h_max
        max_steps, max_switches, beta = opts.max_steps, opts.max_switches, opts.beta
        bar = opts.barrier_power
        q = np.empty(N_DERIVED)
        derive(p, q)
        q[Q_VMIX] = opts.velocity_mix
        # the integrated states (and the audit's after them), and the states alone; int64s,
        # not literals (a literal n made a slower step loop, scripts/bench_solver.py)
        n = np.int64(N_STATE + N_AUDIT if audit else N_STATE)
        n_rhs = np.int64(N_STATE)
        last = tab.rows - 1  # k's row of f(y1)
        cap = rec.t.shape[0]
        d = q[Q_D]
        gap = q[Q_GAP]
        ki = q[Q_KI]
        ci = q[Q_CI]
        w_ref = q[Q_NU] / q[Q_KE]
        scale = np.array([1.0, w_ref, q[Q_NU] / q[Q_R], d, d * w_ref, 1.0, 1.0])
        v_tol = 1e-6 * d * w_ref

        y = np.zeros(n)
        y1 = np.zeros(n)
        ysw = np.zeros(n)
        gtmp = np.zeros(N_STATE)
        k = np.zeros((tab.rows, n))
        fi = np.zeros(a.shape[0])  # the IMEX step's implicit part at each stage
        initial_state(q, y)
        c0 = y[2]
        # np.int64 and np.bool_, not literals: a literal argument would have numba compile each
        # callee once for it and once more for the int64 the loop's phases unify it to
        mode = np.int64(FREE)
        fb = rates(y, mode, q, n, k[0])

        t = 0.0
        h = min(1e-5, h_max, t_end)
        log_err_prev = math.log(1e-4)
        rejected_last = np.bool_(False)
        status = L.ST_OK
        n_steps = 0
        n_rej = 0
        n_sw = 0
        n_rec = record(rec, np.int64(0), t, y, mode, fb)
        h_entry = np.zeros(3)  # first accepted step of the last phase in each mode
        fresh = False

        v_prev = hammer_velocity(y, q)  # v at the current step's start (hidden exits)
        tally = Tally(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        t_phase = 0.0  # start of the current contact or sliding phase
        delta_b = 0.0  # penetration at the start of the current contact phase
        v2 = 0.0  # int v^2 dt over the current contact phase (barrier_power only)

        while t < t_end:
            if n_steps >= max_steps:
                status = L.ST_MAX_STEPS
                break
            h = min(h, h_max)
            if t + 1.01 * h >= t_end:
                h = t_end - t
            n_steps += 1
            if imex:
                if audit:
                    err2 = ark_step(
                        y,
                        h,
                        mode,
                        q,
                        a,
                        tab.ad,
                        tab.b,
                        e,
                        tab.gamma,
                        k,
                        fi,
                        y1,
                        scale,
                        rtol,
                        N_STATE + N_AUDIT,
                    )
                else:
                    err2 = ark_step(
                        y,
                        h,
                        mode,
                        q,
                        a,
                        tab.ad,
                        tab.b,
                        e,
                        tab.gamma,
                        k,
                        fi,
                        y1,
                        scale,
                        rtol,
                        N_STATE,
                    )
            elif audit:
                err2 = rk_step(y, h, mode, q, a, e, k, y1, scale, rtol, N_STATE + N_AUDIT)
            else:
                err2 = rk_step(y, h, mode, q, a, e, k, y1, scale, rtol, N_STATE)
            if not math.isfinite(err2):
                n_rej += 1
                rejected_last = True
                h *= 0.2
                if h < 1e-14 * (1.0 + t):
                    status = L.ST_NONFINITE
                    break
                continue
            log_err = 0.5 * math.log(max(err2, 1e-300))
            fac = pi_control(log_err, log_err_prev, expo, beta, rejected_last)
            if err2 > 1.0:
                n_rej += 1
                rejected_last = True
                h *= fac
                if h < 1e-14 * (1.0 + t):
                    status = L.ST_STEP_TOO_SMALL
                    break
                continue
            rejected_last = False
            log_err_prev = max(log_err, -9.210340371976182)  # err_prev >= 1e-4
            if fresh:
                h_entry[mode] = h
                fresh = False

            g1 = validity(mode, y1, q)
            th_hi = 1.0
            edge = -1
            g0 = 0.0
            if g1 > 0.0:
                # both ends inside the mode's region: was it left and re-entered in between?
                which = -1
                v_end = hammer_velocity(y1, q)
                rising = v_prev < 0.0 < v_end  # delta' = v rises through 0: delta's minimum
                v_prev = v_end
                if (rising or mode != FREE) and may_hide_exit(mode, y, y1, k, q):
                    th, which, edge0, edge_th = hidden_exit(mode, y, y1, k, h, tab, q, gtmp)
                if which >= 0:
                    edge = which
                    th_hi = th
                    g0 = edge0
                    g1 = edge_th
            if g1 > 0.0:
                if bar and mode == CONTACT:
                    v2 += _v2_integral(y, k, h, 1.0, tab, q, gtmp)
                t = t + h if t + h < t_end else t_end
                for m in range(n):
                    y[m] = y1[m]
                    k[0, m] = k[last, m]
                project_angle(y)
                if imex:
                    if mode == SLIDING:
                        # back onto the sliding surface u = 0, which the IMEX stages hold only to
                        # the step's error (the explicit pair keeps it to rounding)
                        hold_sliding(y, q)
                        rates(y, mode, q, n, k[0])
                if cap > 0:
                    fb = rates(y, mode, q, n_rhs, y1)
                    n_rec = record(rec, n_rec, t, y, mode, fb)
                else:
                    n_rec += 1  # count only: the facade sizes the buffers from a first pass
                h *= fac
                continue

            # The mode's region was left during this step: locate the switch.
            if edge < 0:
                g0 = validity(mode, y, q)
            if g0 <= 0.0:
                if t == t_phase and h > 1e-10 * (1.0 + t):
                    # A phase that looks invalid at its own start (a grazing switch, rounding):
                    # look closer with a shorter step instead of switching back at once.
                    h *= 0.25
                    n_rej += 1
                    continue
                theta = 0.0  # already outside at the step start
                for m in range(n):
                    ysw[m] = y[m]
            else:
                # (no projection of sin/cos here: it would move the state off the bracket's
                # invalid end; the next accepted step projects)
                theta = locate_switch(
                    y, k, h, mode, edge, q, tab, n, g0, g1, th_hi, 1e-14 * (1.0 + t), ysw
                )
                if bar and mode == CONTACT:
                    v2 += _v2_integral(y, k, h, theta, tab, q, gtmp)
            t_sw = t + theta * h
            if imex:
                if mode == SLIDING:
                    # A sliding phase holds u = 0 exactly: what the integrator left of u at its
                    # end is error (and its sign would decide the next mode).  Back onto u = 0.
                    hold_sliding(ysw, q)
            delta = penetration(ysw, q)
            if cap > 0:
                fb = rates(ysw, mode, q, n_rhs, y1)
            n_rec = record(rec, n_rec, t_sw, ysw, mode, fb)

            tally = deeper(
                close_phase(tally, mode, t_phase, t_sw, delta_b, delta, ki, gap, ci * v2), -delta
            )
            v2 = 0.0

            new_mode = classify(ysw, q, mode, v_tol)
            n_sw += 1
            t = t_sw
            for m in range(n):
                y[m] = ysw[m]
            if n_sw > max_switches:
                status = L.ST_ZENO
                break
            if imex:
                if new_mode == SLIDING:
                    hold_sliding(y, q)  # the grazing u at its start, within v_tol of 0, is 0
            mode = new_mode
            t_phase = t
            delta_b = delta
            fb = rates(y, mode, q, n, k[0])
            n_rec = record(rec, n_rec, t, y, mode, fb)
            v_prev = hammer_velocity(y, q)
            # Start the new phase with the step that worked at the start of the last phase in
            # this mode: impacts repeat nearly alike, and contact is ~10x faster than flight.
            h = h_entry[mode] if h_entry[mode] > 0.0 else max(h * fac, 1e-12)
            fresh = True

        # Close a phase still open at the end of the run (an open impact's deepest point so far
        # is its end: switches update the maximum otherwise).
        delta = penetration(y, q)
        if mode == CONTACT and t > t_phase:
            tally = deeper(tally, -delta)
        tally = close_phase(tally, mode, t_phase, t, delta_b, delta, ki, gap, ci * v2)
        write_metrics(out, q, status, t_end, t, y, c0, n, tally, n_steps, n_rej, n_sw, n_rec, bar)

    return integrate


# The drivers, keyed by (imex, audit)
DRIVERS = {(imex, audit): _driver(imex, audit) for imex in (False, True) for audit in (False, True)}
integrate = DRIVERS[False, False]
integrate_imex = DRIVERS[True, False]


@kernel(fastmath={"contract"})
def integrate_batch(rows, tab, opts, out):
    """``integrate`` over each parameter row with an explicit pair, unrecorded; one row's
    failure is only its status."""
    rec = no_recorder()
    for i in range(rows.shape[0]):
        integrate(rows[i], tab, opts, rec, out[i])


@kernel(fastmath={"contract"})
def integrate_batch_imex(rows, tab, opts, out):
    """``integrate_batch`` with an additive IMEX pair."""
    rec = no_recorder()
    for i in range(rows.shape[0]):
        integrate_imex(rows[i], tab, opts, rec, out[i])
