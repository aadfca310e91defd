"""Names and indices of the state vector, shared by physics, diagnostics, plots and the CLI.

A state is ``x = (q, q_dot)``: generalised coordinates first, then their rates, batch-first ``(N, 2 nq)``.
Translations in metres, rotations in radians.
"""

from __future__ import annotations

from maglev_env.units import DEG, MM

DOF_3DOF = ("heave", "slip", "roll")
"""3-DOF coordinates: heave z (up), slip y (toward magnet 2's wall), roll phi (from +y toward +z)."""
DOF_5DOF = ("heave", "slip", "roll", "pitch", "yaw")
"""5-DOF coordinates."""
ROTATIONS = frozenset({"roll", "pitch", "yaw"})
"""Coordinates that are angles (rad inside, degrees at the command line)."""


def is_rotation(dof: str) -> bool:
    """True for angular coordinates."""
    return dof in ROTATIONS


def display_unit(dof: str) -> tuple[float, str]:
    """``(SI value of one display unit, unit name)``: degrees for angles, millimetres for translations."""
    return (DEG, "deg") if is_rotation(dof) else (MM, "mm")
