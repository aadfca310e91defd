"""RK4: fourth-order convergence, agreement with scipy's adaptive integrator, input checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from maglev_env.params import Vehicle3DOFParams
from maglev_env.physics import LinearSystem, build_vehicle_3dof, rk4_step, simulate, simulate_adaptive
from maglev_env.units import MM


def test_rk4_converges_at_fourth_order():
    a = np.array([[0.0, 1.0], [-(40.0**2), -2.0]])
    system = LinearSystem(a)
    x0 = np.array([[1.0, 0.0]])
    exact = expm(a * 0.5) @ x0[0]
    errors = [np.abs(simulate(system, x0, 0.5, dt).x[-1, 0] - exact).max() for dt in (1e-3, 5e-4, 2.5e-4)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert orders == pytest.approx([4.0, 4.0], abs=0.1)


def test_rk4_step_holds_the_input():
    system = LinearSystem(np.zeros((1, 2, 2)), np.array([[[0.0], [1.0]]]))
    x = rk4_step(system.rhs, np.zeros((1, 2)), np.array([[2.0]]), 0.1)
    assert x == pytest.approx(np.array([[0.0, 0.2]]))


def test_vehicle_rk4_agrees_with_scipy(dipole_full):
    vehicle = build_vehicle_3dof(
        [Vehicle3DOFParams(h0=25 * MM, zeta=0.01), Vehicle3DOFParams(h0=7 * MM, g0=25 * MM)], dipole_full
    )
    x0 = np.zeros((2, 6))
    x0[:, 1] = 0.05 * MM
    x0[:, 2] = 0.0005
    fixed = simulate(vehicle, x0, 0.5, 1e-3, record_every=50)
    reference = simulate_adaptive(vehicle, x0, fixed.t)
    scale = np.abs(reference.x).max(axis=0)  # (N, nx): each component against its own size
    # RK4 at 1 kHz on modes up to ~65 rad/s has global error ~ (omega dt)^4 ~ 2e-5; the bicubic force map is
    # only C2, so each knot crossing costs RK4 an order locally. 1e-4 of each component's size is still a
    # thousand times below any error of the dynamics (a wrong sign or factor shows at O(1)).
    assert np.all(np.abs(fixed.x - reference.x).max(axis=0) <= 1e-4 * scale)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"t_end": -1.0}, "t_end must be a positive"),
        ({"t_end": 1.0, "dt": 0.3}, "does not divide"),
        ({"t_end": 1.0, "dt": 0.0}, "dt must be in"),
    ],
)
def test_simulate_rejects_bad_times(kwargs, fragment):
    system = LinearSystem(np.zeros((1, 2, 2)))
    with pytest.raises(ValueError, match=fragment):
        simulate(system, np.zeros((1, 2)), **kwargs)


def test_simulate_rejects_nan_initial_state():
    with pytest.raises(ValueError, match="x0 holds NaN"):
        simulate(LinearSystem(np.zeros((1, 2, 2))), np.array([[np.nan, 0.0]]), 1.0)


def test_the_lag_gives_its_exact_solution_at_the_stage_times():
    from maglev_env.physics.actuators import lag_stage_forces

    f0, cmd, tau, dt = np.array([[0.3, -2.0]]), np.array([[1.0, 0.5]]), 0.005, 0.001
    start, half, end = lag_stage_forces(f0, cmd, dt, tau)
    for got, s in ((start, 0.0), (half, 0.5 * dt), (end, dt)):
        np.testing.assert_allclose(got, cmd + (f0 - cmd) * np.exp(-s / tau), rtol=1e-15)
    # An ideal actuator (no lag) is at its command from the start of the step.
    for got in lag_stage_forces(f0, cmd, dt, 0.0):
        np.testing.assert_array_equal(got, cmd)


def test_rk4_with_varying_inputs_is_simpson_exact_for_cubics():
    """For x_dot = g(t), RK4 with the inputs at its stage times is Simpson's rule: exact for a cubic g."""
    from reference_physics import rk4_step_varying

    t0, dt = 0.3, 0.2
    g = lambda t: 1.0 - 2.0 * t + 3.0 * t**2 + 5.0 * t**3  # noqa: E731
    antiderivative = lambda t: t - t**2 + t**3 + 1.25 * t**4  # noqa: E731
    times = (t0, t0 + 0.5 * dt, t0 + dt)
    x = rk4_step_varying(lambda x, i: np.full_like(x, g(times[i])), np.array([[2.0]]), dt)
    assert x[0, 0] == pytest.approx(2.0 + antiderivative(t0 + dt) - antiderivative(t0), rel=1e-14)
