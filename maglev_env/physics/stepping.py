"""The agent step, compiled: substeps x (actuator lag, guideway profile, RK4, gap events) for every row.

One call advances N rows by one agent period without returning to Python between substeps: the per-row
equations of motion (:func:`maglev_env.physics.vehicle_3dof.rhs_row`, :func:`~maglev_env.physics.vehicle_5dof.rhs_row`)
are the same compiled functions the vehicles' ``rhs`` runs, the lag is :func:`~maglev_env.physics.actuators.lag_step`
and the profile :func:`~maglev_env.physics.guideway.irregularity_row`. Rows are independent: above
:data:`PARALLEL_ROWS` they run on all cores (numba ``prange``), with the same numbers as one core.
"""

from __future__ import annotations

import contextlib
import threading
from typing import NamedTuple

import numba
import numpy as np

from maglev_env._jit import kernel, parallel_kernel, row_kernel
from maglev_env.forces.base import Array
from maglev_env.physics import vehicle_3dof, vehicle_5dof
from maglev_env.physics.actuators import lag_coefficients, lag_step
from maglev_env.physics.common import KernelVehicle, gap_event, vehicle_scratch
from maglev_env.physics.guideway import WAVENUMBERS, irregularity_row

THREE_DOF, FIVE_DOF = 3, 5
"""Vehicle kinds (``kernel_kind`` of the vehicle classes)."""
PARALLEL_ROWS = 2
"""Batches of at least this many rows step on all cores (measured on 2 cores: 1.4x at 4 rows, 1.7x at 16;
a row's agent step is ~40 us, far above the threads' start-up)."""
PARALLEL_LOCK = threading.Lock()
"""One parallel kernel at a time per process: numba's fork-safe workqueue layer (see :mod:`maglev_env._jit`)
aborts on concurrent parallel calls from two threads."""
PARALLEL_RHS_ROWS = 2048
"""Batches of at least this many rows evaluate one ``rhs`` on all cores (a row's rhs is ~40x cheaper than
its agent step, so the threads' start-up needs more rows to pay)."""
NON_FINITE = 3
"""Failure code of a row whose state stopped being finite (``maglev_env.envs.core.FAILURES``)."""


@row_kernel
def rhs_row(
    kind: int,
    x: Array,
    u: Array,
    active: Array,
    offsets: Array,
    vehicle: tuple,
    k: int,
    model: tuple,
    cond: Array,
    scratch: tuple,
    out: Array,
) -> None:
    """The vehicle's equations of motion for one row (``kind``: :data:`THREE_DOF` or :data:`FIVE_DOF`)."""
    if kind == THREE_DOF:
        vehicle_3dof.rhs_row(x, u, active, offsets, vehicle, k, model, cond, scratch, out)
    else:
        vehicle_5dof.rhs_row(x, u, active, offsets, vehicle, k, model, cond, scratch, out)


@row_kernel
def event_row(kind: int, x: Array, vehicle: tuple, k: int, limits: Array, scratch: tuple) -> int:
    """:func:`~maglev_env.physics.common.gap_event` of one state."""
    if kind == THREE_DOF:
        vehicle_3dof.state_gaps_row(x, vehicle, k, scratch)
    else:
        vehicle_5dof.state_gaps_row(x, vehicle, k, scratch)
    gaps = scratch[3]
    return gap_event(gaps[0], gaps[1], limits)


@row_kernel
def rk4_row(
    kind: int,
    x: Array,
    u: Array,
    active: Array,
    offsets: Array,
    vehicle: tuple,
    k: int,
    model: tuple,
    cond: Array,
    dt: float,
    scratch: tuple,
    stages: Array,
    out: Array,
) -> None:
    """One classical RK4 step of one row with the inputs held (the paper's integrator, as
    :func:`~maglev_env.physics.integrators.rk4_step`); ``stages (5, nx)``: work space."""
    k1, k2, k3, k4, point = stages[0], stages[1], stages[2], stages[3], stages[4]
    nx = x.size
    rhs_row(kind, x, u, active, offsets, vehicle, k, model, cond, scratch, k1)
    for i in range(nx):
        point[i] = x[i] + 0.5 * dt * k1[i]
    rhs_row(kind, point, u, active, offsets, vehicle, k, model, cond, scratch, k2)
    for i in range(nx):
        point[i] = x[i] + 0.5 * dt * k2[i]
    rhs_row(kind, point, u, active, offsets, vehicle, k, model, cond, scratch, k3)
    for i in range(nx):
        point[i] = x[i] + dt * k3[i]
    rhs_row(kind, point, u, active, offsets, vehicle, k, model, cond, scratch, k4)
    for i in range(nx):
        out[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@row_kernel
def all_finite(x: Array) -> bool:
    """Whether every entry of ``x`` is finite (without numpy's temporary array)."""
    for value in x:  # noqa: SIM110 (numba compiles no generator expressions)
        if not np.isfinite(value):
            return False
    return True


class Disturbance(NamedTuple):
    """The guideway profile each row passes over (:mod:`maglev_env.physics.guideway`)."""

    phases: Array
    """``(N, 2, 2, K)``."""
    amplitudes: Array
    """``(K,)`` m; all zero (or ``K = 0``) for a flat guideway."""
    speed: Array
    """``(N, 1)`` m/s."""
    magnet_x: Array
    """``(N, n_magnets)`` longitudinal magnet positions (m)."""
    magnet_side: Array
    """``(n_magnets,)`` 0 left, 1 right."""


def check_disturbance(disturbance: Disturbance, n: int, n_magnets: int) -> None:
    """``ValueError`` unless the profile's arrays fit a batch of ``n`` rows (the kernel reads row n of each)."""
    phases, amplitudes, speed, magnet_x, magnet_side = disturbance
    k = amplitudes.shape[0]
    expected = {
        "phases": (phases.shape, (n, 2, 2, k)),
        "speed": (speed.shape, (n, 1)),
        "magnet_x": (magnet_x.shape, (n, n_magnets)),
        "magnet_side": (magnet_side.shape, (n_magnets,)),
    }
    for name, (got, shape) in expected.items():
        if got != shape:
            raise ValueError(f"disturbance.{name} must have shape {shape}, got {got}")
    if k not in (0, WAVENUMBERS.size):
        raise ValueError(f"the guideway profile has {WAVENUMBERS.size} components, got {k} amplitudes")
    if magnet_side.dtype != np.int64 or not set(magnet_side.tolist()) <= {0, 1}:
        raise ValueError(f"disturbance.magnet_side must be int64 0 (left) or 1 (right), got {magnet_side!r}")


@row_kernel
def step_row(
    kind: int,
    n: int,
    per_magnet: bool,
    x: Array,
    force: Array,
    command: Array,
    dt: float,
    substeps: int,
    decay: float,
    ratio: float,
    time: Array,
    disturbance: tuple,
    vehicle: tuple,
    model: tuple,
    cond: Array,
    limits: Array,
    failure: Array,
    done: Array,
    scratch: tuple,
    work: tuple,
) -> None:
    """One agent step of row ``n``, in place (``x``, ``force``, ``failure``, ``done``): ``substeps`` RK4 steps
    with the actuators following ``command`` through their lag and the force held at each step's mean; a
    row stops at the step whose state is not finite (state kept, code :data:`NON_FINITE`) or closes or
    leaves a gap (state taken, code 1 or 2)."""
    mean, end, zero_u, zero_active, offsets, stages, x_next = work
    phases, amplitudes, speed, magnet_x, magnet_side = disturbance
    disturbed = False
    for amplitude in amplitudes:
        disturbed = disturbed or amplitude > 0.0
    row_x, row_force = x[n], force[n]
    for step in range(substeps):
        lag_step(row_force, command[n], decay, ratio, mean, end)
        if disturbed:
            midpoint = time[n] + (step + 0.5) * dt  # the profile held at the substep's midpoint
            irregularity_row(phases[n], amplitudes, speed[n, 0], midpoint, magnet_x[n], magnet_side, offsets)
        u, active = (zero_u, mean) if per_magnet else (mean, zero_active)
        rk4_row(kind, row_x, u, active, offsets, vehicle, n, model, cond, dt, scratch, stages, x_next)
        for i in range(row_force.size):
            row_force[i] = end[i]
        if not all_finite(x_next):
            failure[n] = NON_FINITE
            return
        for i in range(row_x.size):
            row_x[i] = x_next[i]
        done[n] += 1
        code = event_row(kind, row_x, vehicle, n, limits, scratch)
        if code > 0:
            failure[n] = code
            return


@kernel
def step_work(nx: int, nq: int, nu: int, n_magnets: int) -> tuple:
    """Work space of :func:`step_row`: lag mean and end, zero inputs, offsets, RK4 stages, next state."""
    return (
        np.empty(nu),
        np.empty(nu),
        np.zeros(nq),
        np.zeros(2 * n_magnets),
        np.zeros((4, n_magnets)),
        np.empty((5, nx)),
        np.empty(nx),
    )


@kernel
def _step_serial(
    kind,
    nq,
    per_magnet,
    x,
    force,
    command,
    dt,
    substeps,
    decay,
    ratio,
    time,
    disturbance,
    vehicle,
    model,
    cond,
    limits,
    failure,
    done,
):
    n_magnets = vehicle[5].shape[1]
    scratch = vehicle_scratch(n_magnets)
    work = step_work(x.shape[1], nq, force.shape[1], n_magnets)
    for n in range(x.shape[0]):
        step_row(
            kind,
            n,
            per_magnet,
            x,
            force,
            command,
            dt,
            substeps,
            decay,
            ratio,
            time,
            disturbance,
            vehicle,
            model,
            cond,
            limits,
            failure,
            done,
            scratch,
            work,
        )


@parallel_kernel
def _step_parallel(
    kind,
    nq,
    per_magnet,
    x,
    force,
    command,
    dt,
    substeps,
    decay,
    ratio,
    time,
    disturbance,
    vehicle,
    model,
    cond,
    limits,
    failure,
    done,
):
    # numba's parallel loops take arrays, not tuples of them: unpack here, repack per row.
    phases, amplitudes, speed, magnet_x, magnet_side = disturbance
    mass, inertia, damping, gravity, design_gaps, positions = vehicle
    (breaks_h, inv_h, uniform_h, breaks_g, inv_g, uniform_g, coefficients), switches, constants = model
    n_magnets = positions.shape[1]
    for n in numba.prange(x.shape[0]):
        step_row(
            kind,
            np.int64(n),  # see _rhs_parallel
            per_magnet,
            x,
            force,
            command,
            dt,
            substeps,
            decay,
            ratio,
            time,
            Disturbance(phases, amplitudes, speed, magnet_x, magnet_side),
            KernelVehicle(mass, inertia, damping, gravity, design_gaps, positions),
            ((breaks_h, inv_h, uniform_h, breaks_g, inv_g, uniform_g, coefficients), switches, constants),
            cond,
            limits,
            failure,
            done,
            vehicle_scratch(n_magnets),
            step_work(x.shape[1], nq, force.shape[1], n_magnets),
        )


@row_kernel
def batch_row(
    kind: int,
    n: int,
    x: Array,
    u: Array,
    active: Array,
    offsets: Array,
    vehicle: tuple,
    model: tuple,
    cond: Array,
    scratch: tuple,
    out: Array,
) -> None:
    """Row ``n`` of a batched rhs (inputs and vehicle: one row for all or one per state)."""
    rhs_row(
        kind,
        x[n],
        u[min(n, u.shape[0] - 1)],
        active[min(n, active.shape[0] - 1)],
        offsets[min(n, offsets.shape[0] - 1)],
        vehicle,
        min(n, vehicle[0].shape[0] - 1),
        model,
        cond,
        scratch,
        out[n],
    )


@kernel
def _rhs_serial(kind, x, u, active, offsets, vehicle, model, cond, out):
    scratch = vehicle_scratch(vehicle[5].shape[1])
    for n in range(x.shape[0]):
        batch_row(kind, n, x, u, active, offsets, vehicle, model, cond, scratch, out)


@parallel_kernel
def _rhs_parallel(kind, x, u, active, offsets, vehicle, model, cond, out):
    mass, inertia, damping, gravity, design_gaps, positions = vehicle  # see _step_parallel
    (breaks_h, inv_h, uniform_h, breaks_g, inv_g, uniform_g, coefficients), switches, constants = model
    for n in numba.prange(x.shape[0]):
        batch_row(
            kind,
            np.int64(n),  # a parallel loop's index is unsigned: min(n, rows - 1) would promote it to a float
            x,
            u,
            active,
            offsets,
            KernelVehicle(mass, inertia, damping, gravity, design_gaps, positions),
            ((breaks_h, inv_h, uniform_h, breaks_g, inv_g, uniform_g, coefficients), switches, constants),
            cond,
            vehicle_scratch(positions.shape[1]),
            out,
        )


def vehicle_rhs(vehicle, x: Array, u: Array, active: Array, offsets: Array) -> Array:
    """The compiled equations of motion of every row (``vehicle.compiled``): ``x (N, nx)`` and the kernels'
    rows of generalised inputs ``u``, actuator forces ``active (., 2 n_magnets)`` and guideway offsets
    ``offsets (., 4, n_magnets)`` (one row or N). On all cores from :data:`PARALLEL_RHS_ROWS` rows (stability
    maps and linearisations evaluate 10^5 rows at once)."""
    out = np.empty_like(x)
    run = _rhs_parallel if len(x) >= PARALLEL_RHS_ROWS else _rhs_serial
    with PARALLEL_LOCK if run is _rhs_parallel else contextlib.nullcontext():
        run(
            vehicle.kernel_kind,
            x,
            u,
            active,
            offsets,
            vehicle.kernel_vehicle,
            vehicle.kernel_model(),
            vehicle.kernel_conditions,
            out,
        )
    return out


def agent_step(
    vehicle,
    x: Array,
    force: Array,
    command: Array,
    dt: float,
    substeps: int,
    lag: float,
    per_magnet: bool,
    time: Array,
    disturbance: Disturbance,
) -> tuple[Array, Array, Array, Array]:
    """Advance every row of a compiled vehicle batch (``vehicle.compiled``) by ``substeps`` RK4 steps of
    ``dt``: ``x (N, nx)``, actuator forces ``force (N, nu)`` following ``command (N, nu)`` with time constant
    ``lag`` (per-magnet actuators if ``per_magnet``, else generalised forces), ``time (N,)`` s.

    Returns new arrays: state, actuator forces, failure code (0, 1 contact, 2 left the map, 3 non-finite)
    and the substeps each row completed. Every array has one row per vehicle row (``ValueError``
    otherwise: the kernel reads row n of each)."""
    n = vehicle.n_batch
    nu = 2 * vehicle.n_magnets if per_magnet else vehicle.nq
    x = np.array(x, dtype=float, order="C")
    force = np.array(force, dtype=float, order="C")
    command = np.ascontiguousarray(command, dtype=float)
    time = np.ascontiguousarray(time, dtype=float)
    check_disturbance(disturbance, n, vehicle.n_magnets)
    for name, array, shape in (("x", x, (n, vehicle.nx)), ("force", force, (n, nu)), ("command", command, (n, nu))):
        if array.shape != shape:
            raise ValueError(f"{name} must have shape {shape} for this batch, got {array.shape}")
    if time.shape != (n,):
        raise ValueError(f"time must have shape ({n},), got {time.shape}")
    failure, done = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    decay, ratio = lag_coefficients(dt, lag)
    run = _step_parallel if n >= PARALLEL_ROWS else _step_serial
    with PARALLEL_LOCK if run is _step_parallel else contextlib.nullcontext():
        run(
            vehicle.kernel_kind,
            vehicle.nq,
            per_magnet,
            x,
            force,
            command,
            dt,
            int(substeps),
            decay,
            ratio,
            time,
            disturbance,
            vehicle.kernel_vehicle,
            vehicle.kernel_model(),
            vehicle.kernel_conditions,
            vehicle.gap_limits,
            failure,
            done,
        )
    return x, force, failure, done
