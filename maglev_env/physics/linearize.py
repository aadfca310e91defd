"""Linearisation of a batched system by central differences, in one batched call of its ``rhs``."""

from __future__ import annotations

import numpy as np

from maglev_env.forces.base import Array
from maglev_env.physics.base import BatchedSystem

DEFAULT_STEP = 1.0e-6
"""Central-difference step (m, rad, m/s, rad/s, N): truncation ~ step^2, round-off ~ 1e-16 / step."""


def _central_differences(evaluate, z0: Array, step: float) -> Array:
    """``d evaluate / dz`` at every row of ``z0 (n, m)``: ``(n, p, m)``; ``evaluate`` maps ``(k, m)`` rows to
    ``(k, p)`` and is called once, on all ``2 m n`` perturbed rows (row-major: row, sign, coordinate)."""
    n, m = z0.shape
    offsets = np.concatenate([np.eye(m), -np.eye(m)]) * step  # (2m, m)
    z = (z0[:, np.newaxis, :] + offsets[np.newaxis]).reshape(n * 2 * m, m)
    f = evaluate(z).reshape(n, 2, m, -1)
    return np.swapaxes((f[:, 0] - f[:, 1]) / (2.0 * step), 1, 2)


def linearize(
    system: BatchedSystem, x0: Array | None = None, u0: Array | None = None, *, step: float = DEFAULT_STEP
) -> tuple[Array, Array]:
    """Jacobians ``A = df/dx (N, nx, nx)`` and ``B = df/du (N, nx, nu)`` at ``(x0, u0)``.

    Like python-control's ``NonlinearIOSystem.linearize``, with a leading batch axis: all ``2 (nx + nu)``
    perturbed evaluations of all N rows go through a single ``rhs`` call.
    """
    n, nx, nu = system.n_batch, system.nx, system.nu
    x0 = np.zeros((n, nx)) if x0 is None else np.asarray(x0, dtype=float).reshape(n, nx)
    u0 = np.zeros((n, nu)) if u0 is None else np.asarray(u0, dtype=float).reshape(n, nu)
    tiled = system.select(np.repeat(np.arange(n), 2 * (nx + nu)))
    jac = _central_differences(
        lambda z: tiled.rhs(z[:, :nx], z[:, nx:] if nu else None), np.concatenate([x0, u0], axis=1), step
    )
    return jac[:, :, :nx], jac[:, :, nx:]


def state_matrix(system: BatchedSystem, x0: Array | None = None, *, step: float = DEFAULT_STEP) -> Array:
    """``A = df/dx (N, nx, nx)`` at ``x0`` with no input: :func:`linearize`'s A without the ``2 nu`` input
    perturbations (a third fewer rows for the 5-DOF vehicle), for eigen-analyses."""
    n, nx = system.n_batch, system.nx
    x0 = np.zeros((n, nx)) if x0 is None else np.asarray(x0, dtype=float).reshape(n, nx)
    tiled = system.select(np.repeat(np.arange(n), 2 * nx))
    return _central_differences(tiled.rhs, x0, step)


def acceleration_jacobian(system: BatchedSystem, q0: Array, *, step: float = DEFAULT_STEP) -> Array:
    """``d q_ddot / dq (N, nq, nq)`` at rest at the coordinates ``q0 (N, nq)`` (one ``rhs`` call)."""
    n, nq = q0.shape
    tiled = system.select(np.repeat(np.arange(n), 2 * nq))
    return _central_differences(lambda q: tiled.rhs(np.hstack([q, np.zeros_like(q)]))[:, nq:], q0, step)


def stiffness_matrix(system: BatchedSystem, x0: Array | None = None, *, step: float = DEFAULT_STEP) -> Array:
    """Generalised stiffness ``K = -M dq_ddot/dq (N, nq, nq)`` at the coordinates of ``x0`` (at rest;
    positive K: restoring)."""
    n, nq = system.n_batch, system.nq
    q0 = np.zeros((n, nq)) if x0 is None else np.asarray(x0, dtype=float).reshape(n, -1)[:, :nq]
    return -system.mass_matrix_diagonal[:, :, np.newaxis] * acceleration_jacobian(system, q0, step=step)
