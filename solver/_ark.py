"""The IMEX step of the event method: an additive Runge-Kutta pair, implicit only in the
armature circuit, and a quintic Hermite continuous extension.

The stiff part is the circuit, l c' = nu - r c - k_e alpha_dot, and its coupling to the
motor's speed (``_tableau``'s docstring gives the eigenvalues).  The implicit part is that
whole row,

    f_I(y) = (0, 0, (nu - r c - k_e alpha_dot) / l, 0, ...),

and the explicit part every other row, the motor's torque k_e c / J included.  At each
stage alpha_dot is known from the explicit sums, so the implicit stage equation is one
scalar linear equation in c, solved in closed form: no Newton iteration, no Jacobian.  With
c relaxing implicitly onto (nu - k_e alpha_dot) / r, the explicit part sees the slow
electromechanical mode (about -80 1/s), not the electrical one (about -1.55e3 1/s), so the
steps are bounded by the mechanics and the tolerance alone.

This split, the circuit's row alone, was measured against the other natural one, the
2x2 block (alpha_dot, c) implicit with J frozen per step: the true local errors are half as
large, and each stage solve is a division instead of a 2x2 solve.  The ESDIRK part has
stage order 2, so c's error in the stiff regime is of lower order than the pair's (order
reduction), and it dominates the step's error: that is what the step-size controller
sees, and why the step is 1.5-1.8 times DOPRI5's at the same rtol, not more
(``_tableau``'s docstring).

Why the step stores f(y1) and y1 in ``k``: the pair is not FSAL (its explicit last row is
not b), so f(y1) is one more evaluation, made only for an accepted step; it is the next
step's first stage, and with y0, y1 and f(y0) it is what the continuous extension needs.
``k`` has s + 2 rows: the stages' full rates f(Y_i), then y1, then f(y1).  Row 0 and the last
row are the rates at the step's ends, as the event driver expects of any method.

The continuous extension (``hermite_dense``): the positions alpha and h, and the current c,
are quintic Hermite polynomials through their values, first and second derivatives at both
ends (alpha'' and h'' are rates of the state, c'' = -(r c' + k_e alpha'') / l follows from the
circuit), so their error is O(h^6) on top of the ends' own; alpha_dot and h_dot are the
derivatives of those polynomials, so that v = delta' holds exactly along the step; sin and
cos are taken of the interpolated alpha (the carried pair at the step's ends differs from
them by its drift, ~1e-6 rad per 0.6 s; the start's pair turned by the change of alpha,
consistent at theta = 0, was tried: it moved one onset design's pi_imp error from -5.1e-4
to -5.0e-3, which is what those designs' 1-2 um contacts make of a 1e-8 m change).  The
energy audit's integrals are consistent with the extension (``hermite_dense``).
"""

from __future__ import annotations

import math

import numpy as np

from ._cache import kernel
from ._model import (
    I_COS,
    I_SIN,
    N_STATE,
    Q_INV_L,
    Q_KE,
    Q_L,
    Q_NU,
    Q_R,
    audit_rates,
    eval_rhs,
    rhs,
)


@kernel(inline="always", fastmath={"contract"})
def explicit_stage(y, h, a, k, i, n, out):
    """out = y + h sum_j<i a[i, j] k[j]: stage i's argument from the stages before it (the
    explicit part of any Runge-Kutta step here; inlined, so n stays a constant)."""
    for m in range(n):
        acc = 0.0
        for j in range(i):
            acc += a[i, j] * k[j, m]
        out[m] = y[m] + h * acc


@kernel(inline="always", fastmath={"contract"})
def ark_step(y, h, mode, q, a, ad, b, e, gamma, k, fi, ytmp, scale, rtol, n):
    """One step of the additive pair from y with k[0] = f(y): explicit table ``a``,
    ``ad`` = implicit table minus explicit below the diagonal, diagonal ``gamma``.  Writes
    the stages' rates into k[:s], y1 into ytmp and, if the step is accepted (the returned
    squared error norm is <= 1), y1 and f(y1) into k[s] and k[s + 1].  The error norm is
    ``_event.rk_step``'s, of the embedded estimate as it is.  ``fi`` (s,) holds the
    implicit part, the circuit's rate, at each stage.

    Stage i: Y_i = y + h sum_j<i (a_ij f_E,j + ai_ij f_I,j) + h gamma f_I(Y_i), written as
    y + h sum_j<i (a_ij f_j + ad_ij f_I,j) + h gamma f_I(Y_i) since f_E = f - f_I; only its
    current row is implicit, and alpha_dot there is the stage's explicit value."""
    s = a.shape[0]
    nu_l = q[Q_NU] * q[Q_INV_L]
    r_l = q[Q_R] * q[Q_INV_L]
    ke_l = q[Q_KE] * q[Q_INV_L]
    hg = h * gamma
    den = 1.0 / (1.0 + hg * r_l)
    fi[0] = nu_l - r_l * y[2] - ke_l * y[1]
    for i in range(1, s):
        explicit_stage(y, h, a, k, i, n, ytmp)
        acc = 0.0
        for j in range(i):
            acc += ad[i, j] * fi[j]
        w = ytmp[1]
        c = (ytmp[2] + h * acc + hg * (nu_l - ke_l * w)) * den
        ytmp[2] = c
        fi[i] = nu_l - r_l * c - ke_l * w
        eval_rhs(ytmp, mode, q, n, k[i])
    err2 = 0.0
    for m in range(n):
        acc = 0.0
        err = 0.0
        for j in range(s):
            acc += b[j] * k[j, m]
            err += e[j] * k[j, m]
        ytmp[m] = y[m] + h * acc
        if 1 <= m < N_STATE:
            sc = rtol * max(scale[m], abs(y[m]), abs(ytmp[m]))
            r = h * err / sc
            err2 += r * r
    err2 /= N_STATE - 1
    if err2 <= 1.0:
        for m in range(n):
            k[s, m] = ytmp[m]
        eval_rhs(ytmp, mode, q, n, k[s + 1])
    return err2


@kernel(fastmath={"contract"})
def _hermite_states(y0, k, h, theta, q, out):
    """The seven integrated states at theta (``hermite_dense``)."""
    r = k.shape[0]
    y1 = k[r - 2]
    f0 = k[0]
    f1 = k[r - 1]
    t = theta
    t2 = t * t
    t3 = t2 * t
    t4 = t3 * t
    t5 = t4 * t
    # quintic Hermite basis: values, first and second derivatives at 0, then at 1
    p1 = 10.0 * t3 - 15.0 * t4 + 6.0 * t5
    p0 = 1.0 - p1
    d0 = t - 6.0 * t3 + 8.0 * t4 - 3.0 * t5
    d1 = -4.0 * t3 + 7.0 * t4 - 3.0 * t5
    s0 = 0.5 * (t2 - 3.0 * t3 + 3.0 * t4 - t5)
    s1 = 0.5 * (t3 - 2.0 * t4 + t5)
    # their theta-derivatives
    gp = 30.0 * (t2 - 2.0 * t3 + t4)  # d p1 = -d p0
    gd0 = 1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4
    gd1 = -12.0 * t2 + 28.0 * t3 - 15.0 * t4
    gs0 = 0.5 * (2.0 * t - 9.0 * t2 + 12.0 * t3 - 5.0 * t4)
    gs1 = 0.5 * (3.0 * t2 - 8.0 * t3 + 5.0 * t4)
    hh = h * h
    for pos in (0, 3):  # alpha with alpha_dot, h with h_dot
        vel = pos + 1
        dy0 = h * f0[pos]
        dy1 = h * f1[pos]
        sy0 = hh * f0[vel]
        sy1 = hh * f1[vel]
        out[pos] = p0 * y0[pos] + p1 * y1[pos] + d0 * dy0 + d1 * dy1 + s0 * sy0 + s1 * sy1
        out[vel] = (gp * (y1[pos] - y0[pos]) + gd0 * dy0 + gd1 * dy1 + gs0 * sy0 + gs1 * sy1) / h
    inv_l = q[Q_INV_L]
    sc0 = -hh * (q[Q_R] * f0[2] + q[Q_KE] * f0[1]) * inv_l
    sc1 = -hh * (q[Q_R] * f1[2] + q[Q_KE] * f1[1]) * inv_l
    out[2] = p0 * y0[2] + p1 * y1[2] + d0 * h * f0[2] + d1 * h * f1[2] + s0 * sc0 + s1 * sc1
    out[I_SIN] = math.sin(out[0])
    out[I_COS] = math.cos(out[0])


_GAUSS_X = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))
_GAUSS_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


@kernel(fastmath={"contract"})
def hermite_dense(y0, k, h, theta, mode, q, n, out):
    """y(t0 + theta h) on an accepted ``ark_step`` (k[0] = f(y0), k[-2] = y1, k[-1] = f(y1)):
    the module docstring's quintic Hermite extension.

    The energy audit's integrals (n > N_STATE), only when asked for: int nu c dt from the
    circuit's own balance l c' = nu - r c - k_e alpha_dot along the extension, so that it
    equals pi_elec's closed form at every switch; the dissipated and the barrier's power by
    3-point Gauss-Legendre on the extension in ``mode``."""
    _hermite_states(y0, k, h, theta, q, out)
    if n > N_STATE:
        dt = theta * h
        out[N_STATE] = (
            y0[N_STATE]
            + q[Q_NU]
            * (q[Q_NU] * dt - q[Q_KE] * (out[0] - y0[0]) - q[Q_L] * (out[2] - y0[2]))
            / q[Q_R]
        )
        node = np.empty(N_STATE)
        rates = np.empty(N_STATE)
        diss = 0.0
        bar = 0.0
        for i in range(3):
            _hermite_states(y0, k, h, theta * _GAUSS_X[i], q, node)
            fb = rhs(node, mode, q, rates)
            _, d_i, b_i = audit_rates(node, fb, q)
            diss += _GAUSS_W[i] * d_i
            bar += _GAUSS_W[i] * b_i
        out[N_STATE + 1] = y0[N_STATE + 1] + dt * diss
        out[N_STATE + 2] = y0[N_STATE + 2] + dt * bar
