"""The small interface every force model implements.

A force model knows nothing of the vehicle: it maps the *local* gaps of each magnet (and their rates) to
the forces that magnet feels. Arrays are batch-first: gaps ``(N, n_magnets)``, conditions ``(N, 1)`` so
that every row of a batch may sit at its own operating point (a stability map sweeps h0, g0, v in one
call). The vehicle kinematics (``maglev_env.physics``) turn these forces into generalised forces.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class MagnetForces(NamedTuple):
    """Forces on each magnet in guideway axes (N), each ``(N, n_magnets)``.

    ``lift`` pushes the magnet up, away from the horizontal leg; ``guidance`` pushes it away from the
    vertical leg beside it (toward the guideway centreline); ``drag`` acts against the direction of travel.
    """

    lift: Array
    guidance: Array
    drag: Array


class ForceConditions(NamedTuple):
    """Per-row operating conditions of a force model, each ``(N, 1)``.

    Built once per batch by :meth:`ForceModel.conditions`, then passed to every force evaluation.
    """

    speed: Array
    """Vehicle speed v (m/s)."""
    speed_factor: Array
    """Thin-sheet factor multiplying the static (perfect-conductor) map (-)."""
    drag_ratio: Array
    """F_D / (F_L + F_G) (-); w / v for a thin sheet (Davis, via Saslow 1992)."""
    h_ref: Array
    """Reference (design) levitation gap about which the circulatory term is written (m)."""
    g_ref: Array
    """Reference (design) guidance gap (m)."""
    circulation: Array
    """Circulatory cross-stiffness S_c = eta_c |dF_G/dg|(h_ref, g_ref) (N/m)."""
    lift_lag: Array
    """Eddy-current lag time of the lift force tau_L (s)."""
    guidance_lag: Array
    """Eddy-current lag time of the guidance force tau_G (s)."""


@runtime_checkable
class ForceModel(Protocol):
    """What the vehicles need of a force model."""

    name: str

    def conditions(
        self,
        *,
        speed: Array,
        conductivity: Array,
        thickness: Array,
        h_ref: Array,
        g_ref: Array,
    ) -> ForceConditions:
        """Resolve the per-row conditions (all inputs ``(N,)`` or ``(N, 1)``, SI)."""
        ...

    def forces(self, h: Array, g: Array, h_rate: Array, g_rate: Array, cond: ForceConditions) -> MagnetForces:
        """Forces on each magnet for local gaps and gap rates ``(N, n_magnets)`` (m, m/s)."""
        ...

    def valid_gaps(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((h_min, h_max), (g_min, g_max))`` (m) over which the model's force map is defined."""
        ...
