"""The equations of motion (docs/MODEL.md section 2) as numba kernels on flat float64 arrays.

State y = (alpha, alpha_dot, c, h, h_dot, sin alpha, cos alpha).  The last two are carried as
states (d sin/dt = alpha_dot cos, d cos/dt = -alpha_dot sin) so that no stage evaluates a
trigonometric function; the integrator projects them back onto the unit circle after every
step.  This is an exact reformulation; ``scripts/bench_solver.py`` measures what it saves.

With s = sin(alpha), k = cos(alpha), M = m_c + m_h and the hammer suspension force
S = c_int h_dot + k_h1 h + k_h3 h^3:

    (j_m + M D^2 s^2) a'' - m_h D s h'' = k_e c - a' (b_m + M D^2 s k a' + c_pin D^2 k^2
                                                    + c_ext D^2 s^2) - F_b D s
    -m_h D s a'' + m_h h''              = m_h D k a'^2 - S + F_b
    l c'                                = nu - r c - k_e a'

The 2x2 mass matrix has determinant m_h (j_m + m_c D^2 s^2).  Adding D s times the second
row to the first eliminates h'' and F_b together:

    a'' = (R1 + D s R2) / (j_m + m_c D^2 s^2),   h'' = R2 / m_h + D s a''

with R1, R2 the right-hand sides without the F_b terms.  The barrier force never reaches the
motor directly, only through the suspension.  The hammer's absolute velocity
v = h_dot - D a' s then obeys Newton's law for the hammer alone,

    v' = (F_b - S) / m_h,

so the sliding force that holds v' = 0 is F* = S, the sliding band 0 < S < -k_i delta, and
the penetration delta = D cos(alpha) + h + g has delta' = v exactly.  That last identity makes
the integral of the barrier's spring power k_i delta v over an impact the closed form
k_i (delta_e^2 - delta_b^2) / 2 (see ``_event``).

The printed contact velocity (``contact_velocity: printed``, docs/MODEL.md section 3 item 3)
lets eq. (13)'s u = h_dot - D a' cos(alpha) decide contact instead of v; the contact force
keeps its damper on v, as eqs. (11)-(12) print it.  Then u' = (F_b - S) / m_h
- D (a'' (k - s) - a'^2 (s + k)), so the sliding force that holds u' = 0 is
F* = S + m_h D (a'' (k - s) - a'^2 (s + k)) (a'' does not depend on F_b), the band is
0 < F* < -(k_i delta + c_i v), and since delta' = v is no longer u, delta = 0 bounds the
contact and sliding regions too.  q[Q_VMIX] = 0 selects v, bit for bit the default.
"""

from __future__ import annotations

import math

import numpy as np

from ._cache import kernel
from ._params import FIELDS

# Modes of the hybrid system.
FREE = 0
CONTACT = 1
SLIDING = 2
PAPER = 3  # the paper's eq. (8) switch, evaluated inside the right-hand side (no sliding)

N_STATE = 7  # alpha, alpha_dot, c, h, h_dot, sin(alpha), cos(alpha)
I_SIN = 5
I_COS = 6

# Indices of the user-facing parameter row (the order of Parameters' fields).
P = {name: i for i, name in enumerate(FIELDS)}

# Indices of the derived-constant array q, built once per run by ``derive``.
(
    Q_NU,
    Q_R,
    Q_L,
    Q_JM,
    Q_BM,
    Q_KE,
    Q_CPIN_D2,
    Q_CEXT_D2,
    Q_CINT,
    Q_KH1,
    Q_KH3,
    Q_KI,
    Q_CI,
    Q_MC_D2,
    Q_M_D2,
    Q_MH,
    Q_D,
    Q_GAP,
    Q_INV_L,
    Q_INV_MH,
    Q_MH_D,
    Q_VMIX,
) = range(22)
N_DERIVED = 22
# q[Q_VMIX] selects the velocity that decides contact (docs/MODEL.md section 3 item 3):
# u = h_dot - D alpha_dot (s + f (k - s)), f = 0 the exact v (the default), f = 1 eq. (13)'s
# printed h_dot - D alpha_dot cos(alpha).  ``derive`` sets 0; the integrators set the choice.

_I_NU, _I_R, _I_L, _I_JM, _I_BM, _I_KE = (P[k] for k in ("nu", "r", "l", "j_m", "b_m", "k_e"))
_I_CPIN, _I_CEXT, _I_ZETA, _I_RH = (P[k] for k in ("c_pin", "c_ext", "zeta_int", "r_h"))
_I_KI, _I_CI, _I_MC, _I_MH = (P[k] for k in ("k_i", "c_i", "m_c", "m_h"))
_I_D, _I_KH1, _I_GAP = (P[k] for k in ("eccentricity", "k_h1", "gap"))


@kernel(fastmath={"contract"})
def derive(p, q):
    """Fill q with the constants the right-hand side needs, from a parameter row p."""
    d = p[_I_D]
    d2 = d * d
    mh = p[_I_MH]
    kh1 = p[_I_KH1]
    q[Q_NU] = p[_I_NU]
    q[Q_R] = p[_I_R]
    q[Q_L] = p[_I_L]
    q[Q_JM] = p[_I_JM]
    q[Q_BM] = p[_I_BM]
    q[Q_KE] = p[_I_KE]
    q[Q_CPIN_D2] = p[_I_CPIN] * d2
    q[Q_CEXT_D2] = p[_I_CEXT] * d2
    q[Q_CINT] = 2.0 * p[_I_ZETA] * math.sqrt(mh * kh1)  # c_int follows k_h1 (docs/MODEL.md s7)
    q[Q_KH1] = kh1
    q[Q_KH3] = p[_I_RH] * kh1
    q[Q_KI] = p[_I_KI]
    q[Q_CI] = p[_I_CI]
    q[Q_MC_D2] = p[_I_MC] * d2
    q[Q_M_D2] = (p[_I_MC] + mh) * d2
    q[Q_MH] = mh
    q[Q_D] = d
    q[Q_GAP] = p[_I_GAP]
    q[Q_INV_L] = 1.0 / p[_I_L]
    q[Q_INV_MH] = 1.0 / mh
    q[Q_MH_D] = mh * d
    q[Q_VMIX] = 0.0


@kernel(fastmath={"contract"})
def penetration(y, q):
    """delta = D cos(alpha) + h + g (m); the hammer is inside the barrier when delta < 0."""
    return q[Q_D] * y[I_COS] + y[3] + q[Q_GAP]


@kernel(fastmath={"contract"})
def hammer_velocity(y, q):
    """v = h_dot - D alpha_dot sin(alpha) (m/s), the hammer's absolute velocity = delta'."""
    return y[4] - q[Q_D] * y[1] * y[I_SIN]


@kernel(fastmath={"contract"})
def decision_velocity(y, q):
    """u (m/s), the velocity whose sign decides contact: v itself, or with f = q[Q_VMIX] = 1
    the printed h_dot - D alpha_dot cos(alpha) (eq. 13).  f = 0 gives v bit for bit."""
    s = y[I_SIN]
    return y[4] - q[Q_D] * y[1] * (s + q[Q_VMIX] * (y[I_COS] - s))


@kernel(fastmath={"contract"})
def suspension_force(y, q):
    """S = c_int h_dot + k_h1 h + k_h3 h^3 (N): what pulls the hammer toward the barrier."""
    h = y[3]
    return q[Q_CINT] * y[4] + h * (q[Q_KH1] + q[Q_KH3] * h * h)


@kernel(inline="always", fastmath={"contract"})
def _accelerations(y, s, k, q):
    """(S, R2, alpha''): the suspension force S (N), the hammer row's right-hand side
    without F_b, R2 = m_h D k a'^2 - S (N), and alpha'' (rad/s^2), which F_b never enters."""
    w = y[1]
    h = y[3]
    s_force = q[Q_CINT] * y[4] + h * (q[Q_KH1] + q[Q_KH3] * h * h)
    r1 = q[Q_KE] * y[2] - w * (
        q[Q_BM] + q[Q_M_D2] * s * k * w + q[Q_CPIN_D2] * k * k + q[Q_CEXT_D2] * s * s
    )
    r2 = q[Q_MH_D] * k * w * w - s_force
    return s_force, r2, (r1 + q[Q_D] * s * r2) / (q[Q_JM] + q[Q_MC_D2] * s * s)


@kernel(inline="always", fastmath={"contract"})
def _sliding_force(s_force, add, w, s, k, q):
    """F* (N), the barrier force that holds u' = 0: u' = (F_b - S) / m_h
    - f D (alpha'' (k - s) - alpha_dot^2 (s + k)) with f = q[Q_VMIX], so F* = S for the exact
    velocity (f = 0) and F* = S + m_h D (alpha'' (k - s) - alpha_dot^2 (s + k)) for the
    printed one."""
    f = q[Q_VMIX]
    if f == 0.0:
        return s_force
    return s_force + f * q[Q_MH_D] * (add * (k - s) - w * w * (s + k))


@kernel(inline="always", fastmath={"contract"})
def _physics(y, s, k, mode, q, out):
    """The five physical rates given s = sin(alpha), k = cos(alpha); returns F_b (N),
    positive pushing the hammer out (docs/MODEL.md section 2's table: 0 free,
    -(k_i delta + c_i v) in contact, F* sliding, which holds the deciding velocity's
    rate at 0: F* = S for the exact velocity)."""
    w = y[1]
    c = y[2]
    h = y[3]
    hd = y[4]
    d = q[Q_D]
    s_force, r2, add = _accelerations(y, s, k, q)
    if mode == FREE:
        fb = 0.0
    elif mode == CONTACT:
        fb = -(q[Q_KI] * (d * k + h + q[Q_GAP]) + q[Q_CI] * (hd - d * w * s))
    elif mode == SLIDING:
        fb = _sliding_force(s_force, add, w, s, k, q)
    else:  # PAPER: phi = 1 iff delta < 0 and u < 0 (eq. 13), decided at this very stage
        delta = d * k + h + q[Q_GAP]
        u = hd - d * w * (s + q[Q_VMIX] * (k - s))
        fb = -(q[Q_KI] * delta + q[Q_CI] * (hd - d * w * s)) if (delta < 0.0 and u < 0.0) else 0.0
    out[0] = w
    out[1] = add
    out[2] = (q[Q_NU] - q[Q_R] * c - q[Q_KE] * w) * q[Q_INV_L]
    out[3] = hd
    out[4] = (r2 + fb) * q[Q_INV_MH] + d * s * add
    return fb


@kernel(inline="always", fastmath={"contract"})
def rhs(y, mode, q, out):
    """dy/dt for the seven states (sin and cos of alpha carried); returns F_b (N)."""
    s = y[I_SIN]
    k = y[I_COS]
    fb = _physics(y, s, k, mode, q, out)
    out[I_SIN] = y[1] * k
    out[I_COS] = -y[1] * s
    return fb


@kernel(inline="always", fastmath={"contract"})
def rhs_angle(y, mode, q, out):
    """dy/dt for the five states (alpha, alpha_dot, c, h, h_dot) of the paper's own
    formulation, with sin and cos evaluated from alpha; returns F_b (N)."""
    return _physics(y, math.sin(y[0]), math.cos(y[0]), mode, q, out)


@kernel(fastmath={"contract"})
def audit_rates(y, fb, q):
    """(nu c, dissipated power, power taken by the barrier -F_b v) for the energy audit."""
    w = y[1]
    c = y[2]
    s = y[I_SIN]
    k = y[I_COS]
    xd = -q[Q_D] * w * s
    diss = (
        q[Q_R] * c * c
        + q[Q_BM] * w * w
        + q[Q_CPIN_D2] * k * k * w * w
        + q[Q_CEXT_D2] / (q[Q_D] * q[Q_D]) * xd * xd
        + q[Q_CINT] * y[4] * y[4]
    )
    v = y[4] + xd
    return q[Q_NU] * c, diss, -fb * v


@kernel(fastmath={"contract"})
def stored_energy(y, q):
    """E = kinetic + suspension + magnetic energy (J), docs/MODEL.md section 2, from the five
    physical states (alpha, alpha_dot, c, h, h_dot)."""
    d = q[Q_D]
    w = y[1]
    h = y[3]
    xd = -d * w * math.sin(y[0])
    m_c = q[Q_MC_D2] / (d * d)
    kin = 0.5 * q[Q_JM] * w * w + 0.5 * m_c * xd * xd + 0.5 * q[Q_MH] * (xd + y[4]) ** 2
    pot = 0.5 * q[Q_KH1] * h * h + 0.25 * q[Q_KH3] * h**4
    return kin + pot + 0.5 * q[Q_L] * y[2] * y[2]


@kernel(fastmath={"contract"})
def _switch_forces(y, q):
    """(F*, F_c) (N): the sliding force and the contact force -(k_i delta + c_i v)."""
    s = y[I_SIN]
    k = y[I_COS]
    s_force, _, add = _accelerations(y, s, k, q)
    f_star = _sliding_force(s_force, add, y[1], s, k, q)
    return f_star, -(q[Q_KI] * penetration(y, q) + q[Q_CI] * hammer_velocity(y, q))


@kernel(fastmath={"contract"})
def validity(mode, y, q):
    """A continuous function > 0 inside ``mode``'s region and <= 0 where it must end.

    With u the deciding velocity (``decision_velocity``; u = v = delta' for the exact one):
    free:    delta > 0 or u > 0          -> max(delta / D, u / (D * omega_ref))
    contact: u < 0                        -> -u
    sliding: 0 < F* < -k_i delta          -> min(F*, -k_i delta - F*)   (F* = S)
    With the exact velocity, delta' = u < 0 keeps delta < 0 in contact and sliding; with the
    printed one delta' = v is not u, so contact also ends at delta = 0, and sliding at
    delta = 0 or where F* leaves (0, F_c), F_c = -(k_i delta + c_i v) the contact force.
    The scalings only make the max() and min() dimensionless; the roots do not depend on them.
    """
    if mode == FREE:
        delta = penetration(y, q)
        u = decision_velocity(y, q)
        vs = u / (q[Q_NU] / q[Q_KE])  # u / (no-load speed), in units of D
        return max(delta, vs) / q[Q_D]
    printed = q[Q_VMIX] != 0.0
    if mode == CONTACT:
        u = decision_velocity(y, q)
        if printed:
            return min(-u / (q[Q_NU] / q[Q_KE]), -penetration(y, q)) / q[Q_D]
        return -u
    if printed:
        f_star, f_contact = _switch_forces(y, q)
        return min(f_star, f_contact - f_star, -q[Q_KI] * penetration(y, q))
    s_force = suspension_force(y, q)
    return min(s_force, -q[Q_KI] * penetration(y, q) - s_force)


@kernel(fastmath={"contract"})
def classify(y, q, exclude, v_tol):
    """The mode that starts at an event, decided from the state (docs/MODEL.md section 2).

    Away from u = 0 the sign of u decides (an event with u < 0 inside the barrier is an
    entry, hence contact).  At u = 0, free needs
    u'_free >= 0 (F* <= 0), contact needs u'_on <= 0 (F* >= F_c), sliding is the band
    between; for the exact velocity F* = S and F_c = -k_i delta (v = 0 there).  Each mode
    gets a violation (N, 0 when its condition holds) and the least-violating mode
    wins.  ``exclude``, the mode whose region the trajectory just left, only breaks ties
    (violations equal to within rounding): at a sliding exit F* = 0 exactly, and rounding
    must not send the trajectory back into the mode it is leaving.

    With the printed velocity, delta = 0 is a boundary too (delta' = v is not u): there the
    sign of v says whether the hammer goes in or out.
    """
    u = decision_velocity(y, q)
    delta = penetration(y, q)
    if q[Q_VMIX] != 0.0:
        inside = delta < 0.0 if abs(delta) > 1e-9 * q[Q_D] else hammer_velocity(y, q) < 0.0
        if not inside:
            return FREE
        if u < -v_tol:
            return CONTACT
        if u > v_tol:
            return FREE
        s_force, band = _switch_forces(y, q)
    else:
        if u < -v_tol:
            return CONTACT  # the free region was left through delta = 0 while moving in
        if u > v_tol:
            return FREE
        s_force = suspension_force(y, q)
        band = -q[Q_KI] * delta
    viol = np.empty(3)
    viol[FREE] = max(0.0, s_force)
    viol[CONTACT] = max(0.0, band - s_force)
    viol[SLIDING] = max(0.0, -s_force, s_force - band)
    tie = 1e-9 * q[Q_KH1] * q[Q_D]  # N: rounding level of S and k_i delta
    best = -1
    best_viol = np.inf
    for m in (FREE, CONTACT, SLIDING):
        penalty = tie if m == exclude else 0.0
        if viol[m] + penalty < best_viol:
            best = m
            best_viol = viol[m] + penalty
    return best


@kernel(fastmath={"contract"})
def initial_state(q, y):
    """Paper eq. (14): alpha = 0, alpha_dot = 0, c = nu / r, h = 0, h_dot = 0."""
    y[:] = 0.0
    y[2] = q[Q_NU] / q[Q_R]
    y[I_COS] = 1.0


@kernel(fastmath={"contract"})
def hold_sliding(y, q):
    """Put the state on the sliding surface u = 0 (``decision_velocity``) through h_dot:
    sliding holds u' = 0 exactly, so any u left is the integrator's error."""
    s = y[I_SIN]
    y[4] = q[Q_D] * y[1] * (s + q[Q_VMIX] * (y[I_COS] - s))


@kernel(fastmath={"contract"})
def project_angle(y):
    """Put (sin alpha, cos alpha) back on the unit circle.  They drift by ~rtol per step, so
    one Newton step for 1/sqrt(r2) about r2 = 1 is exact to O(drift^2) and avoids a sqrt
    and two divisions on the step's critical path."""
    f = 1.5 - 0.5 * (y[I_SIN] * y[I_SIN] + y[I_COS] * y[I_COS])
    y[I_SIN] *= f
    y[I_COS] *= f


@kernel(inline="always", fastmath={"contract"})
def eval_rhs(y, mode, q, n, out):
    """``rhs``, and with n > N_STATE the energy audit's three rates after the states;
    returns F_b (N)."""
    fb = rhs(y, mode, q, out)
    if n > N_STATE:
        w_in, diss, bar = audit_rates(y, fb, q)
        out[N_STATE] = w_in
        out[N_STATE + 1] = diss
        out[N_STATE + 2] = bar
    return fb


@kernel(fastmath={"contract"})
def rates(y, mode, q, n, out):
    """``eval_rhs`` as a call of its own rather than inlined (as it is into the step), for
    the places a run reaches once per phase or per recorded row: it is compiled once, not
    once per place."""
    return eval_rhs(y, mode, q, n, out)
