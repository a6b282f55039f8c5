"""The paper's dimensionless form (sections 4 and 8), written out.

Scales: time tau = j_m r / k_e^2 (the motor's mechanical time constant, 13 ms), current
I = nu / r, length Delta, force m_h Delta / tau^2.  With alpha' = tau alpha_dot,
c^ = c / I, h^ = h / Delta and h^' = tau h_dot / Delta (s = sin alpha, k = cos alpha):

    (1 + mu_M s^2) alpha'' - mu_h s h^''  = kappa c^ - alpha' (beta_m + mu_M s k alpha'
                                            + beta_pin k^2 + beta_ext s^2) - mu_h F^ s
    -s alpha'' + h^''                     = k alpha'^2 - zeta h^' - omega2 h^ - k3 h^3 + F^
    eps c^'                               = 1 - c^ - alpha' / kappa

with delta^ = cos alpha + h^ + g^, v^ = h^' - alpha' s and F^ = -(kappa_i delta^ + gamma_i v^)
in contact.  The groups are in ``groups``.  The impact power is (k_i Delta^2 / tau) delta^ v^
and the electric power nu I c^.

Why the hot kernel stays in SI: an explicit Runge-Kutta method is covariant under a
constant diagonal change of variables and a rescaling of time, so integrating the scaled
problem takes the same steps as the SI one whose error norm weighs each state by its scale,
which ``_event.rk_step`` does (1 rad, nu/k_e, nu/r, Delta, Delta nu/k_e).  The paper's gain
(8 -> 5 minutes) came from conditioning a uniform tolerance, which the weighted norm already
provides; ``scripts/bench_solver.py`` shows the two forms side by side under SciPy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._params import Parameters
from .reference import ReferenceResult, _Model, drive


@dataclass(frozen=True)
class Scales:
    time: float  # s, tau = j_m r / k_e^2
    current: float  # A, nu / r
    length: float  # m, Delta
    force: float  # N, m_h Delta / tau^2
    impact_power: float  # W, k_i Delta^2 / tau
    electric_power: float  # W, nu^2 / r


def scales(p: Parameters) -> Scales:
    tau = p.j_m * p.r / p.k_e**2
    return Scales(
        time=tau,
        current=p.nu / p.r,
        length=p.eccentricity,
        force=p.m_h * p.eccentricity / tau**2,
        impact_power=p.k_i * p.eccentricity**2 / tau,
        electric_power=p.nu**2 / p.r,
    )


def groups(p: Parameters) -> dict[str, float]:
    """The dimensionless groups of the scaled equations (module docstring)."""
    tau = scales(p).time
    d2 = p.eccentricity**2
    omega2 = p.k_h1 * tau**2 / p.m_h
    return {
        "eps": p.l / (p.r * tau),  # electrical / mechanical time constant
        "kappa": p.nu * tau / p.k_e,  # no-load speed in units of 1/tau
        "beta_m": p.b_m * tau / p.j_m,
        "beta_pin": p.c_pin * d2 * tau / p.j_m,
        "beta_ext": p.c_ext * d2 * tau / p.j_m,
        "mu_M": (p.m_c + p.m_h) * d2 / p.j_m,
        "mu_h": p.m_h * d2 / p.j_m,
        "zeta": 2.0 * p.zeta_int * math.sqrt(omega2),  # c_int tau / m_h
        "omega2": omega2,  # (omega_h tau)^2
        "k3": p.r_h * d2 * omega2,
        "kappa_i": p.k_i * tau**2 / p.m_h,
        "gamma_i": p.c_i * tau / p.m_h,
        "gap": p.gap / p.eccentricity,
    }


def to_scaled(y: np.ndarray, p: Parameters) -> np.ndarray:
    """SI state (alpha, alpha_dot, c, h, h_dot) -> scaled state."""
    sc = scales(p)
    return np.array(
        [y[0], y[1] * sc.time, y[2] / sc.current, y[3] / sc.length, y[4] * sc.time / sc.length]
    )


def from_scaled(y: np.ndarray, p: Parameters) -> np.ndarray:
    sc = scales(p)
    return np.array(
        [y[0], y[1] / sc.time, y[2] * sc.current, y[3] * sc.length, y[4] * sc.length / sc.time]
    )


def accelerations(y, g: dict[str, float], fb: float) -> tuple[float, float]:
    """(alpha'', h^'') of the scaled mass-matrix system with scaled barrier force fb."""
    a, w, c, h, hd = y[:5]
    s, k = math.sin(a), math.cos(a)
    m11 = 1.0 + g["mu_M"] * s * s
    m12 = -g["mu_h"] * s
    m21 = -s
    r1 = (
        g["kappa"] * c
        - w * (g["beta_m"] + g["mu_M"] * s * k * w + g["beta_pin"] * k * k + g["beta_ext"] * s * s)
        - g["mu_h"] * fb * s
    )
    r2 = k * w * w - g["zeta"] * hd - g["omega2"] * h - g["k3"] * h**3 + fb
    det = m11 - m12 * m21
    return (r1 - m12 * r2) / det, (m11 * r2 - m21 * r1) / det


def current_rate(y, g: dict[str, float]) -> float:
    return (1.0 - y[2] - y[1] / g["kappa"]) / g["eps"]


class ScaledModel(_Model):
    """The reference driver's model protocol on the scaled equations (SciPy needed)."""

    def __init__(self, p: Parameters):
        super().__init__(p, use_numba=False)
        self.g = groups(p)
        self.sc = scales(p)
        self.length_scale = p.eccentricity

    def unit_factors(self) -> tuple[float, float, float]:
        return self.sc.impact_power, self.p.nu * self.sc.current, self.sc.time

    def initial_state(self) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    def state_scale(self) -> np.ndarray:
        return np.ones(8)

    def penetration(self, y) -> float:
        return math.cos(y[0]) + y[3] + self.g["gap"]

    def velocity(self, y) -> float:
        return y[4] - y[1] * math.sin(y[0])

    def accelerations(self, y, fb: float):
        return accelerations(y, self.g, fb)

    def vdot(self, y, fb: float) -> float:
        add, hdd = self.accelerations(y, fb)
        return hdd - add * math.sin(y[0]) - y[1] ** 2 * math.cos(y[0])

    def force_on(self, delta: float) -> float:
        return -self.g["kappa_i"] * min(delta, 0.0)

    def force(self, y, mode: str) -> float:
        if mode == "contact":
            return -(self.g["kappa_i"] * self.penetration(y) + self.g["gamma_i"] * self.velocity(y))
        return super().force(y, mode)

    def __call__(self, t, y, mode: str):
        self.n_rhs += 1
        fb = self.force(y, mode)
        add, hdd = self.accelerations(y, fb)
        delta, v = self.penetration(y), self.velocity(y)
        inside = mode == "contact"
        return np.array(
            [
                y[1],
                add,
                current_rate(y, self.g),
                y[4],
                hdd,
                delta * v if inside else 0.0,
                (delta - self.g["gap"]) * v if inside else 0.0,
                y[2],
            ]
        )


def simulate_scaled(
    params: Parameters | None = None,
    *,
    T: float = 10.0,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    impact_power: str = "penetration",
) -> ReferenceResult:
    """Integrate the scaled problem with SciPy DOP853 and return the metrics in SI."""
    p = Parameters() if params is None else params
    return drive(ScaledModel(p), T, rtol=rtol, atol=atol, impact_power=impact_power)
