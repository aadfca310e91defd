"""Equilibria: where the accelerations vanish at rest."""

from __future__ import annotations

import numpy as np
from scipy.optimize import root

from maglev_env.forces.base import Array
from maglev_env.params import ParameterError
from maglev_env.physics.base import BatchedSystem

EQUILIBRIUM_TOL = 1.0e-12


def find_equilibrium(system: BatchedSystem, x_guess: Array | None = None) -> Array:
    """Equilibrium states ``(N, nx)`` (rates zero), one root solve per row that is not already at rest.

    Rows whose accelerations at ``x_guess`` (default: the design position ``x = 0``) are already below
    1e-12 of g are returned as they are; the rest are solved with ``scipy.optimize.root`` (hybr). A row
    without an equilibrium raises ``ValueError`` saying which.
    """
    n, nx, nq = system.n_batch, system.nx, system.nq
    x = np.zeros((n, nx)) if x_guess is None else np.array(x_guess, dtype=float).reshape(n, nx)
    x[:, nq:] = 0.0
    residual = np.abs(system.rhs(x)[:, nq:]).max(axis=1)
    for i in np.flatnonzero(residual > EQUILIBRIUM_TOL * 9.81):
        row = system.select([i])

        def accelerations(q: Array, row: BatchedSystem = row) -> Array:
            state = np.concatenate([q, np.zeros(nq)])[np.newaxis]
            return row.rhs(state)[0, nq:]

        # First the first coordinate alone (heave carries the weight), then all of them from there: a
        # divergent (saddle) equilibrium is still an equilibrium, but a full solve can slide off it.
        guess = x[i, :nq].copy()
        first = root(lambda q0, g=guess: accelerations(np.concatenate([q0, g[1:]]))[:1], guess[:1], method="hybr")
        guess[0] = first.x[0]
        solution = root(accelerations, guess, method="hybr", options={"xtol": 1e-13})
        candidates = [solution.x, guess]
        if np.max(np.abs(accelerations(solution.x))) > 1e-8:
            # hybr can stall near the soft (slip, yaw) directions: try it from the design position and
            # Levenberg-Marquardt from both starts, and keep the smallest residual.
            for start in (guess, x[i, :nq]):
                candidates.append(root(accelerations, start, method="hybr", options={"xtol": 1e-13}).x)
                candidates.append(root(accelerations, start, method="lm", options={"xtol": 1e-14, "ftol": 1e-14}).x)
        best = min(candidates, key=lambda q: np.max(np.abs(accelerations(q))))
        if np.max(np.abs(accelerations(best))) > 1e-8:
            reason = " ".join(solution.message.split())
            raise ParameterError(
                "mass",
                f"no equilibrium found for batch row {i} ({reason}): the vehicle is too heavy or too light for "
                "the force map to hold it within its gap range",
            )
        x[i, :nq] = best
    return x
