"""How a person reads a design: k_h1/m_h in rad²/s² and the gap g in mm, as the figures
draw them, everywhere the console, a report or a figure says one (the cubes, the
configuration and the API keep SI metres)."""

from __future__ import annotations

MM = 1e3  # metres to millimetres


def design(k: float, g: float) -> str:
    """A design as text: ``(1580, 11 mm)`` for k_h1/m_h = 1580 rad²/s² and g = 0.011 m."""
    return f"({k:.6g}, {gap_mm(g)})"


def gap_mm(g: float) -> str:
    """A gap in metres, said in millimetres: ``11 mm``, ``7.5 mm``."""
    return f"{round(g * MM, 6):g} mm"
