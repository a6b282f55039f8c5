"""The event-located integrator: an embedded Runge-Kutta pair, a PI step-size controller,
and a driver that finds mode switches by root-finding on the dense output.

Three pieces, each testable alone (``rk_step``, ``pi_control``, ``integrate``):

* the step computes y1 and the embedded error estimate from a tableau (``_tableau``): any
  explicit embedded pair that is FSAL and has a continuous extension (``event_tableau``
  checks);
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

from . import _layout as L
from ._cache import kernel
from ._model import (
    CONTACT,
    FREE,
    N_DERIVED,
    N_STATE,
    Q_CI,
    Q_D,
    Q_GAP,
    Q_KE,
    Q_KI,
    Q_NU,
    Q_R,
    Q_VMIX,
    SLIDING,
    audit_rates,
    classify,
    derive,
    hammer_velocity,
    initial_state,
    penetration,
    project_angle,
    rhs,
    validity,
)
from ._output import Tally, deeper, no_recorder, record, write_metrics
from ._tableau import ButcherTableau

N_AUDIT = 3  # audit quadratures, after the N_STATE integrated states


class EventTableau(NamedTuple):
    """A tableau as the kernel takes it (``event_tableau``): an embedded pair whose last
    stage is f(y1) (FSAL) and whose continuous extension locates the switches."""

    a: np.ndarray  # (s, s)
    e: np.ndarray  # (s,) error weights b - b_hat
    dense: np.ndarray  # (s, d) dense-output coefficients
    expo: float  # the controller exponent 1 / (error_order + 1)


class EventOptions(NamedTuple):
    """A run's settings as the kernel takes them (the facade validates them).  The energy
    audit is not one of them but an argument of its own: ``integrate_batch`` passes it as
    the constant False, so numba compiles that call without the audit's branches."""

    t_end: float  # s
    rtol: float
    max_steps: int
    max_switches: int
    h_max: float  # s
    beta: float  # the PI controller's beta
    velocity_mix: float  # 0: the exact v decides contact; 1: eq. (13)'s printed velocity
    barrier_power: bool  # integrate int c_i v^2 dt over impacts (the barrier-force form)


def event_tableau(tab: ButcherTableau) -> EventTableau:
    """Check that the driver can step with ``tab`` and return its kernel arrays.

    The driver reuses the last stage as the next step's first (``k[0] = k[s-1]`` after an
    accepted step), so it needs an FSAL pair; it also needs an error estimate and a dense
    output to locate switches on."""
    if not tab.fsal:
        raise ValueError(
            f"the event integrator needs an FSAL tableau (its last stage f(y1) is reused as "
            f"the next step's first); {tab.name!r} is not FSAL"
        )
    if tab.error_order < 1 or not np.any(tab.e):
        raise ValueError(f"the event integrator needs an embedded error estimate; "
                         f"{tab.name!r} has none")  # fmt: skip
    return EventTableau(tab.a, tab.e, tab.dense, tab.controller_exponent)


@kernel(inline="always", fastmath={"contract"})
def _eval_rhs(y, mode, q, n, out):
    fb = rhs(y, mode, q, out)
    if n > N_STATE:
        w_in, diss, bar = audit_rates(y, fb, q)
        out[N_STATE] = w_in
        out[N_STATE + 1] = diss
        out[N_STATE + 2] = bar
    return fb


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
        for m in range(n):
            acc = 0.0
            for j in range(i):
                acc += a[i, j] * k[j, m]
            ytmp[m] = y[m] + h * acc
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


@kernel(fastmath={"contract"})
def locate_switch(y0, k, h, mode, q, dense, n, g0, g1, t_tol, out):
    """Root of ``validity(mode)`` along the dense output, with g(0) = g0 > 0 >= g1 = g(1).

    Illinois regula falsi; returns theta of the bracket's invalid end (g <= 0) so the state
    handed to the classifier has really left ``mode``'s region; ``out`` holds that state.
    """
    lo = 0.0
    hi = 1.0
    glo = g0
    ghi = g1
    side = 0
    for _ in range(200):
        if (hi - lo) * h <= t_tol:
            break
        th = (lo * ghi - hi * glo) / (ghi - glo)
        if not (lo < th < hi):
            th = 0.5 * (lo + hi)
        dense_eval(y0, k, h, th, dense, n, out)
        gt = validity(mode, out, q)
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
    dense_eval(y0, k, h, hi, dense, n, out)
    return hi


_GAUSS_X = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))
_GAUSS_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


@kernel(fastmath={"contract"})
def _v2_integral(y0, k, h, theta, dense, q, tmp):
    """int v^2 dt (m^2/s) over [t0, t0 + theta h] of a step, on its dense output: 3-point
    Gauss-Legendre."""
    acc = 0.0
    for i in range(3):
        dense_eval(y0, k, h, theta * _GAUSS_X[i], dense, N_STATE, tmp)
        v = hammer_velocity(tmp, q)
        acc += _GAUSS_W[i] * v * v
    return acc * theta * h


@kernel(inline="always", fastmath={"contract"})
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
            return Tally(tally.n_imp + 1.0, tally.n_slide, tally.sum_pen + pen,
                         tally.sum_pos + pos, tally.slide_time, tally.max_pen,
                         tally.sum_bar + pen + damper / dur)  # fmt: skip
        if mode == SLIDING:
            return Tally(tally.n_imp, tally.n_slide + 1.0, tally.sum_pen, tally.sum_pos,
                         tally.slide_time + (t_e - t_b), tally.max_pen,
                         tally.sum_bar)  # fmt: skip
    return tally


@kernel(fastmath={"contract"})
def integrate(p, tab, opts, audit, rec, out):
    """Integrate one run (parameter row ``p``) from paper eq. (14) to ``opts.t_end`` with
    the ``EventTableau`` tab, and the energy audit's quadratures if ``audit``; record it
    into the ``Recorder`` rec (capacity 0: count the rows only) and write its metrics into
    the output row ``out``."""
    a, e, dense, expo = tab.a, tab.e, tab.dense, tab.expo
    t_end, rtol, h_max = opts.t_end, opts.rtol, opts.h_max
    max_steps, max_switches, beta = opts.max_steps, opts.max_switches, opts.beta
    bar = opts.barrier_power
    q = np.empty(N_DERIVED)
    derive(p, q)
    q[Q_VMIX] = opts.velocity_mix
    n = N_STATE + N_AUDIT if audit else N_STATE
    s = a.shape[0]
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
    k = np.zeros((s, n))
    initial_state(q, y)
    c0 = y[2]
    mode = FREE
    fb = _eval_rhs(y, mode, q, n, k[0])

    t = 0.0
    h = min(1e-5, h_max, t_end)
    log_err_prev = math.log(1e-4)
    rejected_last = False
    status = L.ST_OK
    n_steps = 0
    n_rej = 0
    n_sw = 0
    n_rec = record(rec, 0, t, y, mode, fb)
    h_entry = np.zeros(3)  # first accepted step of the last phase in each mode
    fresh = False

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
        if audit:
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
        if g1 > 0.0:
            if bar and mode == CONTACT:
                v2 += _v2_integral(y, k, h, 1.0, dense, q, gtmp)
            t = t + h if t + h < t_end else t_end
            for m in range(n):
                y[m] = y1[m]
                k[0, m] = k[s - 1, m]
            project_angle(y)
            if cap > 0:
                fb = rhs(y, mode, q, y1)
                n_rec = record(rec, n_rec, t, y, mode, fb)
            else:
                n_rec += 1  # count only: the facade sizes the buffers from a first pass
            h *= fac
            continue

        # The mode's region was left during this step: locate the switch.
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
            theta = locate_switch(y, k, h, mode, q, dense, n, g0, g1, 1e-14 * (1.0 + t), ysw)
            if bar and mode == CONTACT:
                v2 += _v2_integral(y, k, h, theta, dense, q, gtmp)
        t_sw = t + theta * h
        delta = penetration(ysw, q)
        if cap > 0:
            fb = rhs(ysw, mode, q, y1)
        n_rec = record(rec, n_rec, t_sw, ysw, mode, fb)

        tally = deeper(close_phase(tally, mode, t_phase, t_sw, delta_b, delta, ki, gap,
                                   ci * v2), -delta)  # fmt: skip
        v2 = 0.0

        new_mode = classify(ysw, q, mode, v_tol)
        n_sw += 1
        t = t_sw
        for m in range(n):
            y[m] = ysw[m]
        if n_sw > max_switches:
            status = L.ST_ZENO
            break
        mode = new_mode
        t_phase = t
        delta_b = delta
        fb = _eval_rhs(y, mode, q, n, k[0])
        n_rec = record(rec, n_rec, t, y, mode, fb)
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


@kernel(fastmath={"contract"})
def integrate_batch(rows, tab, opts, out):
    """``integrate`` over each parameter row, unrecorded; one row's failure is only its
    status."""
    rec = no_recorder()
    for i in range(rows.shape[0]):
        integrate(rows[i], tab, opts, False, rec, out[i])
