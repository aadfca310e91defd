"""``maglev bench``: speed of the environments and diagnostics beside the ones users know, in one run.

The step rates are medians of several repeats (after a warm-up run), measured in this process with
``time.perf_counter``; the stability maps, start-up times (fresh subprocesses) and the PPO share are single
samples. Ratios are between figures of the same run, since machines are shared and noisy. Nothing here is
a test: the targets are printed beside the figures, not asserted. With ``mujoco`` installed (the ``bench``
extra), MuJoCo's InvertedPendulum-v5, InvertedDoublePendulum-v5 and Hopper-v5 join the single-env table.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import maglev_env
from maglev_env.envs.task import TaskConfig

REFERENCE_IDS = ("CartPole-v1", "Pendulum-v1")
MUJOCO_IDS = ("InvertedPendulum-v5", "InvertedDoublePendulum-v5", "Hopper-v5")


def reference_ids() -> tuple[str, ...]:
    """Gymnasium's classic-control peers, and MuJoCo's where ``mujoco`` is installed."""
    from gymnasium.error import DependencyNotInstalled

    try:
        gym.make(MUJOCO_IDS[0]).close()  # (needs mujoco: the bench extra)
    except (ImportError, DependencyNotInstalled):
        return REFERENCE_IDS
    return (*REFERENCE_IDS, *MUJOCO_IDS)


@dataclass(frozen=True)
class Plan:
    """How much to measure: ``quick`` for a smoke run (seconds), the default for the figures (minutes)."""

    single_steps: int
    repeats: int
    vector_sizes: tuple[int, ...]
    vector_steps: int
    sync_max: int
    grid: int
    ppo_timesteps: int

    @classmethod
    def make(cls, quick: bool) -> Plan:
        if quick:
            return cls(50, 2, (1, 16), 5, 16, 10, 512)
        return cls(300, 3, (1, 16, 256, 4096), 10, 256, 100, 8192)


def _median_rate(run: Callable[[], float], repeats: int) -> float:
    """Median of ``repeats`` rates (each ``run()`` returns units per second)."""
    return float(statistics.median(run() for _ in range(repeats)))


def machine() -> dict[str, Any]:
    """CPU model, core count and library versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    import scipy

    versions = {
        "maglev_env": maglev_env.__version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "gymnasium": gym.__version__,
    }
    for name in ("numba", "stable_baselines3", "torch"):
        try:
            versions[name] = __import__(name).__version__
        except ImportError:
            versions[name] = None
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), "versions": versions}


def _step_rate(env: Any, steps: int, repeats: int, seed: int, per_step: int, reset_at_end: bool) -> float:
    """Median steps/s (times ``per_step`` env-steps per call) with ``steps`` pre-drawn random actions, after a
    warm-up run (first-call allocations); ``reset_at_end`` resets a single env when its episode ends."""
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]

    def run() -> float:
        env.reset(seed=seed)
        start = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if reset_at_end and (terminated or truncated):
                env.reset()
        return steps * per_step / (time.perf_counter() - start)

    run()
    rate = _median_rate(run, repeats)
    env.close()
    return rate


def single_env_rate(env_id: str, steps: int, repeats: int, seed: int = 0) -> float:
    """Steps/s through ``gymnasium.make`` (default wrappers on) with pre-drawn random actions, resetting at
    episode ends."""
    return _step_rate(gym.make(env_id), steps, repeats, seed, 1, reset_at_end=True)


def vector_env_rate(env_id: str, num_envs: int, steps: int, repeats: int, mode: str, seed: int = 0) -> float:
    """Total env-steps/s of ``gymnasium.make_vec(..., vectorization_mode=mode)`` with random actions (the
    vector env resets its own sub-envs)."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode)
    return _step_rate(env, steps, repeats, seed, num_envs, reset_at_end=False)


def vector_memory_mb(env_id: str, num_envs: int, steps: int = 3) -> float:
    """Peak traced allocation (MB) of building the native vector env and stepping it."""
    tracemalloc.start()
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, np.float32)
    for _ in range(steps):
        env.step(action)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    env.close()
    return peak / 1e6


def grid_rate(vehicle: str, n: int, repeats: int) -> dict[str, float]:
    """Eigen-analyses per second (equilibrium, linearisation, eigenvalues, classification) of an n x n grid."""
    from maglev_env.diagnostics.sweeps import analyse_grid
    from maglev_env.params import Vehicle3DOFParams, Vehicle5DOFParams

    if vehicle == "3dof":
        base, axes = Vehicle3DOFParams(), {"h0": np.linspace(0.006, 0.04, n), "g0": np.linspace(0.008, 0.025, n)}
    else:
        base, axes = Vehicle5DOFParams(), {"z0": np.linspace(0.006, 0.03, n), "y0": np.linspace(0.006, 0.02, n)}
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        analyse_grid(base, axes)
        times.append(time.perf_counter() - start)
    seconds = float(statistics.median(times))
    return {"points": n * n, "seconds": seconds, "analyses_per_s": n * n / seconds}


STARTUP = (
    "import time; t0 = time.perf_counter(); import gymnasium as gym, maglev_env; "
    "env = gym.make({env_id!r}); env.reset(seed=0); env.step(env.action_space.sample()); "
    "print(time.perf_counter() - t0)"
)


def startup_seconds(env_id: str = "Maglev5DOF-v0") -> dict[str, float]:
    """``import maglev_env`` + ``make`` + first step in fresh interpreters: cold (an empty numba compile cache,
    so the compiled kernels are built) and warm (the cache the cold run filled); wall time of the whole
    subprocess and of the part inside it."""
    code = STARTUP.format(env_id=env_id)
    with tempfile.TemporaryDirectory() as cache:
        environ = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = {}
        for label in ("cold", "warm"):
            start = time.perf_counter()
            result = subprocess.run(
                [sys.executable, "-c", code], env=environ, capture_output=True, text=True, check=True
            )
            out[f"{label}_process_s"] = time.perf_counter() - start
            out[f"{label}_in_process_s"] = float(result.stdout.strip().splitlines()[-1])
    return out


def ppo_env_share(env_id: str, timesteps: int, num_envs: int = 16) -> dict[str, float]:
    """Fraction of a short SB3 PPO run's wall time spent stepping the environment."""
    import torch
    from stable_baselines3 import PPO

    from maglev_env.envs.sb3 import SB3VecEnv

    torch.set_num_threads(1)
    venv = SB3VecEnv(
        gym.make_vec(
            env_id,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
        )
    )
    spent = [0.0]
    step_wait = venv.step_wait

    def timed_step_wait():
        start = time.perf_counter()
        result = step_wait()
        spent[0] += time.perf_counter() - start
        return result

    venv.step_wait = timed_step_wait  # type: ignore[method-assign]
    model = PPO("MlpPolicy", venv, n_steps=max(timesteps // (2 * num_envs), 8), batch_size=64, seed=0, device="cpu")
    spent[0] = 0.0
    start = time.perf_counter()
    model.learn(timesteps)
    total = time.perf_counter() - start
    return {
        "timesteps": timesteps,
        "wall_s": total,
        "env_s": spent[0],
        "env_share": spent[0] / total,
        "torch_threads": 1,  # the training default (configs' torch_threads); more threads slow small MLPs here
    }


ACCURACY_BUDGET = 1.0e-4
"""Largest error (observation units) of a seeded episode against the fine reference that the default
substeps of an id may make."""
REFERENCE_SUBSTEPS = 100


def episode_observations(env_id: str, substeps: int, seed: int, scale: float = 0.3) -> np.ndarray:
    """Observations ``(T, n_obs)`` (float64) of one seeded episode of ``env_id`` stepped with ``substeps``
    RK4 steps per agent step, under seeded uniform random actions of ``scale`` times full scale (the same
    actions for every ``substeps``), until it ends (terminates or is truncated)."""
    env = gym.make(env_id, substeps=substeps)
    observation, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [observation.astype(float)]
    done = False
    while not done:
        action = (scale * rng.uniform(-1.0, 1.0, env.action_space.shape)).astype(np.float32)
        observation, _, terminated, truncated, _ = env.step(action)
        out.append(observation.astype(float))
        done = terminated or truncated
    env.close()
    return np.array(out)


def accuracy_budget(
    env_ids: tuple[str, ...] | None = None,
    substeps: tuple[int, ...] = tuple(range(1, 13)),
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4),
    log: Callable[[str], None] = lambda text: None,
) -> dict[str, Any]:
    """Per id and number of substeps: the largest difference of the observations of whole seeded episodes
    (random actions, actuators moving) from the same episodes at :data:`REFERENCE_SUBSTEPS`, over ``seeds``
    (infinite where an episode ends at another step than the reference's), and the fewest substeps within
    :data:`ACCURACY_BUDGET`; beside the registered default."""
    out: dict[str, Any] = {"budget": ACCURACY_BUDGET, "reference_substeps": REFERENCE_SUBSTEPS, "seeds": list(seeds)}
    ids: dict[str, Any] = {}
    for env_id in env_ids or tuple(sorted(maglev_env.ENV_IDS)):
        log(f"accuracy: {env_id}")
        references = [episode_observations(env_id, REFERENCE_SUBSTEPS, seed) for seed in seeds]
        errors = {}
        for n in substeps:
            worst = 0.0
            for seed, reference in zip(seeds, references, strict=True):
                got = episode_observations(env_id, n, seed)
                worst = max(worst, float(np.abs(got - reference).max()) if got.shape == reference.shape else np.inf)
            errors[str(n)] = worst
        within = [n for n in substeps if errors[str(n)] <= ACCURACY_BUDGET]
        ids[env_id] = {
            "error": errors,
            "episode_steps": [len(r) - 1 for r in references],
            "fewest_within_budget": within[0] if within else None,
            "default_substeps": gym.spec(env_id).kwargs.get("substeps", TaskConfig().substeps),
        }
    out["ids"] = ids
    return out


def accuracy_table(document: dict[str, Any]) -> str:
    """The accuracy budget as text: error per substeps, the fewest within budget and the default."""
    counts = list(next(iter(document["ids"].values()))["error"])
    lines = [
        f"accuracy: max |obs - obs_ref| over whole seeded episodes (seeds {document['seeds']}, random actions at "
        f"0.3 of full scale), reference {document['reference_substeps']} substeps; budget "
        f"{document['budget']:g} observation units",
        f"  {'substeps':<26}" + "".join(f"{n:>9}" for n in counts) + "   fewest  default",
    ]
    for env_id, row in document["ids"].items():
        cells = "".join(f"{e:>9.1e}" if np.isfinite(e) else f"{'ends':>9}" for e in row["error"].values())
        fewest = row["fewest_within_budget"]
        lines.append(f"  {env_id:<26}{cells}   {'-' if fewest is None else fewest:>6}  {row['default_substeps']:>7}")
    return "\n".join(lines)


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    """Every measurement of the benchmark; the document ``--json`` prints."""
    plan = Plan.make(quick)
    log = (lambda text: print(text, file=sys.stderr, flush=True)) if progress else (lambda text: None)
    document: dict[str, Any] = {"machine": machine(), "quick": quick, "plan": plan.__dict__}
    maglev_ids = sorted(maglev_env.ENV_IDS)

    single = {}
    for env_id in (*maglev_ids, *reference_ids()):
        log(f"single env: {env_id}")
        single[env_id] = single_env_rate(env_id, plan.single_steps, plan.repeats)
    pendulum = single["Pendulum-v1"]
    document["single_env"] = {
        "steps_per_s": single,
        "ratio_to_pendulum": {k: v / pendulum for k, v in single.items()},
    }

    vector: dict[str, Any] = {}
    for env_id in ("Maglev5DOF-v0", "Maglev3DOF-v0", "CartPole-v1"):
        rows = {}
        for n in plan.vector_sizes:
            log(f"vector env: {env_id}, N = {n}")
            steps = max(2, plan.vector_steps if n >= 256 else 4 * plan.vector_steps)
            native = vector_env_rate(env_id, n, steps, plan.repeats, "vector_entry_point")
            row = {"native": native}
            if env_id != "CartPole-v1":
                sync_n = min(n, plan.sync_max)
                # SyncVectorEnv steps its sub-envs one after another, so its throughput does not grow with N;
                # above sync_max it is measured at sync_max (building thousands of single envs takes minutes).
                row["sync"] = vector_env_rate(env_id, sync_n, max(2, 512 // sync_n), plan.repeats, "sync")
                row["sync_measured_at"] = sync_n
                row["native_over_sync"] = native / row["sync"]
            rows[str(n)] = row
        vector[env_id] = rows
    largest = max(plan.vector_sizes)
    log(f"memory: Maglev5DOF-v0, N = {largest}")
    document["vector_env"] = {
        "env_steps_per_s": vector,
        "memory_mb": {"Maglev5DOF-v0": {str(largest): vector_memory_mb("Maglev5DOF-v0", largest)}},
    }

    grids = {}
    for vehicle in ("3dof", "5dof"):
        log(f"stability map: {vehicle}, {plan.grid} x {plan.grid}")
        grids[vehicle] = grid_rate(vehicle, plan.grid, 1)
    document["stability_map"] = grids

    log("start-up: fresh interpreters")
    document["startup"] = startup_seconds()
    log("PPO: environment share of wall time")
    document["ppo"] = ppo_env_share("Maglev5DOF-v0", plan.ppo_timesteps)
    document["targets"] = judge(document)
    return document


def judge(document: dict[str, Any]) -> dict[str, Any]:
    """The targets against the figures of this run (``None`` where the run did not measure it)."""
    single = document["single_env"]["ratio_to_pendulum"]
    vector = document["vector_env"]["env_steps_per_s"]["Maglev5DOF-v0"]
    at_4096 = vector.get("4096")
    memory = document["vector_env"]["memory_mb"]["Maglev5DOF-v0"].get("4096")
    return {
        "single_5dof_vs_pendulum >= 1": single["Maglev5DOF-v0"],
        "single_3dof_vs_pendulum >= 1": single["Maglev3DOF-v0"],
        "vector_5dof_4096 >= 3e5 env-steps/s": at_4096["native"] if at_4096 else None,
        "memory_5dof_4096 < 200 MB": memory,
        "warm_start <= 1.0 s": document["startup"]["warm_process_s"],
        "cold_start <= 10 s": document["startup"]["cold_process_s"],
        "ppo_env_share < 0.05": document["ppo"]["env_share"],
    }


def table(document: dict[str, Any]) -> str:
    """The human-readable report."""
    m = document["machine"]
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores; " + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
    ]
    lines.append("\nsingle env (gymnasium.make, random actions), steps/s and ratio to Pendulum-v1:")
    for env_id, rate in document["single_env"]["steps_per_s"].items():
        lines.append(f"  {env_id:<26} {rate:>12,.0f}   {document['single_env']['ratio_to_pendulum'][env_id]:>8.4f}x")
    lines.append("\nvector env, total env-steps/s (native; SyncVectorEnv over the single env; ratio):")
    for env_id, rows in document["vector_env"]["env_steps_per_s"].items():
        for n, row in rows.items():
            sync = (
                f"{row['sync']:>12,.0f} (at N={row['sync_measured_at']})  {row['native_over_sync']:>7.1f}x"
                if "sync" in row
                else ""
            )
            lines.append(f"  {env_id:<16} N={n:>5} {row['native']:>12,.0f}   {sync}")
    for env_id, sizes in document["vector_env"]["memory_mb"].items():
        for n, mb in sizes.items():
            lines.append(f"  peak traced memory {env_id} N={n}: {mb:.1f} MB")
    lines.append("\nstability map (equilibrium + linearisation + eigenvalues + classification):")
    for vehicle, g in document["stability_map"].items():
        lines.append(f"  {vehicle}: {g['points']} points in {g['seconds']:.2f} s = {g['analyses_per_s']:,.0f} /s")
    s = document["startup"]
    lines.append(
        f"\nstart-up (import + make + first step, fresh process): cold {s['cold_process_s']:.2f} s, "
        f"warm {s['warm_process_s']:.2f} s"
    )
    p = document["ppo"]
    lines.append(f"PPO ({p['timesteps']} steps): environment {p['env_share']:.0%} of {p['wall_s']:.1f} s")
    lines.append("\ntargets (figures of this run):")
    for name, value in document["targets"].items():
        lines.append(f"  {name:<40} {'-' if value is None else f'{value:,.4g}'}")
    return "\n".join(lines)


SCALE_OVERHEAD_SHARE = 0.05
"""The chunk size the scale section recommends keeps the per-task overhead below this share of a chunk's work."""


def _noop(shared: Any, bounds: tuple[int, int]) -> int:
    """A task that does nothing (the per-task overhead of a backend)."""
    return bounds[0]


def _best_of(repeats: int, run: Callable[[], Any]) -> float:
    """The shortest of ``repeats`` wall times of ``run()`` (s): the first also pays for loading and warming up."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def scale_benchmark(points: int = 100_000, quick: bool = False, address: str | None = None, log: Any = None) -> dict:
    """Map throughput in this process and on Ray (local, or the cluster at ``address``) at ``points`` operating
    points of the 3-DOF vehicle, the per-task overhead of Ray (empty tasks) and the chunk size that keeps it
    under :data:`SCALE_OVERHEAD_SHARE` of a chunk's work; and a closed-loop map's rate (scheduled LQR)."""
    from maglev_env.control.loop_map import LOOP_CHUNK, closed_loop_map, loop_design
    from maglev_env.diagnostics.sweeps import MAP_CHUNK, analyse_grid
    from maglev_env.params import Vehicle3DOFParams
    from maglev_env.scale import Backend, Scale, chunk_bounds, ensure_ray, run_chunks

    log = log or (lambda text: None)
    points = 2_000 if quick else points
    side = round(float(np.sqrt(points)))
    base = Vehicle3DOFParams(zeta=0.01)
    axes = {"h0": np.linspace(0.006, 0.04, side), "speed": np.linspace(10.0, 60.0, int(np.ceil(points / side)))}
    n = side * axes["speed"].size
    analyse_grid(base, {"h0": axes["h0"][:8]})  # (compiled and cached before anything is timed)
    log(f"scale: local map of {n} points")
    local_s = _best_of(2, lambda: analyse_grid(base, axes))
    per_point = local_s / n

    backend = Backend("ray", address)
    start = time.perf_counter()
    ray = ensure_ray(address)
    connect_s = time.perf_counter() - start
    workers = int(ray.cluster_resources().get("CPU", 1))
    tasks = 20 if quick else 200
    warm = {"h0": axes["h0"][: 4 * workers]}
    analyse_grid(base, warm, scale=Scale(backend, chunk_size=4))  # (workers started, their kernels loaded)
    start = time.perf_counter()
    run_chunks(_noop, None, chunk_bounds(tasks, 1), backend)
    overhead_s = (time.perf_counter() - start) / tasks * workers  # (per task, on one worker's time line)
    chosen = int(np.ceil(overhead_s / (SCALE_OVERHEAD_SHARE * per_point)))
    sizes = sorted({max(chosen, 1), MAP_CHUNK, max(n // (2 * workers), 1)} | ({200} if quick else {500, 20_000}))
    on_ray = {}
    for size in sizes:
        log(f"scale: Ray map of {n} points in chunks of {size}")
        seconds = _best_of(
            1 if n >= 50_000 else 2, lambda size=size: analyse_grid(base, axes, scale=Scale(backend, size))
        )
        on_ray[str(size)] = {"seconds": seconds, "points_per_s": n / seconds, "over_local": local_s / seconds}
    loop_points = 200 if quick else 4_000
    loop_axes = {"h0": np.linspace(0.015, 0.035, 20), "speed": np.linspace(10.0, 60.0, loop_points // 20)}
    design = loop_design("lqr", base)
    log(f"scale: closed-loop map (scheduled LQR) of {loop_points} points, local and on Ray")
    loop_local = _best_of(2, lambda: closed_loop_map(base, loop_axes, design))
    loop_ray = _best_of(2, lambda: closed_loop_map(base, loop_axes, design, scale=Scale(backend)))
    return {
        "machine": machine(),
        "points": n,
        "ray_workers": workers,
        "ray_connect_s": connect_s,
        "local": {"seconds": local_s, "points_per_s": n / local_s},
        "ray": on_ray,
        "task_overhead_s": overhead_s,
        "chunk_for_overhead_share": {"share": SCALE_OVERHEAD_SHARE, "chunk": chosen, "default": MAP_CHUNK},
        "closed_loop": {
            "points": loop_points,
            "local_points_per_s": loop_points / loop_local,
            "ray_points_per_s": loop_points / loop_ray,
            "chunk": LOOP_CHUNK,
        },
    }


def scale_table(document: dict[str, Any]) -> str:
    """The scale section as text."""
    n, local = document["points"], document["local"]
    lines = [
        f"map of {n} operating points (3-DOF, equilibrium + linearisation + eigenvalues):",
        f"  local, one batch          {local['seconds']:>8.2f} s   {local['points_per_s']:>10,.0f} points/s",
    ]
    for size, row in document["ray"].items():
        lines.append(
            f"  Ray, chunks of {int(size):>6}     {row['seconds']:>8.2f} s   {row['points_per_s']:>10,.0f} points/s"
            f"   {row['over_local']:.2f}x local"
        )
    chunk = document["chunk_for_overhead_share"]
    lines += [
        f"Ray: {document['ray_workers']} workers, connect {document['ray_connect_s']:.2f} s, "
        f"per-task overhead {document['task_overhead_s'] * 1e3:.2f} ms",
        f"chunk keeping the overhead under {chunk['share']:.0%} of a chunk's work: {chunk['chunk']} points "
        f"(default {chunk['default']})",
    ]
    loop = document["closed_loop"]
    lines.append(
        f"closed-loop map (scheduled LQR, {loop['points']} points): local {loop['local_points_per_s']:,.0f} points/s, "
        f"Ray {loop['ray_points_per_s']:,.0f} points/s (chunks of {loop['chunk']})"
    )
    return "\n".join(lines)
