"""Actuator dynamics: the control coils' first-order lag, written once for every front-end.

Under a command ``c`` held over a substep, ``lag f_dot + f = c`` has the exact solution
``f(t0 + s) = c + (f(t0) - c) exp(-s / lag)``. The agent step feeds RK4 that solution at its stage times
(``s = 0, dt/2, dt``), so the stepped motion keeps RK4's fourth order while the actuators move; holding the
force at its mean over the substep instead (exact impulse) makes the scheme second order.
"""

from __future__ import annotations

import math

import numpy as np

from maglev_env._jit import row_kernel
from maglev_env.forces.base import Array


def lag_coefficients(dt: float, lag: float) -> tuple[float, float, float]:
    """Weights ``(d_start, d_half, d_end)`` of the force at RK4's stage times ``0, dt/2, dt`` of a substep
    (:func:`lag_stages`): ``1, exp(-dt / (2 lag)), exp(-dt / lag)``; all 0 for an ideal actuator
    (``lag = 0``: the force is the command at once)."""
    if lag == 0.0:
        return 0.0, 0.0, 0.0
    return 1.0, math.exp(-0.5 * dt / lag), math.exp(-dt / lag)


@row_kernel
def lag_stages(force: Array, command: Array, weights: tuple, start: Array, half: Array, end: Array) -> None:
    """The exact lagged force of each actuator at a substep's start, middle and end (module docstring):
    ``c + (f - c) d`` for the weights ``d`` of :func:`lag_coefficients`; ``force`` is the force at the
    start of the substep, ``command`` the held command."""
    d_start, d_half, d_end = weights
    for i in range(force.size):
        c = command[i]
        gap = force[i] - c
        start[i] = c + gap * d_start
        half[i] = c + gap * d_half
        end[i] = c + gap * d_end


def lag_stage_forces(force: Array, command: Array, dt: float, lag: float) -> tuple[Array, Array, Array]:
    """``(start, half, end)`` of :func:`lag_stages` for arrays of any (matching) shape."""
    command = np.ascontiguousarray(command, dtype=float)
    force = np.ascontiguousarray(np.broadcast_to(force, command.shape), dtype=float)
    start, half, end = np.empty_like(command), np.empty_like(command), np.empty_like(command)
    lag_stages(force.ravel(), command.ravel(), lag_coefficients(dt, lag), start.ravel(), half.ravel(), end.ravel())
    return start, half, end
