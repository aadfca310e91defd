"""3-DOF vehicle: kinematics, generalised forces, stiffness and damping against independent derivations."""

from __future__ import annotations

import numpy as np
import pytest

from maglev_env.diagnostics import analyse, find_equilibrium, linearize, stiffness_matrix
from maglev_env.forces import EDSForceModel, MotionTerms
from maglev_env.params import Vehicle3DOFParams
from maglev_env.physics import build_vehicle_3dof, gaps_3dof, generalized_forces_3dof, magnet_forces_3dof
from maglev_env.units import MM

RNG = np.random.default_rng(3)


def random_states(n: int, scale: float = 1.0) -> np.ndarray:
    x = np.zeros((n, 6))
    x[:, 0:2] = RNG.uniform(-3, 3, (n, 2)) * MM * scale
    x[:, 2] = RNG.uniform(-2, 2, n) * np.pi / 180 * scale
    x[:, 3:] = RNG.uniform(-0.05, 0.05, (n, 3)) * scale
    return x


def magnet_positions(x: np.ndarray, a: float, b: float) -> np.ndarray:
    """Guideway (y, z) of the magnets by an explicit rotation matrix: (N, 2 magnets, 2)."""
    out = []
    for z, y, phi in x[:, :3]:
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        out.append([np.array([y, z]) + rot @ np.array([-b, -a]), np.array([y, z]) + rot @ np.array([b, -a])])
    return np.array(out)


def test_gaps_follow_the_rotated_magnet_positions(dipole_full):
    p = Vehicle3DOFParams(h0=20 * MM, g0=12.7 * MM)
    vehicle = build_vehicle_3dof(p, dipole_full)
    x = random_states(20, scale=3.0)
    h, g, h_rate, g_rate = gaps_3dof(x, vehicle)
    a, b = p.magnet_depth, p.magnet_half_span
    pos = magnet_positions(x, a, b)
    # Floor at z = -a - h0, left wall at y = -b - g0, right wall at y = b + g0.
    assert h[:, 0] == pytest.approx(pos[:, 0, 1] + a + p.h0, abs=1e-15)
    assert h[:, 1] == pytest.approx(pos[:, 1, 1] + a + p.h0, abs=1e-15)
    assert g[:, 0] == pytest.approx(pos[:, 0, 0] + b + p.g0, abs=1e-15)
    assert g[:, 1] == pytest.approx(b + p.g0 - pos[:, 1, 0], abs=1e-15)
    # Gap rates are the time derivatives along x_dot.
    dt = 1e-7
    x_next = x.copy()
    x_next[:, :3] += dt * x[:, 3:]
    x_prev = x.copy()
    x_prev[:, :3] -= dt * x[:, 3:]
    hp, gp, _, _ = gaps_3dof(x_next, vehicle)
    hm, gm, _, _ = gaps_3dof(x_prev, vehicle)
    assert h_rate == pytest.approx((hp - hm) / (2 * dt), rel=1e-6, abs=1e-12)
    assert g_rate == pytest.approx((gp - gm) / (2 * dt), rel=1e-6, abs=1e-12)


def test_generalised_forces_are_virtual_work(dipole_full):
    p = Vehicle3DOFParams()
    vehicle = build_vehicle_3dof(p, dipole_full)
    x = random_states(10, scale=2.0)
    forces = magnet_forces_3dof(x, vehicle)
    q = generalized_forces_3dof(x, forces, vehicle)
    # Q_j = sum_i F_i . d r_i / d q_j, by finite differences of the explicit positions.
    eps = 1e-7
    fy = np.stack([forces.guidance[:, 0], -forces.guidance[:, 1]], axis=1)
    fz = forces.lift
    for j in range(3):
        xp, xm = x.copy(), x.copy()
        xp[:, j] += eps
        xm[:, j] -= eps
        dr = (
            magnet_positions(xp, p.magnet_depth, p.magnet_half_span)
            - magnet_positions(xm, p.magnet_depth, p.magnet_half_span)
        ) / (2 * eps)
        expected = (fy * dr[:, :, 0] + fz * dr[:, :, 1]).sum(axis=1)
        assert q[:, j] == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_mass_from_equilibrium_puts_it_at_the_design_gaps(dipole_full):
    vehicle = build_vehicle_3dof(Vehicle3DOFParams(h0=25 * MM), dipole_full)
    rest = magnet_forces_3dof(np.zeros((1, 6)), vehicle)
    assert vehicle.mass[0, 0] * 9.80665 == pytest.approx(rest.lift.sum(), rel=1e-14)
    assert np.abs(vehicle.rhs(np.zeros((1, 6)))).max() < 1e-12
    assert find_equilibrium(vehicle) == pytest.approx(np.zeros((1, 6)), abs=1e-15)


def test_given_mass_finds_the_heave_equilibrium(dipole_conservative):
    free = build_vehicle_3dof(Vehicle3DOFParams(h0=20 * MM), dipole_conservative)
    heavier = build_vehicle_3dof(Vehicle3DOFParams(h0=20 * MM, mass=1.5 * free.mass[0, 0]), dipole_conservative)
    x_eq = find_equilibrium(heavier)
    assert x_eq[0, 0] < 0  # sinks
    assert x_eq[0, 1:] == pytest.approx(np.zeros(5), abs=1e-12)
    lift = magnet_forces_3dof(x_eq, heavier).lift.sum()
    assert lift == pytest.approx(heavier.mass[0, 0] * 9.80665, rel=1e-10)


def test_stiffness_matches_the_closed_form_linearisation(dipole_full):
    """K from the nonlinear model equals the first-order K built from per-magnet force derivatives."""
    no_lag = EDSForceModel(
        "k",
        dipole_full.static_map,
        terms=MotionTerms(edge_fraction=0.02, edge_gap=25 * MM, edge_length=4 * MM, circulation=1.0),
    )
    p = Vehicle3DOFParams(h0=18 * MM, g0=15 * MM)
    vehicle = build_vehicle_3dof(p, no_lag)
    k = stiffness_matrix(vehicle)[0]
    h0, g0 = np.full((1, 1), p.h0), np.full((1, 1), p.g0)
    _, _, l_h, l_g, g_h, g_g = (v[0, 0] for v in no_lag.quasi_static(h0, g0, vehicle.conditions))
    a, b = p.magnet_depth, p.magnet_half_span
    # Physics note 3's K plus the geometric stiffness of the forces at rest: under a roll phi the arms of
    # the lift F_L (at depth a below the c.g.) and of the guidance F_G (at lateral arm b) rotate, adding
    # phi (2 a F_L + 2 b F_G) to the roll moment, i.e. -(2 a F_L + 2 b F_G) to K_phiphi (destabilising).
    f_l = vehicle.mass[0, 0] * 9.80665 / 2
    f_g = no_lag.quasi_static(h0, g0, vehicle.conditions)[1][0, 0]
    expected = np.array(
        [
            [-2 * l_h, 0.0, 0.0],
            [0.0, -2 * g_g, -2 * a * g_g + 2 * b * g_h],
            [
                0.0,
                -2 * a * g_g + 2 * b * l_g,
                -2 * b**2 * l_h - 2 * a**2 * g_g + 2 * a * b * (l_g + g_h) - 2 * a * f_l - 2 * b * f_g,
            ],
        ]
    )
    assert k == pytest.approx(expected, rel=1e-6, abs=1e-6 * np.abs(expected).max())


def test_heave_decouples_at_the_symmetric_equilibrium(dipole_full):
    vehicle = build_vehicle_3dof(Vehicle3DOFParams(h0=25 * MM, zeta=0.02), dipole_full)
    a, _ = linearize(vehicle)
    heave, lateral = [0, 3], [1, 2, 4, 5]
    scale = np.abs(a[0]).max()
    assert np.abs(a[0][np.ix_(heave, lateral)]).max() < 1e-7 * scale
    assert np.abs(a[0][np.ix_(lateral, heave)]).max() < 1e-7 * scale


def test_heave_frequency_and_damping_ratio_are_exact(dipole_conservative):
    zeta = 0.05
    p = Vehicle3DOFParams(h0=12 * MM, zeta=zeta)
    vehicle = build_vehicle_3dof(p, dipole_conservative)
    st = dipole_conservative.static_map.evaluate(np.array([p.h0]), np.array([p.g0]))
    k = -2 * st.lift_dh[0] * vehicle.conditions.speed_factor[0, 0]
    wn = np.sqrt(k / vehicle.mass[0, 0])
    heave = [m for m in analyse(vehicle)[0].modes if m.dominant == ["heave"]]
    assert len(heave) == 1
    assert heave[0].frequency_hz == pytest.approx(wn / (2 * np.pi), rel=1e-6)
    assert heave[0].damping_ratio == pytest.approx(zeta, rel=1e-6)


def test_batched_rhs_equals_looped_single_rows(dipole_full):
    params = [
        Vehicle3DOFParams(h0=h * MM, g0=g * MM, zeta=z, speed=v)
        for h, g, z, v in [(7, 25, 0.0, 36), (10, 12.7, 0.01, 20), (25, 12.7, 0.05, 36), (30, 20, 0.1, 50)]
    ]
    batch = build_vehicle_3dof(params, dipole_full)
    x = random_states(len(params))
    u = RNG.normal(size=(len(params), 3))
    together = batch.rhs(x, u)
    for i, p in enumerate(params):
        single = build_vehicle_3dof(p, dipole_full)
        np.testing.assert_allclose(single.rhs(x[i : i + 1], u[i : i + 1])[0], together[i], rtol=1e-14, atol=0)
        np.testing.assert_allclose(single.damping[0], batch.damping[i], rtol=1e-12)


def test_a_raised_floor_acts_like_the_vehicle_sinking(dipole_full):
    """Gap offsets (guideway irregularity) close the gaps: a floor raised by d under both magnets gives the
    forces of the vehicle lowered by d, a wall pushed in by d those of the vehicle slid toward it."""
    from maglev_env.physics.vehicle_3dof import magnet_forces_3dof

    vehicle = build_vehicle_3dof(Vehicle3DOFParams(h0=20 * MM), dipole_full)
    d = 0.7 * MM
    offsets = np.zeros((1, 4, 2))
    offsets[0, 0] = d
    lowered = np.zeros((1, 6))
    lowered[0, 0] = -d
    a = magnet_forces_3dof(np.zeros((1, 6)), vehicle, offsets)
    b = magnet_forces_3dof(lowered, vehicle)
    assert a.lift == pytest.approx(b.lift, rel=1e-12) and a.guidance == pytest.approx(b.guidance, rel=1e-12)
    offsets = np.zeros((1, 4, 2))
    offsets[0, 1, 1] = d  # the right wall intrudes by d
    slid = np.zeros((1, 6))
    slid[0, 1] = d  # vehicle slid right by d: g2 closes by d, g1 opens by d
    a = magnet_forces_3dof(np.zeros((1, 6)), vehicle, offsets)
    b = magnet_forces_3dof(slid, vehicle)
    assert a.guidance[0, 1] == pytest.approx(b.guidance[0, 1], rel=1e-12)
