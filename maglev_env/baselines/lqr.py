"""LQR on the linearised plant, in the environment's own (scaled) coordinates.

The plant is the vehicle with its actuators (``ActuatedVehicle``) linearised at the equilibrium by the same
``rhs`` the environments integrate. With the observation ``o = T (x - x_eq)`` (``T`` the inverse scales)
and the normalised action ``a`` (force = ``F a``), the design model is ``o_dot = T A T^-1 o + T B F a``; the
cost is the environment's reward, ``integral(o' Q o + a' R a) dt``, with ``Q = diag(w_d, ..., w_v, ...)``
and ``R = w_u I`` (the actuator lag is left out of the design). The Riccati equation is scipy's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import solve_continuous_are

from maglev_env.diagnostics.linearize import linearize
from maglev_env.forces.base import Array


@dataclass(frozen=True)
class LQRDesign:
    """Matrices of one design (scaled coordinates): model, weights, Riccati solution and gain."""

    a: Array
    b: Array
    q: Array
    r: Array
    p: Array
    k: Array

    @property
    def closed_loop_poles(self) -> Array:
        return np.linalg.eigvals(self.a - self.b @ self.k)


def scaled_model(task: Any, row: int = 0) -> tuple[Array, Array]:
    """``(A, B)`` of one row of a :class:`~maglev_env.envs.core.TaskBatch` in observation/action units."""
    system = task.system.select([row])
    a, b = linearize(system, task.x_eq[row : row + 1], np.zeros((1, task.nu)))
    scale = np.concatenate([task.scales.displacement[row], task.scales.velocity[row]])
    t, t_inv = np.diag(1.0 / scale), np.diag(scale)
    return t @ a[0] @ t_inv, t @ b[0] @ np.diag(task.force_scale[row])


def lqr_design(task: Any, row: int = 0, control_weight: float | None = None) -> LQRDesign:
    """The LQR of one operating point with the environment's reward weights (``control_weight`` overrides
    w_u, which must be positive for the Riccati equation)."""
    a, b = scaled_model(task, row)
    nq = task.vehicle.nq
    config = task.config
    q = np.diag([config.weight_displacement] * nq + [config.weight_velocity] * nq)
    w_u = config.weight_control if control_weight is None else control_weight
    if w_u <= 0.0:
        raise ValueError(f"LQR needs a positive control weight, got {w_u!r}; pass control_weight=")
    r = w_u * np.eye(b.shape[1])
    p = solve_continuous_are(a, b, q, r)
    k = np.linalg.solve(r, b.T @ p)
    return LQRDesign(a, b, q, r, p, k)


class LQRController:
    """``a = clip(-K o, -1, 1)``: LQR on the linearised plant, saturated at the actuator limits."""

    def __init__(self, env: Any, control_weight: float | None = None) -> None:
        task = env.unwrapped.task
        self.design = lqr_design(task, 0, control_weight)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        observation = np.asarray(observation, dtype=np.float64)
        action = -observation @ self.design.k.T
        return np.clip(action, -1.0, 1.0).astype(np.float32), state
