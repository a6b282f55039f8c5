"""Explicit steps against the model's fastest linear modes.

An explicit Runge-Kutta step h applied to y' = lambda y multiplies y by R(h lambda), its
stability polynomial; |R| > 1 makes the mode grow whatever the physics.  Two modes of the
model bound the step (docs/MODEL.md section 6):

* the armature circuit, l c' = -r c + ...: lambda = -r / l, in every phase of a run;
* the barrier contact, m_h v' = -k_i delta - c_i v + ...: the roots of
  m_h lambda^2 + c_i lambda + k_i = 0.  The hammer's velocity v = h_dot - Delta alpha_dot
  sin(alpha) has the effective mass m_h exactly (the mass matrix's inverse, projected on
  the contact's direction), so the cart and the motor do not soften it.

The hammer's suspension (sqrt(k_h1/m_h) <= 62 rad/s on the paper's grid) and the motor's
mechanical time j_m r / k_e^2 = 13 ms are far slower.  The bound is the largest h with
|R(h lambda)| <= 1 on the ray of lambda, found on a fine grid of h |lambda| and refined by
bisection.
"""

from __future__ import annotations

import math

import numpy as np

from ._params import FIELDS

# Stability polynomials' coefficients, lowest order first
RK4_POLY = (1.0, 1.0, 1 / 2, 1 / 6, 1 / 24)
DOPRI5_POLY = (1.0, 1.0, 1 / 2, 1 / 6, 1 / 24, 1 / 120, 1 / 600)
_I = {name: FIELDS.index(name) for name in ("r", "l", "k_i", "c_i", "m_h")}
_RHO_MAX = 6.0  # past any explicit RK's region: RK4's reaches 2.83, DOPRI5's 3.31


def _growth(poly: tuple[float, ...], z: np.ndarray) -> np.ndarray:
    out = np.zeros_like(z)
    for c in reversed(poly):
        out = out * z + c
    return np.abs(out)


def stable_rho(poly: tuple[float, ...], angle: np.ndarray) -> np.ndarray:
    """The largest rho with |R(rho e^{i angle})| <= 1 from 0 up: the step bound times
    |lambda| along each ray (angle in (pi/2, 3 pi/2]: the left half-plane)."""
    angle = np.atleast_1d(np.asarray(angle, dtype=float))
    rho = np.linspace(0.0, _RHO_MAX, 301)[1:]  # a step of 0.02: no region is thinner
    ray = np.exp(1j * angle)[:, None]
    bad = _growth(poly, rho[None, :] * ray) > 1.0 + 1e-12
    first = np.where(bad.any(axis=1), bad.argmax(axis=1), rho.size)
    lo = np.where(first > 0, rho[np.maximum(first - 1, 0)], 0.0)
    hi = rho[np.minimum(first, rho.size - 1)]
    for _ in range(32):  # to 0.02 / 2^32: far below any step's own precision
        mid = 0.5 * (lo + hi)
        ok = _growth(poly, mid * ray[:, 0]) <= 1.0 + 1e-12
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return lo


def circuit_bound(rows: np.ndarray, poly: tuple[float, ...] = RK4_POLY) -> np.ndarray:
    """The step (s) above which the armature circuit's mode grows, per parameter row."""
    rows = np.atleast_2d(rows)
    rate = rows[:, _I["r"]] / rows[:, _I["l"]]
    return stable_rho(poly, np.pi)[0] / rate


def contact_bound(rows: np.ndarray, poly: tuple[float, ...] = RK4_POLY) -> np.ndarray:
    """The step (s) above which the barrier contact's mode grows, per parameter row."""
    rows = np.atleast_2d(rows)
    m, c, k = rows[:, _I["m_h"]], rows[:, _I["c_i"]], rows[:, _I["k_i"]]
    disc = (c * c - 4.0 * m * k).astype(complex)
    lam = (-c - np.sqrt(disc)) / (2.0 * m)  # the root of the larger modulus
    return stable_rho(poly, np.angle(lam) % (2 * np.pi)) / np.abs(lam)


def paper_unstable(rows: np.ndarray, dt_free: float, dt_impact: float) -> np.ndarray:
    """Rows whose fixed steps RK4 cannot take stably: dt_free or dt_impact above the
    circuit's bound, or dt_impact (the step at the barrier) above the contact's."""
    circuit = circuit_bound(rows)
    return (dt_free > circuit) | (dt_impact > np.minimum(circuit, contact_bound(rows)))


def describe(value: float) -> str:
    """A step in readable units."""
    if value >= 1.0 or not math.isfinite(value):
        return f"{value:g} s"
    return f"{value * 1e3:.3g} ms" if value >= 1e-3 else f"{value * 1e6:.3g} us"


def step_problems(
    row: np.ndarray, method: str, options: dict, T: float, integrator: str | None = None
) -> list[str]:
    """What no run with these parameters can do: a fixed step above its stability bound,
    or a duration T that takes more steps than ``max_steps`` allows (each step is at most
    dt_free; DOPRI5's at most its bound on the circuit; any event step at most half the
    suspension's period, sqrt(m_h / k_h1) pi, and at most ``max_step``)."""
    row = np.atleast_2d(row)
    out = []
    circuit = float(circuit_bound(row)[0])
    tau = float(row[0, _I["l"]] / row[0, _I["r"]])
    if method == "paper_rk4":
        contact = float(contact_bound(row)[0])
        dt_free, dt_impact = float(options["dt_free"]), float(options["dt_impact"])
        if dt_free > circuit:
            out.append(
                f"`dt_free` must be at most {describe(circuit)}, RK4's stability bound on "
                f"the armature circuit (2.785 l/r, l/r = {describe(tau)}); got {dt_free:g} s"
            )
        if dt_impact > min(circuit, contact):
            which = (
                f"the barrier contact (k_i, c_i on m_h), {describe(contact)}"
                if contact < circuit
                else f"the armature circuit (2.785 l/r), {describe(circuit)}"
            )
            out.append(
                f"`dt_impact` must be at most RK4's stability bound on {which}; got {dt_impact:g} s"
            )
        longest, why = dt_free, "dt_free"
    else:
        k_h1 = float(row[0, FIELDS.index("k_h1")])
        longest = math.pi * math.sqrt(float(row[0, _I["m_h"]]) / k_h1) if k_h1 > 0 else math.inf
        why = "half the suspension's period"
        if integrator == "dopri5":
            dopri = float(stable_rho(DOPRI5_POLY, np.pi)[0]) * tau
            if dopri < longest:
                longest, why = dopri, "DOPRI5's stability bound on the armature circuit"
        if float(options.get("max_step", math.inf)) < longest:
            longest, why = float(options["max_step"]), "`max_step`"
    steps = T / longest
    if steps > int(options["max_steps"]):
        out.append(
            f"`T` = {T:g} s takes at least {steps:.3g} steps (T over {describe(longest)}, "
            f"{why}), above `max_steps` = {int(options['max_steps']):,}: every run would "
            "end at MAX_STEPS; shorten T or raise max_steps"
        )
    return out
