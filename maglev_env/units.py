"""The one place where units are converted.

Everything inside the package is SI (m, rad, s, N, kg). The command line and configuration files speak
millimetres and degrees, as the paper does; they convert here, at the boundary, and nowhere else.
"""

from __future__ import annotations

import math

MM = 1.0e-3
"""One millimetre in metres."""
DEG = math.pi / 180.0
"""One degree in radians."""
MU0 = 4.0e-7 * math.pi
"""Vacuum permeability (H/m); the classical value, to the 1e-10 the forces need."""
STANDARD_GRAVITY = 9.80665
"""Standard gravity (m/s^2)."""


def mm_to_m(value: float) -> float:
    """Millimetres to metres."""
    return value * MM


def m_to_mm(value: float) -> float:
    """Metres to millimetres."""
    return value / MM


def deg_to_rad(value: float) -> float:
    """Degrees to radians."""
    return value * DEG


def rad_to_deg(value: float) -> float:
    """Radians to degrees."""
    return value / DEG
