"""Equilibria: where the accelerations vanish at rest."""

from __future__ import annotations

import numpy as np

from maglev_env.forces.base import Array
from maglev_env.params import ParameterError
from maglev_env.physics.base import BatchedSystem
from maglev_env.physics.linearize import acceleration_jacobian

EQUILIBRIUM_TOL = 1.0e-12
"""At rest: every acceleration below this fraction of g."""
NEWTON_ITERATIONS = 30
ACCEPT_TOL = 1.0e-8
"""Largest acceleration (m/s^2, rad/s^2) accepted as an equilibrium."""


def _accelerations(system: BatchedSystem, q: Array) -> Array:
    return system.rhs(np.hstack([q, np.zeros_like(q)]))[:, system.nq :]


def _newton_steps(jacobian: Array, residual: Array) -> tuple[Array, Array]:
    """``-J^-1 f`` per row, and which rows could be solved (singular rows get a zero step)."""
    try:
        return -np.linalg.solve(jacobian, residual[:, :, np.newaxis])[:, :, 0], np.ones(len(residual), dtype=bool)
    except np.linalg.LinAlgError:
        steps, ok = np.zeros_like(residual), np.ones(len(residual), dtype=bool)
        for k in range(len(residual)):
            try:
                steps[k] = -np.linalg.solve(jacobian[k], residual[k])
            except np.linalg.LinAlgError:
                ok[k] = False
        return steps, ok


def batched_newton(system: BatchedSystem, q: Array) -> tuple[Array, Array]:
    """Newton's method on the accelerations at rest, all rows at once (one ``rhs`` call for the residuals
    and one for the finite-difference Jacobians per iteration), halving a row's step while it does not
    reduce that row's residual; a row whose Jacobian is singular or whose step cannot be made to help is
    dropped from the iteration (the caller's per-row solvers take it). Returns the coordinates reached and
    their largest accelerations; a row's residual never increases."""
    q = q.copy()
    tol = EQUILIBRIUM_TOL * 9.81
    f = _accelerations(system, q)
    norm = np.abs(f).max(axis=1)
    stalled = np.zeros(len(q), dtype=bool)
    for _ in range(NEWTON_ITERATIONS):
        live = np.flatnonzero(~(norm <= tol) & ~stalled)  # (a NaN residual is not converged)
        if live.size == 0:
            break
        rows = system.select(live)
        step, solvable = _newton_steps(acceleration_jacobian(rows, q[live]), f[live])
        improved = np.zeros(live.size, dtype=bool)
        for _halving in range(6):
            trial = q[live] + step
            f_trial = _accelerations(rows, trial)
            norm_trial = np.abs(f_trial).max(axis=1)
            accept = solvable & ~improved & np.isfinite(norm_trial) & (norm_trial < norm[live])
            target = live[accept]
            q[target], f[target], norm[target] = trial[accept], f_trial[accept], norm_trial[accept]
            improved |= accept
            if improved[solvable].all():
                break
            step = np.where(improved[:, np.newaxis], 0.0, 0.5 * step)
        stalled[live[~improved]] = True
    return q, norm


def _describe_model(system: BatchedSystem) -> str:
    """The force model's name, for messages (a vehicle, an actuated vehicle or any batched system)."""
    vehicle = getattr(system, "vehicle", system)
    model = getattr(vehicle, "force_model", None)
    return repr(getattr(model, "name", type(model).__name__)) if model is not None else type(system).__name__


def _gap_text(system: BatchedSystem, state: Array) -> str:
    """``" at gaps h = [...] mm, g = [...] mm"`` of one state, or ``""`` for a system without gaps."""
    vehicle = getattr(system, "vehicle", system)
    if not hasattr(vehicle, "gaps"):
        return ""
    with np.errstate(all="ignore"):
        h, g, _, _ = vehicle.gaps(state[np.newaxis])
    return f" at gaps h = {np.round(h[0] * 1e3, 4).tolist()} mm, g = {np.round(g[0] * 1e3, 4).tolist()} mm"


def _non_finite_error(system: BatchedSystem, x: Array, row: int, row_name: int | None = None) -> ValueError:
    """``x[row]`` is a state of batch row ``row_name`` (default ``row``) with non-finite accelerations."""
    name = row if row_name is None else row_name
    return ValueError(
        f"force model {_describe_model(system)} gives non-finite accelerations for batch row {name}"
        f"{_gap_text(system.select([name]), x[row])}: the forces there are NaN or infinite, so no equilibrium "
        "can be found; check the force table (NaN entries) and the model's terms"
    )


def _no_equilibrium_error(system: BatchedSystem, row: int) -> ParameterError:
    """Which vehicle cannot be held, with its mass and where it comes from (``field``: the parameter to change)."""
    vehicle = getattr(system, "vehicle", system)
    params, mass = getattr(vehicle, "params", None), getattr(vehicle, "mass", None)
    model = _describe_model(system)
    if not params or mass is None:
        return ParameterError("mass", f"no equilibrium found for batch row {row} (force model {model})")
    p = params[row]
    origin = "given" if p.mass is not None else f"fixed by its design gaps at {p.reference_speed:g} m/s"
    field = "mass" if p.mass is not None or p.speed == p.reference_speed else "speed"
    return ParameterError(
        field,
        f"no equilibrium found for batch row {row} (mass {mass[row, 0]:.6g} kg, {origin}; running at "
        f"{p.speed:g} m/s; force model {model}): the lift cannot hold it within the force map's gaps",
    )


def _outside_map(system: BatchedSystem, x: Array) -> Array:
    """Rows whose state puts a gap outside the force map (no equilibrium of the model: its forces there are
    extrapolated); all False for a system without gap events."""
    events = getattr(system, "gap_events", None)
    if events is None:
        return np.zeros(len(x), dtype=bool)
    with np.errstate(all="ignore"):
        return events(x) > 0


def find_equilibrium(system: BatchedSystem, x_guess: Array | None = None, *, missing: str = "raise") -> Array:
    """Equilibrium states ``(N, nx)`` (rates zero).

    Rows whose accelerations at ``x_guess`` (default: the design position ``x = 0``) are already below
    1e-12 of g are returned as they are; the rest go through a batched Newton iteration
    (:func:`batched_newton`, all rows together), and any row it leaves above 1e-8 through per-row
    ``scipy.optimize.root`` solves (hybr, then Levenberg-Marquardt). Newton converges to the nearest
    equilibrium whatever its stability, so a divergent (saddle) equilibrium is found as well. An equilibrium
    must keep every gap inside the force map. A row without one raises ``ValueError`` saying which
    (``missing="nan"``: its row is NaN instead, for maps over ranges where the vehicle cannot levitate
    everywhere); non-finite accelerations (NaN forces) always raise, naming the force model and the gaps.
    """
    if missing not in ("raise", "nan"):
        raise ValueError(f"missing must be 'raise' or 'nan', got {missing!r}")
    n, nx, nq = system.n_batch, system.nx, system.nq
    x = np.zeros((n, nx)) if x_guess is None else np.array(x_guess, dtype=float).reshape(n, nx)
    x[:, nq:] = 0.0
    residual = np.abs(system.rhs(x)[:, nq:]).max(axis=1)
    if not np.all(np.isfinite(residual)):
        raise _non_finite_error(system, x, int(np.flatnonzero(~np.isfinite(residual))[0]))
    start = x.copy()  # the guess (default: the design position), kept for the per-row fallbacks
    moving = np.flatnonzero(residual > EQUILIBRIUM_TOL * 9.81)
    if moving.size:
        x[moving, :nq], residual[moving] = batched_newton(system.select(moving), x[moving, :nq])
    failed = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(~(residual <= ACCEPT_TOL) | _outside_map(system, x)):
        from scipy.optimize import root  # (the fallback only: scipy.optimize is slow to import)

        row = system.select([i])
        non_finite: list[Array] = []  # the first state met whose accelerations are not finite

        def accelerations(q: Array, row: BatchedSystem = row, seen: list = non_finite) -> Array:
            state = np.concatenate([q, np.zeros(nq)])[np.newaxis]
            out = row.rhs(state)[0, nq:]
            if not seen and np.isfinite(q).all() and not np.isfinite(out).all():
                seen.append(state[0])
            return out

        def badness(q: Array, row: BatchedSystem = row) -> float:
            """Largest acceleration, infinite outside the force map or where it is not finite."""
            state = np.concatenate([q, np.zeros(nq)])[np.newaxis]
            value = float(np.max(np.abs(accelerations(q))))
            return value if np.isfinite(value) and not _outside_map(row, state)[0] else np.inf

        # First the first coordinate alone (heave carries the weight), then all of them from there: a
        # divergent (saddle) equilibrium is still an equilibrium, but a full solve can slide off it.
        guess = start[i, :nq].copy() if not np.isfinite(x[i]).all() else x[i, :nq].copy()
        with np.errstate(all="ignore"):
            first = root(lambda q0, g=guess: accelerations(np.concatenate([q0, g[1:]]))[:1], guess[:1], method="hybr")
            guess[0] = first.x[0]
            solution = root(accelerations, guess, method="hybr", options={"xtol": 1e-13})
            candidates = [solution.x, guess]
            if badness(solution.x) > ACCEPT_TOL:
                # hybr can stall near the soft (slip, yaw) directions: try it from the original guess (the design
                # position by default) too, and Levenberg-Marquardt from both starts; keep the smallest residual.
                candidates.append(start[i, :nq])
                for origin in (guess, start[i, :nq]):
                    candidates.append(root(accelerations, origin, method="hybr", options={"xtol": 1e-13}).x)
                    candidates.append(
                        root(accelerations, origin, method="lm", options={"xtol": 1e-14, "ftol": 1e-14}).x
                    )
            best = min(candidates, key=badness)
        if badness(best) > ACCEPT_TOL:
            if non_finite:  # (NaN forces on the way: a defect of the model, not a missing equilibrium)
                raise _non_finite_error(system, np.array(non_finite), 0, row_name=i)
            if missing == "nan":
                failed[i] = True
                continue
            raise _no_equilibrium_error(system, i)
        x[i, :nq] = best
    x[failed] = np.nan
    return x
