"""An independent reference: SciPy ``solve_ivp`` on docs/MODEL.md's equations, written afresh.

Needs SciPy (a test extra).  It shares nothing with the numba kernels but the parameter
object: the right-hand side solves docs/MODEL.md's 2x2 mass-matrix system as printed (not the
eliminated form of ``_model``); the sliding force is F* = -v'(0) / (v'(1) - v'(0)) from two
evaluations of that system; the impact powers and int c dt are quadrature states (not the
closed forms of ``_event``).  Each mode is integrated by one ``solve_ivp`` call that stops
at the terminal event where the mode's condition fails; the next mode follows docs/MODEL.md's
classification.  It is slow (Python per call), and meant for tests and benchmarks.

``rhs="numba"`` swaps in the jitted right-hand side (same model, same switching): that is
SciPy at its fastest on this model, for ``scripts/bench_solver.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._params import Parameters

FREE, CONTACT, SLIDING = "free", "contact", "sliding"


@dataclass(frozen=True)
class ReferenceResult:
    pi_imp: float  # W, in the requested form
    pi_imp_penetration: float
    pi_imp_position: float
    pi_elec: float
    n_imp: int
    n_slide: int
    slide_time: float
    max_penetration: float
    n_rhs: int  # right-hand-side evaluations
    final_state: np.ndarray


class _Model:
    length_scale = 1.0  # m per model length unit

    def __init__(self, p: Parameters, use_numba: bool):
        self.p = p
        self.c_int = 2.0 * p.zeta_int * math.sqrt(p.m_h * p.k_h1)
        self.k_h3 = p.r_h * p.k_h1
        self.n_rhs = 0
        self._numba = None
        if use_numba:
            from ._cache import enable
            from ._model import N_DERIVED, derive, rhs_angle

            enable()

            q = np.empty(N_DERIVED)
            derive(p.as_row(), q)
            self._numba = (rhs_angle, q, np.empty(5))  # the five-state (alpha) form

    # Unit factors from this model's units to SI: impact power, electric power (times the
    # time integral of the current), and time.  The SI model has all of them trivial.
    def unit_factors(self) -> tuple[float, float, float]:
        return 1.0, self.p.nu, 1.0

    def initial_state(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.p.nu / self.p.r, 0.0, 0.0, 0.0, 0.0, 0.0])

    def state_scale(self) -> np.ndarray:
        """Typical magnitudes of the states, to make one atol fit all of them."""
        p = self.p
        w_ref = p.nu / p.k_e
        d = p.eccentricity
        return np.array([1.0, w_ref, p.nu / p.r, d, d * w_ref, 1.0, 1.0, 1.0])

    def penetration(self, y) -> float:
        return self.p.eccentricity * math.cos(y[0]) + y[3] + self.p.gap

    def velocity(self, y) -> float:
        return y[4] - self.p.eccentricity * y[1] * math.sin(y[0])

    def accelerations(self, y, fb: float):
        """(alpha'', h'') from docs/MODEL.md section 2's mass-matrix system, barrier force fb."""
        p = self.p
        a, w, c, h, hd = y[:5]
        s, k = math.sin(a), math.cos(a)
        d = p.eccentricity
        big_m = p.m_c + p.m_h
        m11 = p.j_m + big_m * d * d * s * s
        m12 = -p.m_h * d * s
        m22 = p.m_h
        r1 = (
            p.k_e * c
            - w
            * (
                p.b_m
                + big_m * d * d * s * k * w
                + p.c_pin * d * d * k * k
                + p.c_ext * d * d * s * s
            )
            - fb * d * s
        )
        r2 = p.m_h * d * k * w * w - self.c_int * hd - p.k_h1 * h - self.k_h3 * h**3 + fb
        det = m11 * m22 - m12 * m12
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    def vdot(self, y, fb: float) -> float:
        add, hdd = self.accelerations(y, fb)
        d = self.p.eccentricity
        return hdd - d * add * math.sin(y[0]) - d * y[1] ** 2 * math.cos(y[0])

    def force_on(self, delta: float) -> float:
        """The contact force at v = 0, -k_i delta (0 outside the barrier)."""
        return -self.p.k_i * min(delta, 0.0)

    def force(self, y, mode: str) -> float:
        if mode == FREE:
            return 0.0
        if mode == CONTACT:
            return -(self.p.k_i * self.penetration(y) + self.p.c_i * self.velocity(y))
        v0, v1 = self.vdot(y, 0.0), self.vdot(y, 1.0)
        return -v0 / (v1 - v0)

    def __call__(self, t, y, mode: str):
        self.n_rhs += 1
        p = self.p
        fb = self.force(y, mode)
        out = np.empty(8)
        if self._numba is not None:
            rhs, q, buf = self._numba
            code = {FREE: 0, CONTACT: 1, SLIDING: 2}[mode]
            rhs(np.ascontiguousarray(y[:5]), code, q, buf)
            out[:5] = buf
        else:
            add, hdd = self.accelerations(y, fb)
            out[0] = y[1]
            out[1] = add
            out[2] = (p.nu - p.r * y[2] - p.k_e * y[1]) / p.l
            out[3] = y[4]
            out[4] = hdd
        delta, v = self.penetration(y), self.velocity(y)
        inside = mode == CONTACT
        out[5] = p.k_i * delta * v if inside else 0.0  # penetration-form impact power
        out[6] = p.k_i * (delta - p.gap) * v if inside else 0.0  # position form (eq. 16)
        out[7] = y[2]  # int c dt
        return out

    def classify(self, y, leaving: str) -> str:
        """docs/MODEL.md section 2: at v = 0 inside the barrier, v'_free >= 0 -> free,
        v'_on <= 0 -> contact, otherwise sliding.  A tie that would re-enter the mode just
        left is broken toward the mode the failing condition points to."""
        v = self.velocity(y)
        delta = self.penetration(y)
        if v < -1e-6 * self.state_scale()[4]:
            return CONTACT
        v_free = self.vdot(y, 0.0)
        v_on = self.vdot(y, self.force_on(delta))
        if v_free >= 0.0:
            mode = FREE
        elif v_on <= 0.0:
            mode = CONTACT
        else:
            mode = SLIDING
        if mode == leaving:
            if leaving == SLIDING:
                mode = FREE if abs(v_free) <= abs(v_on) else CONTACT
            elif leaving == CONTACT:
                mode = SLIDING  # v_free < 0 here, so it is sliding or contact
            else:
                mode = SLIDING if v_on > 0.0 else CONTACT
        return mode

    def exit_event(self, mode: str):
        w_ref = self.state_scale()[1]
        d = self.state_scale()[3]

        if mode == FREE:

            def g(t, y, _mode):  # free holds while delta > 0 or v > 0
                return max(self.penetration(y), self.velocity(y) / w_ref) / d

        elif mode == CONTACT:

            def g(t, y, _mode):  # contact holds while v < 0
                return -self.velocity(y)

        else:

            def g(t, y, _mode):  # sliding holds while 0 < F* < -k_i delta
                f = self.force(y, SLIDING)
                return min(f, self.force_on(self.penetration(y)) - f)

        g.terminal = True
        g.direction = -1
        return g


def simulate_scipy(
    params: Parameters | None = None,
    *,
    T: float = 10.0,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    impact_power: str = "penetration",
    rhs: str = "matrix",
    max_switches: int = 100_000,
    method: str = "DOP853",
) -> ReferenceResult:
    """SciPy DOP853 with event-located switches and the sliding mode (docs/MODEL.md section 9's
    recipe).  ``atol`` applies to states scaled to O(1) (angle in rad, speeds by nu/k_e,
    current by nu/r, lengths by the eccentricity).  ``method``: any of ``solve_ivp``'s (the
    work-precision diagram of ``scripts/bench_solver.py`` also runs Radau and LSODA)."""
    p = Parameters() if params is None else params
    if rhs not in ("matrix", "numba"):
        raise ValueError(f"`rhs` must be 'matrix' or 'numba'; got {rhs!r}")
    model = _Model(p, use_numba=(rhs == "numba"))
    return drive(
        model,
        T,
        rtol=rtol,
        atol=atol,
        impact_power=impact_power,
        max_switches=max_switches,
        method=method,
    )


def drive(
    model, T, *, rtol, atol, impact_power="penetration", max_switches=100_000, method="DOP853"
):
    """Integrate ``model`` (the protocol of ``_Model``: initial_state, state_scale,
    exit_event, classify, penetration, unit_factors, and f(t, y, mode)) over [0, T] s,
    mode by mode, and return the metrics in SI."""
    from scipy.integrate import solve_ivp

    imp_factor, elec_factor, time_scale = model.unit_factors()
    t_end = T / time_scale
    scale = model.state_scale()
    y = model.initial_state()
    t, mode = 0.0, FREE
    n_imp = n_slide = 0
    sum_pen = sum_pos = slide_time = max_pen = 0.0
    for _ in range(max_switches):
        sol = solve_ivp(
            model,
            (t, t_end),
            y,
            method=method,
            rtol=rtol,
            atol=atol * scale,
            events=model.exit_event(mode),
            args=(mode,),
        )
        if sol.status == -1:
            raise RuntimeError(f"solve_ivp failed at t={t}: {sol.message}")
        t_new, y_new = sol.t[-1], sol.y[:, -1].copy()
        if sol.status == 1:
            t_new, y_new = sol.t_events[0][0], sol.y_events[0][0].copy()
        dur = t_new - t
        if mode == CONTACT and dur > 0.0:
            n_imp += 1
            sum_pen += (y_new[5] - y[5]) / dur
            sum_pos += (y_new[6] - y[6]) / dur
        elif mode == SLIDING and dur > 0.0:
            n_slide += 1
            slide_time += dur
        max_pen = max(max_pen, -model.penetration(y_new) * model.length_scale)
        t, y = t_new, y_new
        if sol.status == 0:
            break
        mode = model.classify(y, mode)
    else:
        raise RuntimeError("reference solver: too many switches")
    sum_pen *= imp_factor
    sum_pos *= imp_factor
    return ReferenceResult(
        pi_imp=sum_pen if impact_power == "penetration" else sum_pos,
        pi_imp_penetration=sum_pen,
        pi_imp_position=sum_pos,
        pi_elec=elec_factor * y[7] / t_end,
        n_imp=n_imp,
        n_slide=n_slide,
        slide_time=slide_time * time_scale,
        max_penetration=max_pen,
        n_rhs=model.n_rhs,
        final_state=y[:5],
    )
