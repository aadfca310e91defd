"""The constraint cost: its formula on the gaps, its wrappers, the vector env and the evaluation's summary."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_env  # noqa: F401 (registers the ids)
from maglev_env.envs.safety import SafetyStep, SafetyVectorStep
from maglev_env.evaluation.rollout import evaluate
from maglev_env.params import ParameterError


def expected_costs(env, clearance: np.ndarray) -> tuple[float, float]:
    """The documented formula, on the gaps the vehicle's own (numpy) kinematics give for the env's state."""
    h, g, _, _ = env.vehicle.gaps(env.state[np.newaxis])
    vertical = np.maximum(0.0, (clearance[0] - h[0]) / clearance[0]).sum()
    lateral = np.maximum(0.0, (clearance[1] - g[0]) / clearance[1]).sum()
    return float(vertical), float(lateral)


@pytest.mark.parametrize("env_id", ["Maglev3DOF-v0", "Maglev5DOF-v0"])
def test_cost_is_how_far_the_gaps_are_inside_their_clearance(env_id):
    """Heave down and slip sideways by 40 % of the gaps: some gaps close below 3/4 of their design value."""
    env = gym.make(env_id).unwrapped
    nx = env.vehicle.nx
    offset = np.zeros(nx)
    offset[:2] = 0.4 * env.scales.displacement[0, :2]  # heave and slip
    env.reset(seed=0, options={"state": offset})
    h, _, _, _ = env.vehicle.gaps(env.state[np.newaxis])
    if h.mean() > env.vehicle.kernel_vehicle.design_gaps[0, 0]:  # (heave is positive up in this vehicle)
        offset[0] *= -1.0
        env.reset(seed=0, options={"state": offset})
    design = env.vehicle.kernel_vehicle.design_gaps[0]
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    vertical, lateral = expected_costs(env, 0.75 * design)
    assert vertical > 0.02 and lateral > 0.02  # (the case tests something)
    assert info["cost/vertical"] == pytest.approx(vertical, rel=1e-12)
    assert info["cost/lateral"] == pytest.approx(lateral, rel=1e-12)
    assert info["cost"] == info["cost/vertical"] + info["cost/lateral"]


def test_cost_is_zero_at_rest_even_with_a_clearance_just_below_the_gaps():
    """At the equilibrium the 3-DOF gaps are 25 and 12.7 mm: a 12.6 mm clearance keeps the cost at exactly 0."""
    for kwargs in ({}, {"clearance": 0.0126}):
        env = gym.make("Maglev3DOF-v0", **kwargs).unwrapped
        env.reset(seed=0, options={"state": np.zeros(env.vehicle.nx)})
        for _ in range(5):
            info = env.step(np.zeros(4, np.float32))[4]
            assert info["cost"] == info["cost/vertical"] == info["cost/lateral"] == 0.0


def test_an_explicit_clearance_changes_the_cost():
    """The same state costs more with a wider clearance (the knob is not a silent no-op)."""
    costs = []
    for clearance in (0.007, 0.009):
        env = gym.make("Maglev5DOF-v0", clearance=clearance).unwrapped
        offset = np.zeros(env.vehicle.nx)
        offset[0] = 0.4 * env.scales.displacement[0, 0]
        env.reset(seed=0, options={"state": offset})
        info = env.step(np.zeros(8, np.float32))[4]
        assert info["cost/vertical"] == pytest.approx(expected_costs(env, np.array([clearance] * 2))[0], rel=1e-12)
        costs.append(info["cost"])
    assert 0.0 < costs[0] < costs[1]


@pytest.mark.parametrize(
    ("clearance", "fragment"),
    [(0.0127, "not below the lateral design gap"), (0.03, "not below the vertical design gap"), (-1.0, "clearance")],
)
def test_a_clearance_the_design_gaps_do_not_keep_is_refused(clearance, fragment):
    with pytest.raises(ParameterError, match=fragment):
        gym.make("Maglev3DOF-v0", clearance=clearance)


def test_safety_step_gives_the_cost_in_the_tuple():
    env = SafetyStep(gym.make("Maglev5DOF-v0"))
    env.reset(seed=1)
    for _ in range(300):
        out = env.step(np.zeros(8, np.float32))
        assert len(out) == 6
        _, _, cost, terminated, truncated, info = out
        assert cost == info["cost"] and isinstance(cost, float)
        if terminated or truncated:
            break
    assert terminated and cost > 0.0  # the passive vehicle ends inside the clearance
    with pytest.raises(ValueError, match="wraps a maglev environment"):
        SafetyStep(gym.make("Pendulum-v1"))


def test_vector_env_costs_equal_the_single_envs_and_the_safety_vector_step():
    n = 3
    vector = SafetyVectorStep(gym.make_vec("Maglev5DOF-v0", num_envs=n))
    singles = [gym.make("Maglev5DOF-v0") for _ in range(n)]
    vector.reset(seed=5)
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    seen = 0.0
    for _ in range(200):
        _, _, costs, terminated, truncated, infos = vector.step(np.zeros((n, 8), np.float32))
        singles_out = [env.step(np.zeros(8, np.float32)) for env in singles]
        np.testing.assert_array_equal(costs, [out[4]["cost"] for out in singles_out])
        np.testing.assert_array_equal(infos["cost/lateral"], [out[4]["cost/lateral"] for out in singles_out])
        seen += costs.sum()
        if (terminated | truncated).any():
            break
    assert seen > 0.0


def test_evaluation_summarises_the_costs_it_saw():
    evaluation = evaluate("zero", "Maglev5DOF-v0", episodes=3, seed=2)
    costs = evaluation.costs
    for e in range(3):  # NaN exactly after each episode's end
        assert np.isfinite(costs[e, : evaluation.lengths[e]]).all()
        assert np.isnan(costs[e, evaluation.lengths[e] :]).all()
    summary = evaluation.summary()
    taken = costs[np.isfinite(costs)]
    assert summary["mean_episode_cost"] == pytest.approx(np.nansum(costs) / 3, rel=1e-12)
    assert summary["violation_fraction"] == np.count_nonzero(taken > 0) / taken.size
    assert 0.0 < summary["violation_fraction"] < 1.0


@pytest.mark.parametrize("mode", list(gym.vector.AutoresetMode))
def test_safety_vector_step_costs_the_last_step_of_an_episode_in_every_autoreset_mode(mode):
    """The step that ends an episode (contact: the costliest) costs what the single env says, also when the row
    is reset within that step (SAME_STEP: its info is the reset's, the last step's is in final_info)."""
    n = 2
    vector = SafetyVectorStep(gym.make_vec("Maglev5DOF-v0", num_envs=n, autoreset_mode=mode))
    singles = [gym.make("Maglev5DOF-v0") for _ in range(n)]
    vector.reset(seed=5)
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    for _ in range(500):
        _, rewards, costs, terminated, truncated, _ = vector.step(np.zeros((n, 8), np.float32))
        singles_out = [env.step(np.zeros(8, np.float32)) for env in singles]
        np.testing.assert_array_equal(rewards, [out[1] for out in singles_out])
        np.testing.assert_array_equal(costs, [out[4]["cost"] for out in singles_out])
        if (terminated | truncated).any():
            break
    assert terminated.any() and costs[terminated].min() > 0.0  # (the case tests something)


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("Maglev5DOF-v0", {"speed": 6.0, "zeta": 0.05}),  # (the vehicle sinks to 3.58 mm at 6 m/s)
        ("Maglev5DOFRamp-v0", {}),  # (braking to 6 m/s: the same equilibrium at the profile's end)
    ],
)
def test_a_clearance_the_equilibrium_gaps_do_not_keep_is_refused(env_id, kwargs):
    """4 mm is below the 10 mm design gaps, but not below the gaps the vehicle rests at (3.58 mm at 6 m/s, from
    the equilibrium solved independently at that speed): every step would cost even at rest."""
    resting = gym.make("Maglev5DOF-v0", speed=6.0, zeta=0.05).unwrapped.task.equilibrium_gaps[0, 0].min()
    assert 0.003 < resting < 0.004
    with pytest.raises(ParameterError, match=r"vertical gap at the equilibrium \(3\.579\d* mm at 6 m/s\)"):
        gym.make(env_id, clearance=0.004, **kwargs)
    env = gym.make(env_id, clearance=0.003, **kwargs).unwrapped  # (below it: accepted, no cost at rest)
    env.reset(seed=0, options={"state": np.zeros(env.vehicle.nx)})
    assert env.step(np.zeros(8, np.float32))[4]["cost"] == 0.0


@pytest.mark.parametrize("env_id", ["Maglev3DOF-v0", "Maglev5DOF-v0"])
def test_the_cost_of_a_failing_step_is_that_of_the_state_it_ends_in(env_id):
    """Started 1.5 mm above the floor and falling at 1 m/s, the vehicle touches down within the step (contact,
    mid-step): the cost of that step is the formula on the gaps of the state the episode ends in."""
    env = gym.make(env_id).unwrapped
    nq = env.vehicle.nq
    design = env.vehicle.kernel_vehicle.design_gaps[0]
    offset = np.zeros(env.vehicle.nx)
    offset[0] = design[0] - 0.0015
    env.reset(seed=0, options={"state": offset})
    h, _, _, _ = env.vehicle.gaps(env.state[np.newaxis])
    if h.mean() > design[0]:  # (heave is positive up in this vehicle)
        offset[0] *= -1.0
    offset[nq] = 1.0 * np.sign(offset[0])
    env.reset(seed=0, options={"state": offset})
    _, _, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert terminated and info["failure"] == "contact"
    vertical, lateral = expected_costs(env, 0.75 * design)
    assert vertical > 1.0  # (the gaps closed far inside the clearance)
    assert info["cost/vertical"] == pytest.approx(vertical, rel=1e-12)
    assert info["cost/lateral"] == pytest.approx(lateral, rel=1e-12, abs=1e-15)
