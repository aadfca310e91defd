"""Time integration: the paper's fixed-step fourth-order Runge-Kutta, and scipy's adaptive check."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from maglev_env.forces.base import Array
from maglev_env.physics.base import BatchedSystem
from maglev_env.physics.failures import Failure

Dynamics = Callable[[Array, Array | None], Array]


def rk4_step(f: Dynamics, x: Array, u: Array | None, dt: float) -> Array:
    """One classical RK4 step of ``x_dot = f(x, u)`` with ``u`` held over the step (zero-order hold)."""
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


INTEGRATORS: dict[str, Callable[[Dynamics, Array, Array | None, float], Array]] = {"rk4": rk4_step}


RK4_STEP_LIMIT = 2.5
"""Largest |s| dt accepted for a linear mode s: RK4's stability region reaches |s| dt = 2.78 on the negative
real axis and 2.83 on the imaginary axis, so a mode faster than this makes the stepped motion blow up
whatever the vehicle does (the registered envs resolve the vehicles' fastest modes with |s| dt below 0.25)."""


def rk4_step_problem(eigenvalues: Array, dt: float) -> str | None:
    """Why RK4 cannot follow a linear system of these ``eigenvalues`` at step ``dt`` (its fastest mode past
    :data:`RK4_STEP_LIMIT`), or ``None`` if it can."""
    fastest = float(np.max(np.abs(eigenvalues)))
    if fastest * dt <= RK4_STEP_LIMIT:
        return None
    return (
        f"its fastest mode at the equilibrium has |s| = {fastest:.4g} 1/s, and RK4 is stable only for "
        f"|s| dt <= {RK4_STEP_LIMIT} (dt <= {RK4_STEP_LIMIT / fastest:.3g} s here)"
    )


MAX_STEPS = 10_000_000
"""Longest fixed-step run :func:`simulate` accepts."""
MAX_RECORDED = 200_000_000
"""Most numbers (samples x rows x states) :func:`simulate` records (1.6 GB of float64)."""
EVENTS = tuple(Failure(code).label for code in range(Failure.NON_FINITE))
"""What can end a row's run early: a gap closing (contact) or leaving the force map's range."""


class Trajectory(NamedTuple):
    """Sampled motion: ``t (T,)`` (s) and ``x (T, N, nx)``.

    ``event`` ``(N,)`` indexes :data:`EVENTS`; ``event_time`` ``(N,)`` is when it happened (NaN if never).
    A row that hits an event is frozen at its last valid state from then on.
    """

    t: Array
    x: Array
    event: Array | None = None
    event_time: Array | None = None

    def event_names(self) -> list[str]:
        """Event of each row by name."""
        codes = np.zeros(self.x.shape[1], int) if self.event is None else self.event
        return [EVENTS[int(c)] for c in codes]


def simulate(
    system: BatchedSystem,
    x0: Array,
    t_end: float,
    dt: float = 1.0e-3,
    *,
    u: Array | None = None,
    record_every: int = 1,
    progress: bool = False,
) -> Trajectory:
    """Integrate the batch from ``x0 (N, nx)`` to ``t_end`` with fixed-step RK4.

    :param dt: step (s); must divide ``t_end`` into a whole number of steps (to 1e-9).
    :param u: constant generalised control input ``(N, nu)`` (default none).
    :param record_every: keep every k-th step.
    :param progress: show a tqdm progress bar.
    """
    if not (np.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"t_end must be a positive finite time (s), got {t_end!r}")
    if not (np.isfinite(dt) and 0.0 < dt <= t_end):
        raise ValueError(f"dt must be in (0, t_end], got {dt!r}")
    steps = round(t_end / dt)
    if abs(steps * dt - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"dt = {dt!r} does not divide t_end = {t_end!r} into whole steps")
    if record_every < 1:
        raise ValueError(f"record_every must be a positive integer, got {record_every!r}")
    if steps > MAX_STEPS or (steps // record_every) * system.n_batch * system.nx > MAX_RECORDED:
        raise ValueError(
            f"t_end / dt = {steps} steps (recording {steps // record_every} of them for {system.n_batch} rows) is too "
            f"long; allowed: at most {MAX_STEPS} steps and {MAX_RECORDED} recorded numbers"
        )
    x = np.array(x0, dtype=float).reshape(system.n_batch, system.nx)
    if not np.all(np.isfinite(x)):
        raise ValueError("x0 holds NaN or infinite values")
    check_events = getattr(system, "gap_events", None)
    if check_events is not None and np.any(check_events(x) > 0):
        rows = np.flatnonzero(check_events(x) > 0)
        raise ValueError(f"the initial state of row(s) {rows.tolist()} already closes a gap or leaves the force map")
    event = np.zeros(system.n_batch, dtype=int)
    event_time = np.full(system.n_batch, np.nan)
    times, states = [0.0], [x.copy()]
    iterator = range(1, steps + 1)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="simulate", unit="step", leave=False)
    for k in iterator:
        x_next = rk4_step(system.rhs, x, u, dt)
        if check_events is not None:
            codes = check_events(x_next)
            new = (codes > 0) & (event == 0)
            if new.any():
                event[new] = codes[new]
                event_time[new] = k * dt
            stopped = event > 0
            x_next[stopped] = x[stopped]
        x = x_next
        if k % record_every == 0 or k == steps:
            times.append(k * dt)
            states.append(x.copy())
    return Trajectory(np.array(times), np.stack(states), event, event_time)


def simulate_adaptive(
    system: BatchedSystem, x0: Array, t_eval: Array, *, rtol: float = 1e-10, atol: float = 1e-13
) -> Trajectory:
    """Reference solution with scipy's DOP853 on the flattened batch (for checking RK4)."""
    n, nx = system.n_batch, system.nx
    t_eval = np.asarray(t_eval, dtype=float)

    def flat_rhs(_t: float, y: Array) -> Array:
        return system.rhs(y.reshape(n, nx)).ravel()

    from scipy.integrate import solve_ivp  # (only here: scipy.integrate is slow to import)

    solution = solve_ivp(
        flat_rhs,
        (0.0, float(t_eval[-1])),
        np.asarray(x0, float).ravel(),
        method="DOP853",
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
    )
    if not solution.success:
        raise RuntimeError(f"solve_ivp failed: {solution.message}")
    return Trajectory(solution.t, solution.y.T.reshape(-1, n, nx))
