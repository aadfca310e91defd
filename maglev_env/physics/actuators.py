"""Actuator dynamics: the control coils' first-order lag (issue 4), written once for every front-end."""

from __future__ import annotations

import numpy as np

from maglev_env.forces.base import Array


def first_order_lag(force: Array, command: Array, dt: float, lag: float) -> tuple[Array, Array]:
    """Exact solution of ``lag f_dot + f = command`` over ``dt`` with the command held.

    Returns ``(mean, end)``: the force averaged over the step (what an integrator holding the force over
    the step should apply, so the impulse is exact) and the force at its end (the new actuator state).
    ``lag = 0`` is an ideal actuator.
    """
    if lag == 0.0:
        return command.copy(), command.copy()
    decay = np.exp(-dt / lag)
    end = command + (force - command) * decay
    mean = command + (force - command) * (lag / dt) * (1.0 - decay)
    return mean, end
