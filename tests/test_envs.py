"""Gymnasium environments, parametrised over every registered id."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import maglev_env
from maglev_env.diagnostics import analyse
from maglev_env.envs import MaglevEnv

ENV_IDS = sorted(maglev_env.ENV_IDS)
CONSTANT_SPEED_IDS = sorted(i for i, kw in maglev_env.ENV_IDS.items() if "ramp_end_speed" not in kw)
"""The ids at one operating point (a ramp id starts stable: its own tests are in test_ramp.py)."""


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param


def rollout(env, seed: int, steps: int, actions: np.ndarray):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, reward, term, trunc, _ = env.step(actions[k])
        out.append(np.append(obs, reward))
        if term or trunc:
            break
    return out


def test_gymnasium_check_env_without_warnings(env_id):
    env = gym.make(env_id).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


def test_sb3_check_env(env_id):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(gym.make(env_id).unwrapped, warn=True)


def test_make_with_module_prefix_and_time_limit():
    env = gym.make("maglev_env:Maglev5DOF-v0")
    assert env.spec.max_episode_steps == 500
    assert env.unwrapped.config.control_dt * env.spec.max_episode_steps == pytest.approx(5.0)


def test_make_with_module_prefix_in_a_fresh_process():
    """Without importing maglev_env first: the prefix imports it and registers the ids."""
    import subprocess
    import sys

    code = "import gymnasium as gym; env = gym.make('maglev_env:Maglev5DOF-v0'); print(env.observation_space.shape)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "(10,)"


def test_seeded_rollouts_are_identical(env_id):
    rng = np.random.default_rng(0)
    env_a, env_b = gym.make(env_id), gym.make(env_id)
    actions = rng.uniform(-1, 1, (50, *env_a.action_space.shape)).astype(np.float32)
    for a, b in zip(rollout(env_a, 7, 50, actions), rollout(env_b, 7, 50, actions), strict=True):
        np.testing.assert_array_equal(a, b)
    different = rollout(env_a, 8, 1, actions)[0]
    assert not np.array_equal(different, rollout(env_b, 7, 1, actions)[0])


def test_pickle_round_trip(env_id):
    env = gym.make(env_id)
    env.reset(seed=3)
    clone = pickle.loads(pickle.dumps(env))
    action = env.action_space.sample() * 0 + 0.3
    np.testing.assert_array_equal(env.step(action)[0], clone.step(action)[0])


def test_info_carries_the_open_loop_diagnostics_and_reward_terms(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    report = analyse(env.unwrapped.vehicle)[0]
    # Every constant-speed id is an unstable operating point; a ramp id starts stable (and ends unstable).
    assert info["classification"] == report.classification
    assert (report.classification == "stable") == env.unwrapped.config.ramp
    assert info["spectral_abscissa"] == pytest.approx(report.spectral_abscissa)
    _, reward, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    terms = [info[k] for k in ("reward/displacement", "reward/velocity", "reward/control", "reward/failure")]
    assert reward == pytest.approx(sum(terms))
    assert info["reward/control"] == 0.0 == info["reward/failure"]


@pytest.mark.parametrize(
    ("action", "fragment"),
    [
        (np.full(4, np.nan, np.float32), "NaN or infinite"),
        (np.zeros(3, np.float32), r"shape \(3,\); expected \(4,\)"),
        (np.array(["a"] * 4), "must be numeric"),
    ],
)
def test_bad_actions_raise_value_errors(action, fragment):
    env = gym.make("Maglev3DOF-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=fragment):
        env.step(action)


def test_actions_outside_the_box_are_clipped():
    envs = [gym.make("Maglev3DOF-v0").unwrapped for _ in range(3)]
    for env in envs:
        env.reset(seed=1)
    big = envs[0].step(np.full(4, 5.0, np.float32))[0]
    one = envs[1].step(np.ones(4, np.float32))[0]
    zero = envs[2].step(np.zeros(4, np.float32))[0]
    np.testing.assert_array_equal(big, one)
    assert not np.array_equal(one, zero)  # the action does act


def test_unknown_kwargs_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown arguments \['banana'\]; valid: vehicle, preset"):
        MaglevEnv(banana=1)
    with pytest.raises(ValueError, match="h0"):
        MaglevEnv(h0=-1.0)
    with pytest.raises(ValueError, match="action_mode"):
        MaglevEnv(action_mode="telepathy")
    with pytest.raises(ValueError, match="unknown reset options"):
        MaglevEnv().reset(options={"colour": 1})


def test_reset_state_option_sets_the_offset_exactly():
    env = MaglevEnv()
    offset = np.zeros(6)
    offset[1] = 1e-4
    obs, _ = env.reset(options={"state": offset})
    assert obs[1] == pytest.approx(1e-4 / env.scales.displacement[0, 1])
    assert np.count_nonzero(obs) == 1


@pytest.mark.parametrize("env_id", CONSTANT_SPEED_IDS)
def test_uncontrolled_rollout_grows_at_the_eigenvalue_rate(env_id):
    """Passive vehicle from a tiny offset: the observation norm grows at max Re(s) of the operating point."""
    env = gym.make(env_id, envelope=1.0).unwrapped
    nx, nq = env.vehicle.nx, env.vehicle.nq
    offset = np.zeros(nx)
    offset[:nq] = 1e-6 * env.scales.displacement[0]
    obs, info = env.reset(options={"state": offset})
    norms = [np.linalg.norm(obs)]
    zero = np.zeros(env.action_space.shape, np.float32)
    while norms[-1] < 1e-2 and len(norms) < 500:  # stay in the linear range
        obs, *_ = env.step(zero)
        norms.append(np.linalg.norm(obs))
    t = np.arange(len(norms)) * env.config.control_dt
    late = t > 0.5 * t[-1]
    rate = np.polyfit(t[late], np.log(np.maximum.accumulate(np.array(norms))[late]), 1)[0]
    assert rate == pytest.approx(info["spectral_abscissa"], rel=0.1)


def test_generalized_action_mode():
    env = MaglevEnv(vehicle="5dof", action_mode="generalized")
    assert env.action_space.shape == (5,)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0, 0, 1, 0, 0], np.float32))
    assert obs.shape == (10,)


def test_long_random_rollouts_stay_finite(env_id):
    env = gym.make(env_id)
    rng = np.random.default_rng(5)
    env.reset(seed=5)
    for _ in range(300):
        obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if term or trunc:
            assert term == (info["failure"] is not None)
            env.reset()


def test_render_rgb_array(env_id):
    pytest.importorskip("PIL")
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (320, 960, 3) and first.dtype == np.uint8
    for _ in range(30):
        env.step(env.action_space.sample())
    second = env.render()
    assert second.shape == first.shape and not np.array_equal(first, second)
    env.close()


def test_check_env_with_rendering():
    pytest.importorskip("PIL")
    env = gym.make("Maglev3DOF-v0", render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_unknown_render_mode_is_rejected():
    with pytest.raises(ValueError, match=r"render_mode 'ascii' is not supported; valid: \['rgb_array', 'human'\]"):
        MaglevEnv(render_mode="ascii")


def test_each_coordinate_is_scaled_by_the_gap_it_closes():
    """Heave, roll and pitch close the vertical gap, slip and yaw the lateral one (at the magnets' arms)."""
    env3 = gym.make("Maglev3DOF-v0").unwrapped
    p = env3.params
    assert env3.scales.displacement[0] == pytest.approx([p.h0, p.g0, p.h0 / p.magnet_half_span])
    env5 = gym.make("Maglev5DOF-v0").unwrapped
    q = env5.params
    a, b = q.fore_aft_arm, q.magnet_half_span
    assert env5.scales.displacement[0] == pytest.approx([q.z0, q.y0, q.z0 / b, q.z0 / a, q.y0 / a])
    # The envelope (0.5) is half the lateral gap in slip: an offset of 0.8 g0 leaves it within a step.
    offset = np.zeros(6)
    offset[1] = 0.8 * p.g0
    env3.reset(options={"state": offset})
    _, reward, terminated, _, info = env3.step(np.zeros(4, np.float32))
    assert terminated and info["failure"] == "envelope"
    # The terminating step pays the failure penalty on top of the quadratic cost.
    assert info["reward/failure"] == -env3.config.failure_penalty == -100.0
    assert reward == pytest.approx(sum(info[f"reward/{k}"] for k in ("displacement", "velocity", "control", "failure")))


def test_compiled_observation_envelope_and_reward_equal_their_numpy_formulas():
    """The compiled observation against the numpy expressions: to the bit (the same float64 arithmetic, then
    float32), clipping, NaN left NaN, the envelope judged on the float32 observation (the env's step computes
    them in the same way; tests/test_stepping.py holds it to these functions)."""
    from maglev_env.envs.task import OBSERVATION_BOUND, Scales, observe, observe_and_judge

    rng = np.random.default_rng(5)
    n, nq = 64, 5
    x_eq = rng.normal(0.0, 1.0, (n, 2 * nq))
    scales = Scales(rng.uniform(1e-3, 2e-2, (n, nq)), rng.uniform(0.1, 2.0, (n, nq)))
    x = x_eq + rng.normal(0.0, 1.0, (n, 1)) * np.hstack([scales.displacement, scales.velocity])
    x[3, 2] = x_eq[3, 2] + 50.0 * scales.displacement[3, 2]  # beyond the bound: clipped
    x[4, 7] = np.nan
    x[5, 1] = np.nan
    envelope = 0.5
    x[6, :nq] = x_eq[6, :nq] + np.nextafter(np.float32(envelope), np.float32(1.0)) * scales.displacement[6]

    expected = np.hstack([(x - x_eq)[:, :nq] / scales.displacement, (x - x_eq)[:, nq:] / scales.velocity])
    expected = np.clip(expected, -OBSERVATION_BOUND, OBSERVATION_BOUND).astype(np.float32)
    got, outside = observe_and_judge(x, x_eq, scales, envelope)
    np.testing.assert_array_equal(got, expected)  # NaN where numpy has NaN
    np.testing.assert_array_equal(observe(x, x_eq, scales), expected)
    assert got.dtype == np.float32 and got[3, 2] == OBSERVATION_BOUND
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(outside, np.abs(expected[:, :nq]).max(axis=1) > envelope)
    assert outside[6] and not outside[5]  # just past the envelope in float32; a NaN displacement: not judged


def test_the_failure_codes_are_one_table():
    """info["failure"], the integrators' events and the compiled step's codes come from one IntEnum."""
    from maglev_env.envs.core import FAILURES
    from maglev_env.physics import failures
    from maglev_env.physics.integrators import EVENTS

    assert FAILURES == ("none", "contact", "left_force_map", "non-finite state", "envelope")
    assert FAILURES[:3] == EVENTS
    assert [int(f) for f in failures.Failure] == list(range(len(FAILURES)))
    codes = (failures.CONTACT, failures.LEFT_FORCE_MAP, failures.NON_FINITE, failures.ENVELOPE)
    assert [FAILURES[c] for c in codes] == ["contact", "left_force_map", "non-finite state", "envelope"]
