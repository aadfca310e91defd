"""Linearisation of a batched system by central differences, in one batched call of its ``rhs``."""

from __future__ import annotations

import numpy as np

from maglev_env.forces.base import Array
from maglev_env.physics.base import BatchedSystem

DEFAULT_STEP = 1.0e-6
"""Central-difference step (m, rad, m/s, rad/s, N): truncation ~ step^2, round-off ~ 1e-16 / step."""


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
    m = nx + nu
    offsets = np.concatenate([np.eye(m), -np.eye(m)]) * step  # (2m, m)
    z = np.concatenate([x0, u0], axis=1)[:, np.newaxis, :] + offsets[np.newaxis]  # (n, 2m, m)
    z = z.reshape(n * 2 * m, m)
    tiled = system.select(np.repeat(np.arange(n), 2 * m))
    f = tiled.rhs(z[:, :nx], z[:, nx:] if nu else None).reshape(n, 2, m, nx)
    jac = (f[:, 0] - f[:, 1]) / (2.0 * step)  # (n, m, nx): d f / d z_j in row j
    jac = np.swapaxes(jac, 1, 2)
    return jac[:, :, :nx], jac[:, :, nx:]


def stiffness_matrix(system: BatchedSystem, x0: Array | None = None, *, step: float = DEFAULT_STEP) -> Array:
    """Generalised stiffness ``K = -M dq_ddot/dq (N, nq, nq)`` at ``x0`` (positive K: restoring)."""
    a, _ = linearize(system, x0, step=step)
    nq = system.nq
    return -system.mass_matrix_diagonal[:, :, np.newaxis] * a[:, nq:, :nq]
