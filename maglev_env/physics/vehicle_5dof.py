"""The paper's 5-DOF vehicle (heave, slip, roll, pitch, yaw) with four magnets (Fig. 8), batched.

Conventions (the paper's Eqs. (3), (7) and (9) are written in them):

* Guideway axes: x along travel, y to the right, z **down** (aerospace). Vehicle (body) axes coincide with
  them at the design position. Heave z is positive downward (the vertical gaps close), slip y to the
  right, and the ZYX Euler angles are heading psi (yaw, nose right), attack theta (pitch, nose up) and
  roll phi (right side down).
* ``[l]`` (Eq. 3) maps vehicle to guideway axes, ``R_g = [l] R_v``, ``[l] = R_z(psi) R_y(theta) R_x(phi)``.
* Magnets at body positions ``(+-a, +-b, +z_c)``: 1 front-left, 2 front-right, 3 rear-left, 4 rear-right;
  each sits in the bottom corner of its L, the wall outboard of it.
* State ``x = (z, y, phi, theta, psi, w, v, p, q, r)``: the c.g. displacement in guideway axes and the Euler
  angles, then the body-axis velocities (w along body z, v along body y) and body rates (p, q, r). At the
  equilibrium the rates are the time derivatives of the coordinates to first order, so the linearised
  state is ``(q, q_dot)`` as for the 3-DOF vehicle.

Equations (Newton's and Euler's laws in vehicle axes, the paper's Eq. 4 with its typos corrected):

    m (V_dot + Omega x V) = m G + F_m + R e_x       V = (0, v, w): the restraint u_x = 0 along body x
    I Omega_dot + Omega x (I Omega) = M_m           (Eq. 8's Gamma uses omega, not omega_dot)
    G = [l]^T (0, 0, g) = (-g sin theta, g cos theta sin phi, g cos theta cos phi)          (Eq. 7)
    psi_dot = (q sin phi + r cos phi) / cos theta,  theta_dot = q cos phi - r sin phi,
    phi_dot = p + tan theta (q sin phi + r cos phi)           (Eq. 9 with omega in place of omega_dot)
    (y, z)_dot = rows 2-3 of [l] V

Departures from the printed text: Eq. (3)'s entry (3, 2) is printed cos(theta) cos(phi) and is
cos(theta) sin(phi); Eqs. (4), (8) and (9) print omega_dot (and U_ddot) where the rates themselves belong;
Eq. (4)'s ``M (U_dot x Omega_dot)`` is the transport term ``-m Omega x V``. The body-x force equation is
dropped: the restraint reaction R along body x keeps v_x = 0 (the paper: "u_x is restricted and can be
assumed to be zero"), so drag acts as a follower force on the slip and heave equations (K_y,psi = -sum F_D).

Each magnet's gaps come from its transformed position, ``h_i = z0 - dz_i``, ``g_i = y0 +- dy_i`` (+ for
the left magnets), with rates from ``[l](V + Omega x r_i)``. Lift acts up (-z), guidance away from the
magnet's wall, drag along -x, all in guideway axes; they are transformed to vehicle axes and their moments
taken about the c.g. Damping is per coordinate, ``c_i = 2 zeta sqrt(|K_ii| M_ii)`` (Eq. 6's matrices
are not given).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from maglev_env.forces.base import Array, ForceConditions, ForceModel, MagnetForces
from maglev_env.forces.registry import resolve_force_model
from maglev_env.params import Vehicle5DOFParams
from maglev_env.physics.common import (
    RigidVehicle,
    as_params_tuple,
    check_design_gaps,
    column,
    equilibrium_mass,
    force_conditions,
    offset_gaps,
    structural_damping,
)
from maglev_env.state import DOF_5DOF

DEFAULT_PRESET_5DOF = "cai1995_5dof"
MAGNET_SIGNS = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, -1.0], [-1.0, 1.0]])
"""(x, y) signs of the magnets: front-left, front-right, rear-left, rear-right."""
WALL_SIDE = -MAGNET_SIGNS[:, 1]
"""+1 for the left magnets (their gap opens as the vehicle moves right, +y), -1 for the right ones."""


@dataclass(frozen=True, eq=False)
class Vehicle5DOF(RigidVehicle):
    """A batch of N resolved 5-DOF vehicles; arrays ``(N, 1)``, ``inertia`` and ``damping`` ``(N, 3)``/(N, 5)."""

    params: tuple[Vehicle5DOFParams, ...]
    force_model: ForceModel
    conditions: ForceConditions
    mass: Array
    inertia: Array
    magnet_positions: Array
    z0: Array
    y0: Array
    gravity: Array
    damping: Array

    dof_names = DOF_5DOF
    nq = 5
    nx = 10
    nu = 5
    batched_fields = ("mass", "inertia", "magnet_positions", "z0", "y0", "gravity", "damping")
    n_magnets = 4

    def rhs(
        self, x: Array, u: Array | None = None, active: Array | None = None, gap_offsets: Array | None = None
    ) -> Array:
        """State derivative ``(N, 10)``; see :func:`rhs_5dof`."""
        return rhs_5dof(x, u, self, active, gap_offsets)

    def gaps(self, x: Array) -> tuple[Array, Array, Array, Array]:
        """Per-magnet gaps and rates ``(N, 4)``; see :func:`gaps_5dof`."""
        return gaps_5dof(x, self)


def direction_cosines(phi: Array, theta: Array, psi: Array) -> Array:
    """``[l]`` of Eq. (3), vehicle to guideway axes, ``(N, 3, 3)`` for angles ``(N,)`` (ZYX Euler)."""
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    sp, cp = np.sin(psi), np.cos(psi)
    l_mat = np.empty((*np.shape(phi), 3, 3))
    l_mat[..., 0, 0], l_mat[..., 0, 1], l_mat[..., 0, 2] = ct * cp, -sp * cf + cp * st * sf, sp * sf + cp * st * cf
    l_mat[..., 1, 0], l_mat[..., 1, 1], l_mat[..., 1, 2] = ct * sp, cp * cf + sp * st * sf, -cp * sf + sp * st * cf
    l_mat[..., 2, 0], l_mat[..., 2, 1], l_mat[..., 2, 2] = -st, ct * sf, ct * cf
    return l_mat


def cross(a: Array, b: Array) -> Array:
    """``a x b`` over the last axis (length 3), broadcasting; ``numpy.cross`` without its per-call overhead."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0], out[..., 1], out[..., 2] = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    return out


def euler_rates(phi: Array, theta: Array, p: Array, q: Array, r: Array) -> tuple[Array, Array, Array]:
    """(phi_dot, theta_dot, psi_dot) from the body rates (Eq. 9, corrected)."""
    turn = q * np.sin(phi) + r * np.cos(phi)
    return p + np.tan(theta) * turn, q * np.cos(phi) - r * np.sin(phi), turn / np.cos(theta)


class Kinematics(NamedTuple):
    """Everything the loads need from the state, computed once per ``rhs``."""

    l_mat: Array
    """``[l]`` (N, 3, 3)."""
    displacement: Array
    """Magnet displacements in guideway axes (N, 4, 3)."""
    velocity: Array
    """Magnet velocities in guideway axes (N, 4, 3)."""


def kinematics_5dof(x: Array, vehicle: Vehicle5DOF) -> Kinematics:
    """``[l]``, magnet displacements and velocities (guideway axes) at state ``x``."""
    n = len(x)
    l_mat = direction_cosines(x[:, 2], x[:, 3], x[:, 4])
    r_body = vehicle.magnet_positions  # (N, 4, 3)
    translation = np.zeros((n, 1, 3))  # (x, y, z) of the c.g.
    translation[:, 0, 1], translation[:, 0, 2] = x[:, 1], x[:, 0]
    displacement = np.einsum("nij,nmj->nmi", l_mat, r_body) - r_body + translation
    body_velocity = np.zeros((n, 1, 3))
    body_velocity[:, 0, 1], body_velocity[:, 0, 2] = x[:, 6], x[:, 5]
    point_velocity = body_velocity + cross(x[:, np.newaxis, 7:10], r_body)
    velocity = np.einsum("nij,nmj->nmi", l_mat, point_velocity)
    return Kinematics(l_mat, displacement, velocity)


def gaps_5dof(
    x: Array, vehicle: Vehicle5DOF, kinematics: Kinematics | None = None
) -> tuple[Array, Array, Array, Array]:
    """Local gaps and gap rates ``(N, 4)`` of the four magnets (``kinematics``: reuse those of ``x``)."""
    _, displacement, velocity = kinematics if kinematics is not None else kinematics_5dof(x, vehicle)
    h = vehicle.z0 - displacement[:, :, 2]
    g = vehicle.y0 + WALL_SIDE * displacement[:, :, 1]
    return h, g, -velocity[:, :, 2], WALL_SIDE * velocity[:, :, 1]


def magnet_forces_5dof(
    x: Array, vehicle: Vehicle5DOF, gap_offsets: Array | None = None, kinematics: Kinematics | None = None
) -> MagnetForces:
    """Per-magnet forces ``(N, 4)`` at state ``x``; ``gap_offsets`` ``(N, 4, 4)`` as in ``magnet_forces_3dof``."""
    h, g, h_rate, g_rate = offset_gaps(gaps_5dof(x, vehicle, kinematics), gap_offsets)
    return vehicle.force_model.forces(h, g, h_rate, g_rate, vehicle.conditions)


def body_loads_5dof(
    x: Array,
    vehicle: Vehicle5DOF,
    active: Array | None = None,
    gap_offsets: Array | None = None,
    kinematics: Kinematics | None = None,
) -> tuple[Array, Array]:
    """Magnetic (plus optional actuator, ``(N, 2, 4)`` lift and guidance) force and moment about the c.g.
    in vehicle axes, each ``(N, 3)``."""
    kinematics = kinematics if kinematics is not None else kinematics_5dof(x, vehicle)
    f = magnet_forces_5dof(x, vehicle, gap_offsets, kinematics)
    lift, guidance = (f.lift, f.guidance) if active is None else (f.lift + active[:, 0], f.guidance + active[:, 1])
    force_guideway = np.empty((*lift.shape, 3))  # (N, 4, 3)
    force_guideway[..., 0], force_guideway[..., 1], force_guideway[..., 2] = -f.drag, WALL_SIDE * guidance, -lift
    force_body = np.einsum("nji,nmj->nmi", kinematics.l_mat, force_guideway)  # [l]^T F
    moment = cross(vehicle.magnet_positions, force_body).sum(axis=1)
    return force_body.sum(axis=1), moment


def rhs_5dof(
    x: Array, u: Array | None, vehicle: Vehicle5DOF, active: Array | None = None, gap_offsets: Array | None = None
) -> Array:
    """``x_dot = f(x, u)`` for state ``(N, 10)`` and control ``u (N, 5)``: body-axis forces along z and y
    (N) and moments about x, y, z (N m), in the order of the coordinates (heave, slip, roll, pitch, yaw).

    ``active`` ``(N, 2, 4)``: optional actuator lift and guidance forces per magnet (see ``rhs_3dof``);
    ``gap_offsets`` ``(N, 4, 4)``: optional guideway irregularity (see ``magnet_forces_5dof``)."""
    phi, theta = x[:, 2], x[:, 3]
    w, v, omega = x[:, 5], x[:, 6], x[:, 7:10]
    p = omega[:, 0]
    kinematics = kinematics_5dof(x, vehicle)
    l_mat = kinematics.l_mat
    force, moment = body_loads_5dof(x, vehicle, active, gap_offsets, kinematics)
    m, g = vehicle.mass[:, 0], vehicle.gravity[:, 0]
    c = vehicle.damping
    u = np.zeros((len(x), 5)) if u is None else u
    w_dot = g * l_mat[:, 2, 2] + (force[:, 2] - c[:, 0] * w + u[:, 0]) / m - p * v
    v_dot = g * l_mat[:, 2, 1] + (force[:, 1] - c[:, 1] * v + u[:, 1]) / m + p * w
    inertia = vehicle.inertia
    gyroscopic = cross(omega, inertia * omega)
    omega_dot = (moment - gyroscopic - c[:, 2:5] * omega + u[:, 2:5]) / inertia
    z_dot = l_mat[:, 2, 1] * v + l_mat[:, 2, 2] * w
    y_dot = l_mat[:, 1, 1] * v + l_mat[:, 1, 2] * w
    phi_dot, theta_dot, psi_dot = euler_rates(phi, theta, omega[:, 0], omega[:, 1], omega[:, 2])
    return np.column_stack([z_dot, y_dot, phi_dot, theta_dot, psi_dot, w_dot, v_dot, omega_dot])


def build_vehicle_5dof(
    params: Vehicle5DOFParams | Sequence[Vehicle5DOFParams] | None = None,
    force_model: str | Path | ForceModel = DEFAULT_PRESET_5DOF,
) -> Vehicle5DOF:
    """Resolve a batch of parameter sets into a :class:`Vehicle5DOF` (mass, inertias, damping).

    :param params: one parameter set or a sequence; default: the paper's z0 = y0 = 10 mm, z_c = 3.175 mm.
    :param force_model: a force model, a preset name or a preset JSON path.

    The mass is 4 F_L(z0, y0) / g unless given. Drag below the c.g. (z_c > 0) pitches the vehicle, so the
    equilibrium is found by root finding (:func:`maglev_env.diagnostics.find_equilibrium`).
    """
    rows = as_params_tuple(params if params is not None else Vehicle5DOFParams(), Vehicle5DOFParams)
    model = resolve_force_model(force_model)
    z0, y0 = column(rows, "z0"), column(rows, "y0")
    check_design_gaps(model, z0, y0, ("z0", "y0"))
    conditions = force_conditions(model, rows, z0, y0)
    mass = equilibrium_mass(model, rows, z0, y0, conditions, n_magnets=4)
    arms = np.array([[p.fore_aft_arm, p.magnet_half_span, p.zc] for p in rows])  # (N, 3)
    positions = np.stack(
        [arms[:, 0:1] * MAGNET_SIGNS[:, 0], arms[:, 1:2] * MAGNET_SIGNS[:, 1], np.repeat(arms[:, 2:3], 4, axis=1)],
        axis=-1,
    )
    vehicle = Vehicle5DOF(
        params=rows,
        force_model=model,
        conditions=conditions,
        mass=mass,
        inertia=mass * np.array([p.inertia_per_mass for p in rows]),
        magnet_positions=positions,
        z0=z0,
        y0=y0,
        gravity=column(rows, "gravity"),
        damping=np.zeros((len(rows), 5)),
    )
    return dataclasses.replace(vehicle, damping=structural_damping(vehicle, column(rows, "zeta")))
