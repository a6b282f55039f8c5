"""Physical parameters of the motor-cart-hammer-barrier system (docs/MODEL.md section 6).

The kernels see parameters only as a flat float64 row in the order of ``FIELDS``;
this module owns that layout, the defaults and the validation.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, fields

import numpy as np

# Validation rules, field -> (rule text, predicate).  Masses, stiffnesses, inductance,
# resistance, inertia and eccentricity must be > 0; dampings, zeta_int, r_h and gap >= 0.
_POSITIVE = ("nu", "r", "l", "j_m", "k_e", "k_i", "m_c", "m_h", "eccentricity", "k_h1")
_NON_NEGATIVE = ("b_m", "c_pin", "c_ext", "zeta_int", "r_h", "c_i", "gap")

_UNITS = {
    "nu": "V",
    "r": "ohm",
    "l": "H",
    "j_m": "kg m^2",
    "b_m": "N m s",
    "k_e": "V s",
    "c_pin": "N s/m",
    "c_ext": "N s/m",
    "zeta_int": "1",
    "r_h": "1/m^2",
    "k_i": "N/m",
    "c_i": "N s/m",
    "m_c": "kg",
    "m_h": "kg",
    "eccentricity": "m",
    "k_h1": "N/m",
    "gap": "m",
}


@dataclass(frozen=True)
class Parameters:
    """Parameters in SI units; defaults are docs/MODEL.md section 6 with section 7's masses.

    ``k_h1`` defaults to 1580 * m_h (the paper's deterministic optimum k_h1/m_h = 1580
    rad^2/s^2) and ``gap`` to 0.011 m.  The hammer's damping c_int = 2 zeta_int sqrt(m_h k_h1)
    and cubic stiffness k_h3 = r_h k_h1 follow k_h1; the kernels derive them per run.
    """

    nu: float = 2.4  # source voltage, V
    r: float = 0.307  # armature resistance, ohm
    l: float = 1.88e-4  # armature inductance, H  # noqa: E741 (the paper's symbol)
    j_m: float = 1.21e-4  # motor inertia, kg m^2
    b_m: float = 1.5452e-4  # motor viscous damping, N m s
    k_e: float = 0.0533  # motor constant, V s (= N m / A)
    c_pin: float = 5.0  # pin-slot viscous friction, N s/m
    c_ext: float = 5.0  # cart-rail viscous friction, N s/m
    zeta_int: float = 0.05  # hammer suspension damping ratio
    r_h: float = 0.30  # k_h3 / k_h1, 1/m^2
    k_i: float = 1.0e6  # barrier stiffness, N/m
    c_i: float = 1.0e3  # barrier damping, N s/m
    m_c: float = 0.3  # cart mass, kg
    m_h: float = 0.5  # hammer mass, kg
    eccentricity: float = 0.01  # pin eccentricity Delta, m
    k_h1: float = 1580.0 * 0.5  # hammer suspension linear stiffness, N/m
    gap: float = 0.011  # barrier gap g, m

    def __post_init__(self) -> None:
        for f in fields(self):
            check_value(f.name, getattr(self, f.name))

    @classmethod
    def from_ratios(
        cls,
        *,
        stiffness_ratio: float = 1580.0,
        mass_ratio: float | None = None,
        m_h: float = 0.5,
        **others: float,
    ) -> Parameters:
        """Build from the design ratios: ``stiffness_ratio`` = k_h1/m_h (rad^2/s^2) and
        ``mass_ratio`` = m_c/m_h; ``m_h`` (kg) and any other field pass through.

        >>> Parameters.from_ratios(stiffness_ratio=957.0, gap=0.018).k_h1
        478.5
        """
        check_value("stiffness_ratio", stiffness_ratio, positive=True)
        kwargs = dict(others, m_h=m_h, k_h1=stiffness_ratio * m_h)
        if mass_ratio is not None:
            check_value("mass_ratio", mass_ratio, positive=True)
            kwargs["m_c"] = mass_ratio * m_h
        return cls(**kwargs)

    @property
    def stiffness_ratio(self) -> float:
        """k_h1 / m_h, rad^2/s^2."""
        return self.k_h1 / self.m_h

    @property
    def mass_ratio(self) -> float:
        """m_c / m_h."""
        return self.m_c / self.m_h

    def replace(self, **changes: float) -> Parameters:
        return Parameters(**{**asdict(self), **changes})

    def as_row(self) -> np.ndarray:
        """The kernel layout: float64 values in the order of ``FIELDS``."""
        return np.array([getattr(self, name) for name in FIELDS], dtype=np.float64)


FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Parameters))
UNITS: dict[str, str] = dict(_UNITS)


def check_value(name: str, value: object, *, positive: bool | None = None) -> None:
    """Raise ``ValueError`` naming the field, the value and the rule if ``value`` breaks it."""
    if positive is None:
        positive = name in _POSITIVE
    rule = "finite and > 0" if positive else "finite and >= 0"
    unit = _UNITS.get(name)
    where = f" {unit}" if unit and unit != "1" else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"`{name}` must be a real number, {rule}{where}; got {value!r}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond a float's range
        x = math.inf
    if not math.isfinite(x) or (x <= 0.0 if positive else x < 0.0):
        raise ValueError(f"`{name}` must be {rule}{where}; got {value!r}")


def check_column(name: str, values: np.ndarray, *, positive: bool | None = None) -> None:
    """Vectorised ``check_value`` for a batch column; names the first offending row."""
    if positive is None:
        positive = name in _POSITIVE
    bad = ~np.isfinite(values) | ((values <= 0.0) if positive else (values < 0.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        try:
            check_value(name, float(values[i]), positive=positive)
        except ValueError as exc:
            raise ValueError(f"row {i}: {exc}") from None
