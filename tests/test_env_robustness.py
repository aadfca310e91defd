"""Environments under forks and threads, copies and pickles after rendering, the vector env's order of calls,
and the SB3 adapter's action contract."""

from __future__ import annotations

import copy
import multiprocessing
import os
import pickle
import re
import subprocess
import sys
import textwrap
import threading

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from numba.core import compiler_lock

import maglev_env  # noqa: F401  (registers the ids)
from maglev_env import _jit

FORK_WHILE_COMPILING = textwrap.dedent(
    """
    import os, sys, threading, time

    import gymnasium as gym
    import numpy as np
    from numba.core.compiler_lock import global_compiler_lock

    import maglev_env  # noqa: F401

    def first_step():
        env = gym.make("Maglev3DOF-v0")
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, np.float32))

    worker = threading.Thread(target=first_step, daemon=True)
    worker.start()
    held_since = None  # fork once the worker has held numba's compiler lock for 0.5 s (it is compiling)
    while True:
        if global_compiler_lock._lock.acquire(blocking=False):
            global_compiler_lock._lock.release()
            held_since = None
        elif held_since is None:
            held_since = time.monotonic()
        elif time.monotonic() - held_since > 0.5:
            break
        time.sleep(0.01)
    pid = os.fork()
    if pid == 0:
        if not global_compiler_lock._lock.acquire(timeout=30.0):
            os._exit(3)  # held by the parent's compiling thread, which does not exist here
        global_compiler_lock._lock.release()
        first_step()
        os._exit(0)
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.1)
    else:
        os.kill(pid, 9)
        os.waitpid(pid, 0)
        sys.exit("the child hung in its first step")
    worker.join()
    sys.exit(f"the child exited with {os.waitstatus_to_exitcode(status)}" if os.waitstatus_to_exitcode(status) else 0)
    """
)


@pytest.mark.slow
def test_a_fork_while_another_thread_compiles_gives_a_child_that_steps(tmp_path):
    """Cold caches: a thread makes and steps an env (numba compiles), the main thread forks meanwhile; the
    child makes and steps an env of its own."""
    environ = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "MAGLEV_ENV_CACHE_DIR": str(tmp_path / "data")}
    proc = subprocess.run(
        [sys.executable, "-c", FORK_WHILE_COMPILING], env=environ, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_the_fork_hooks_hold_numbas_compiler_lock_over_the_fork():
    lock = compiler_lock.global_compiler_lock
    assert _jit._COMPILER_LOCK is lock

    def free_elsewhere() -> bool:
        got: list[bool] = []

        def probe() -> None:
            got.append(lock._lock.acquire(blocking=False))
            if got[0]:
                lock._lock.release()

        thread = threading.Thread(target=probe)
        thread.start()
        thread.join()
        return got[0]

    assert free_elsewhere()
    _jit._before_fork()
    try:
        assert not free_elsewhere()
        assert not _jit._POOL_LOCK.acquire(blocking=False)
    finally:
        _jit._after_fork_in_parent()
    assert free_elsewhere()
    assert _jit._POOL_LOCK.acquire(blocking=False)
    _jit._POOL_LOCK.release()


def _rows_in_child(queue) -> None:
    out = np.zeros(64)

    def rows(a: int, b: int) -> None:
        out[a:b] = np.arange(a, b) ** 2

    _jit.on_all_cores(rows, 64, 2)
    queue.put(out.tolist())


def test_without_numbas_compiler_lock_a_warning_and_forks_still_work(monkeypatch):
    monkeypatch.delattr(compiler_lock, "global_compiler_lock")
    with pytest.warns(RuntimeWarning, match="no numba.core.compiler_lock.global_compiler_lock: a process forked"):
        assert _jit._numba_compiler_lock() is None
    monkeypatch.setattr(_jit, "_COMPILER_LOCK", None)
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    process = context.Process(target=_rows_in_child, args=(queue,))
    process.start()
    rows = queue.get(timeout=60)
    process.join(timeout=60)
    assert process.exitcode == 0
    assert rows == [float(i * i) for i in range(64)]
    assert _jit._POOL_LOCK.acquire(blocking=False)  # the parent's hook released it
    _jit._POOL_LOCK.release()


def _pickled(env):
    return pickle.loads(pickle.dumps(env))


@pytest.mark.parametrize("mode", ["rgb_array", "human"])
@pytest.mark.parametrize("clone", [copy.deepcopy, _pickled], ids=["deepcopy", "pickle"])
def test_a_rendered_env_copies_and_pickles_and_continues_identically(mode, clone):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")  # ("human" draws in a window of the current backend: none here)
    env = gym.make("Maglev5DOF-v0", render_mode=mode, observation_noise=0.01)
    env.reset(seed=4)
    action = np.linspace(-0.5, 0.5, env.action_space.shape[0], dtype=np.float32)
    for _ in range(3):
        env.step(action)
    first = env.render()
    renderer = env.unwrapped._renderer
    twin = clone(env)
    assert env.unwrapped._renderer is renderer and twin.unwrapped._renderer is None
    for _ in range(3):  # (the noise draws continue from the copied generator)
        mine, theirs = env.step(action), twin.step(action)
        np.testing.assert_array_equal(mine[0], theirs[0])
        assert mine[1:] == theirs[1:]
    frame, twin_frame = env.render(), twin.render()
    assert twin.unwrapped._renderer is not None and twin.unwrapped._renderer is not renderer
    if mode == "rgb_array":
        assert frame.shape == (320, 960, 3) and not np.array_equal(frame, first)
        np.testing.assert_array_equal(twin_frame, frame)
    else:
        assert frame is None and twin_frame is None
    twin.close()
    env.close()


@pytest.mark.parametrize("mode", list(gym.vector.AutoresetMode))
def test_the_vector_env_refuses_a_step_before_reset_as_sync_vector_env(mode):
    action = np.zeros((2, 4), np.float32)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("Maglev3DOF-v0")] * 2, autoreset_mode=mode)
    with pytest.raises(ResetNeeded):
        sync.step(action)
    native = gym.make_vec("Maglev3DOF-v0", num_envs=2, autoreset_mode=mode)
    with pytest.raises(ResetNeeded, match=r"Cannot call step\(\) before reset\(\): sub-environments \[0, 1\] have"):
        native.step(action)
    native.reset(seed=0, options={"reset_mask": np.array([True, False])})
    with pytest.raises(ResetNeeded, match=r"sub-environments \[1\] have never been reset"):
        native.step(action)
    native.reset(seed=0, options={"reset_mask": np.array([False, True])})
    assert native.step(action)[0].shape == (2, 6)


def test_sb3_adapter_refuses_actions_of_another_shape():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maglev_env.envs.sb3 import SB3VecEnv

    same_step = gym.vector.AutoresetMode.SAME_STEP
    venv = SB3VecEnv(gym.make_vec("Maglev3DOF-v0", num_envs=2, autoreset_mode=same_step))
    dummy = DummyVecEnv([lambda: gym.make("Maglev3DOF-v0")] * 2)
    venv.seed(5)
    dummy.seed(5)
    np.testing.assert_array_equal(venv.reset(), dummy.reset())
    for bad in (np.zeros(8, np.float32), np.zeros((4, 2), np.float32), np.zeros((2, 4, 1), np.float32)):
        with pytest.raises(ValueError, match=re.escape(f"actions have shape {bad.shape}; expected (2, 4) (one action")):
            venv.step(bad)
    with pytest.raises(ValueError, match=r"list of 2 such actions; got a ragged sequence"):
        venv.step([np.zeros(4), np.zeros(3)])
    # What DummyVecEnv takes: an (N, nu) array or a list of N actions (float64 ones unrounded), same numbers.
    for actions in (np.full((2, 4), 0.3, np.float32), [np.full(4, 0.1), np.full(4, -0.2)]):
        mine, theirs = venv.step(actions), dummy.step(actions)
        np.testing.assert_array_equal(mine[0], theirs[0])
        np.testing.assert_array_equal(mine[1], theirs[1])


def test_the_unwrapped_env_refuses_a_step_before_reset():
    env = gym.make("Maglev3DOF-v0", randomize={"speed": (30.0, 40.0)}).unwrapped
    with pytest.raises(ResetNeeded, match=r"before reset\(\)"):
        env.step(env.action_space.sample())
    env.reset(seed=0)
    env.step(env.action_space.sample())


def test_the_private_nrt_option_is_detected_and_its_fallback_compiles():
    """row_kernel compiles without numba's reference counting where numba takes the private _nrt option, and
    falls back to a plain kernel where it does not (numba only rejects an unknown option at the first call)."""
    from maglev_env import _jit

    assert _jit.HAS_NRT_OPTION is _jit._has_nrt_option() is True  # (this numba: the tested range)

    def twice(x: float) -> float:
        return 2.0 * x

    fast = _jit.row_kernel(twice)
    assert fast.targetoptions.get("_nrt") is False and fast(1.5) == 3.0
    original = _jit.HAS_NRT_OPTION
    try:
        _jit.HAS_NRT_OPTION = False
        plain = _jit.row_kernel(twice)
    finally:
        _jit.HAS_NRT_OPTION = original
    assert "_nrt" not in plain.targetoptions and plain(1.5) == 3.0


def test_a_first_compile_says_so_once_on_stderr_and_a_warm_start_is_silent(tmp_path):
    code = (
        "import numpy as np\n"
        "from maglev_env.physics.guideway import irregularity_amplitudes, irregularity_offsets\n"
        "irregularity_offsets(np.zeros((1, 2, 2, 12)), irregularity_amplitudes(1e-4), np.ones((1, 1)),"
        " np.zeros(1), np.zeros((1, 2)), np.array([0, 1]))\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "MAGLEV_ENV_CACHE_DIR": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env) for _ in range(2)]
    assert all(run.returncode == 0 for run in runs), runs[0].stderr[-2000:]
    assert runs[0].stderr.count("maglev_env: compiling the physics kernels") == 1
    assert "compiling" not in runs[1].stderr


NONSENSE = [
    ({"gravity": 1e-300}, r"gravity = 1e-300 m/s\^2 is out of range; allowed: \[0\.1, 100\] m/s\^2"),
    ({"preset": 0}, r"preset must be None \(the vehicle's default\), a force preset name"),
    ({"preset": False}, "preset must be None"),
    ({"preset": ""}, "preset must be None"),
    ({"preset": 1.5}, "preset must be None"),
    ({"vehicle": 0}, r"unknown vehicle 0; valid: \['3dof', '5dof'\]"),
    ({"randomize": 0}, r"randomize must be a dict \{parameter: \(low, high\)\} or None, got 0"),
    ({"randomize": False}, "randomize must be a dict"),
    ({"randomize": ""}, "randomize must be a dict"),
    ({"randomize": []}, "randomize must be a dict"),
    ({"randomize": ()}, "randomize must be a dict"),
    ({"randomize": {"zeta": (True, True)}}, r"randomize\['zeta'\] must be two numbers \(low, high\), got \(True"),
    ({"randomize": {"zeta": "01"}}, r"randomize\['zeta'\] must be two numbers"),
    ({"randomize": {"zeta": (0.0,)}}, r"randomize\['zeta'\] must be two numbers"),
    ({"randomize": {1: (0.0, 1.0), "zeta": (0.0, 0.01)}}, "cannot randomise 1; valid:"),
]


@pytest.mark.parametrize(("kwargs", "message"), NONSENSE)
@pytest.mark.parametrize("vector", [False, True])
def test_nonsense_arguments_are_refused_by_make_and_make_vec(kwargs, message, vector):
    with pytest.raises(ValueError, match=message):
        if vector:
            gym.make_vec("Maglev5DOF-v0", num_envs=2, **kwargs)
        else:
            gym.make("Maglev5DOF-v0", **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": True}, "num_envs must be a positive integer, got True"),
        ({"num_envs": False}, "num_envs must be a positive integer, got False"),
        ({"num_envs": 2, "max_episode_steps": True}, "max_episode_steps must be a positive integer or None, got True"),
    ],
)
def test_make_vec_refuses_a_bool_for_a_count(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make_vec("Maglev5DOF-v0", **kwargs)


def test_an_empty_randomisation_and_a_default_preset_are_still_accepted():
    for kwargs in ({"randomize": None}, {"randomize": {}}, {"preset": None}, {"preset": "cai1995_5dof"}):
        gym.make("Maglev5DOF-v0", **kwargs).close()


WIDE = np.finfo(np.longdouble).max > np.finfo(np.float64).max
"""Whether this platform's longdouble holds values float64 cannot (x86: 80-bit extended precision)."""


def _beyond_float64(shape: tuple[int, ...], where: tuple) -> np.ndarray:
    action = np.zeros(shape, dtype=np.longdouble)
    action[where] = np.finfo(np.longdouble).max / 2
    return action


@pytest.mark.skipif(not WIDE, reason="longdouble is float64 here")
@pytest.mark.parametrize("where", [(Ellipsis,), (0,), (-1,)])
@pytest.mark.parametrize("sign", [1, -1])
def test_a_longdouble_action_beyond_float64_is_refused_and_nothing_steps(where, sign):
    env = gym.make("Maglev3DOF-v0").unwrapped
    env.reset(seed=3)
    before = env.state
    with pytest.raises(ValueError, match=r"action holds NaN or infinite values \(or beyond float64's range\)"):
        env.step(sign * _beyond_float64(env.action_space.shape, where))
    np.testing.assert_array_equal(env.state, before)
    step = env.step(np.full(env.action_space.shape, 0.5, np.longdouble))  # (in range: stepped as float64)
    twin = gym.make("Maglev3DOF-v0").unwrapped
    twin.reset(seed=3)
    np.testing.assert_array_equal(step[0], twin.step(np.full(env.action_space.shape, 0.5, np.float32))[0])


@pytest.mark.skipif(not WIDE, reason="longdouble is float64 here")
@pytest.mark.parametrize("where", [(Ellipsis,), (1,), (2, 0)])
def test_the_vector_env_refuses_a_longdouble_action_beyond_float64_naming_the_rows(where):
    venv = gym.make_vec("Maglev5DOF-v0", num_envs=3)
    venv.reset(seed=3)
    before = venv.unwrapped.state
    rows = [0, 1, 2] if where == (Ellipsis,) else [where[0]]
    with pytest.raises(ValueError, match=re.escape(f"(or beyond float64's range) in rows {rows}")):
        venv.step(_beyond_float64(venv.action_space.shape, where))
    np.testing.assert_array_equal(venv.unwrapped.state, before)
