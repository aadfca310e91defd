"""Actuator dynamics: the control coils' first-order lag (issue 4), written once for every front-end."""

from __future__ import annotations

import math

import numpy as np

from maglev_env._jit import row_kernel
from maglev_env.forces.base import Array


def lag_coefficients(dt: float, lag: float) -> tuple[float, float]:
    """``(decay, ratio)`` of :func:`lag_step`: ``exp(-dt / lag)`` and ``(lag / dt)(1 - decay)`` (both 0 for an
    ideal actuator, ``lag = 0``)."""
    if lag == 0.0:
        return 0.0, 0.0
    decay = math.exp(-dt / lag)
    return decay, (lag / dt) * (1.0 - decay)


@row_kernel
def lag_step(force: Array, command: Array, decay: float, ratio: float, mean: Array, end: Array) -> None:
    """Exact solution of ``lag f_dot + f = command`` over one step with the command held, for each actuator:
    ``end = c + (f - c) decay``, ``mean = c + (f - c) ratio`` (the force averaged over the step, what an
    integrator holding the force should apply, so the impulse is exact)."""
    for i in range(force.size):
        c = command[i]
        mean[i] = c + (force[i] - c) * ratio
        end[i] = c + (force[i] - c) * decay


def first_order_lag(force: Array, command: Array, dt: float, lag: float) -> tuple[Array, Array]:
    """``(mean, end)`` of :func:`lag_step` for arrays of any (matching) shape; ``lag = 0`` is an ideal
    actuator (both equal the command)."""
    command = np.ascontiguousarray(command, dtype=float)
    if lag == 0.0:
        return command.copy(), command.copy()
    force = np.ascontiguousarray(np.broadcast_to(force, command.shape), dtype=float)
    mean, end = np.empty_like(command), np.empty_like(command)
    lag_step(force.ravel(), command.ravel(), *lag_coefficients(dt, lag), mean.ravel(), end.ravel())
    return mean, end
