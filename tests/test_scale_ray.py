"""The Ray backend: the same maps and evaluations as the local one, a killed worker retried, a map resumed.

One local Ray (2 CPUs) for the module; every test here runs on one xdist worker (one Ray at a time).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from maglev_env.cli import main
from maglev_env.control.loop_map import closed_loop_map, loop_design
from maglev_env.diagnostics import sweeps
from maglev_env.diagnostics.sweeps import analyse_grid
from maglev_env.params import Vehicle3DOFParams
from maglev_env.scale import Backend, BackendError, Scale, chunk_bounds, run_chunks
from maglev_env.units import MM

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.xdist_group("ray")

BASE = Vehicle3DOFParams(zeta=0.01)
AXES = {"h0": np.array([7.0, 15.0, 25.0, 30.0]) * MM, "g0": np.array([25.0, 12.7]) * MM, "speed": [3.0, 36.0]}


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # (this module is not importable on workers)
    ray.init(num_cpus=2, include_dashboard=False, object_store_memory=100 * 1024**2, logging_level="ERROR")
    yield
    ray.shutdown()


RAY = Scale(Backend("ray"), chunk_size=3)


def assert_same_map(a: sweeps.StabilityMap, b: sweeps.StabilityMap) -> None:
    for name in ("values", "eigenvalues", "spectral_abscissa", "mode_kinds", "participation", "equilibrium_gaps"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert list(a.classification) == list(b.classification)


def test_the_same_map_on_both_backends():
    """Open loop over a grid with points of every kind (a divergence at h0 = 7 mm, g0 = 25 mm; no equilibrium at
    3 m/s), bit for bit; and the closed loop of scheduled LQR."""
    local = analyse_grid(BASE, AXES)
    on_ray = analyse_grid(BASE, AXES, scale=RAY)
    assert_same_map(local, on_ray)
    assert set(local.classification) == {"divergence", "flutter", "stable", "no_equilibrium"}
    design = loop_design("lqr", BASE)
    local_loop = closed_loop_map(BASE, AXES, design)
    ray_loop = closed_loop_map(BASE, AXES, design, scale=RAY)
    np.testing.assert_array_equal(local_loop.closed_loop_abscissa, ray_loop.closed_loop_abscissa)
    np.testing.assert_array_equal(local_loop.spectral_radius, ray_loop.spectral_radius)
    assert_same_map(local_loop.open_loop, ray_loop.open_loop)


def die_once(folder: str, bounds: tuple[int, int]) -> list[int]:
    """Kill this worker process at a chunk's first attempt; return its indices at the next."""
    attempts = sorted(Path(folder).glob(f"attempt-{bounds[0]}-*"))
    Path(folder, f"attempt-{bounds[0]}-{len(attempts)}").touch()
    if not attempts:
        os._exit(1)
    return list(range(*bounds))


def test_a_killed_worker_is_retried(tmp_path):
    results = run_chunks(die_once, str(tmp_path), chunk_bounds(5, 2), Backend("ray"))
    assert results == [[0, 1], [2, 3], [4]]
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"attempt-{s}-{k}" for s in (0, 2, 4) for k in (0, 1)]
    # Without retries the dead worker's chunk fails, and says so.
    with pytest.raises(BackendError, match="failed on Ray after 0 retries"):
        (tmp_path / "once").mkdir()
        run_chunks(die_once, str(tmp_path / "once"), [(7, 8)], Backend("ray", max_retries=0))


def fail_on(bounds: tuple[int, int], chunk: tuple[int, int]) -> int:
    if chunk == bounds:
        raise ValueError(f"chunk {chunk} is refused")
    return chunk[0]


def test_an_error_in_a_task_is_the_functions_own():
    with pytest.raises(ValueError, match=r"chunk \(2, 4\) is refused"):
        run_chunks(fail_on, (2, 4), chunk_bounds(6, 2), Backend("ray"))


def test_a_worker_of_other_sources_is_refused(monkeypatch):
    """This process's source digest made another's: every worker's result is refused, none merged."""
    from maglev_env import _jit

    monkeypatch.setattr(_jit, "PACKAGE_STAMP", b"other sources")
    with pytest.raises(BackendError, match=r"from other sources .* install the same code on every node"):
        run_chunks(fail_on, (9, 9), chunk_bounds(2, 1), Backend("ray"))


def test_an_interrupted_map_resumes_on_ray(tmp_path, capsys, monkeypatch):
    """A local map stopped after two of its chunks; the same command on Ray computes only the others and prints
    the map of one uninterrupted local run."""
    argv = ["map", "--sweep", "h0=10:30:2", "--sweep", "speed=30:40:10", "--json", "--chunk-size", "4"]
    assert main(argv) == 0
    expected = json.loads(capsys.readouterr().out)
    store = tmp_path / "chunks"
    real, computed = sweeps._map_chunk, []

    def interrupted(shared, bounds):
        if len(computed) == 2:
            raise KeyboardInterrupt
        computed.append(bounds)
        return real(shared, bounds)

    monkeypatch.setattr(sweeps, "_map_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        main([*argv, "--chunks", str(store)])
    monkeypatch.setattr(sweeps, "_map_chunk", real)
    assert sorted(p.name for p in store.glob("chunk-*.npz")) == ["chunk-000000.npz", "chunk-000001.npz"]
    assert sorted(p.name for p in store.glob("chunk-*.sha256")) == ["chunk-000000.sha256", "chunk-000001.sha256"]
    stamps = {p: p.stat().st_mtime_ns for p in store.glob("chunk-*")}
    assert main([*argv, "--chunks", str(store), "--backend", "ray"]) == 0
    assert json.loads(capsys.readouterr().out) == expected
    assert len(list(store.glob("chunk-*.npz"))) == len(list(store.glob("chunk-*.sha256"))) == 6  # 22 points by 4
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # the finished chunks were not computed again
    # Another job in the same folder is refused, not mixed in.
    with pytest.raises(SystemExit) as info:
        main(["map", "--sweep", "h0=10:30:4", "--json", "--chunk-size", "4", "--chunks", str(store)])
    assert info.value.code == 2
    assert "holds the chunks of another job" in capsys.readouterr().err


def test_the_same_evaluation_on_both_backends(capsys):
    argv = ["evaluate", "--policy", "lqr", "--env", "Maglev3DOF-v0", "--episodes", "5", "--seed", "7", "--json"]
    assert main(argv) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*argv, "--backend", "ray", "--chunk-size", "2"]) == 0
    assert json.loads(capsys.readouterr().out) == local


def test_the_same_robustness_on_both_backends():
    from maglev_env.scale.robustness import robustness

    randomize = {"h0": (0.020, 0.032)}
    local = robustness("zero", "Maglev3DOF-v0", randomize, 6, seed=2)
    on_ray = robustness("zero", "Maglev3DOF-v0", randomize, 6, seed=2, scale=Scale(Backend("ray"), chunk_size=4))
    assert json.dumps(on_ray, sort_keys=True) == json.dumps(local, sort_keys=True)


TUNE = {
    "name": "smoke",
    "train": {
        "name": "smoke",
        "env": {"id": "Maglev3DOF-v0"},
        "num_envs": 4,
        "total_timesteps": 256,
        "checkpoint_every": 128,
        "ppo": {"n_steps": 32, "batch_size": 64, "n_epochs": 2, "policy": {"net_arch": [8]}},
        "tensorboard": False,
    },
    "search": {"ppo.learning_rate": {"kind": "loguniform", "low": 1e-4, "high": 1e-2}},
    "trials": 2,
    "seeds": [0, 1],
    "rounds": 2,
    "eval_episodes": 2,
}


def test_a_smoke_tune_resumes_and_its_best_config_trains(tmp_path, capsys):
    """Two trials of two seeds: run folders per trial and seed, the best trial's values in best.yaml (a config
    ``maglev train`` takes as it is); run again, the finished tune is restored, nothing trained again."""
    from maglev_env.configs import TrainConfig, TuneConfig, load_config
    from maglev_env.training.tune import tune_ppo

    config = TuneConfig.model_validate(TUNE)
    document = tune_ppo(config, tmp_path, verbose=0)
    root = tmp_path / "smoke"
    assert len(document["trials"]) == 2 and document["errored"] == 0
    for trial in document["trials"]:
        for seed in (0, 1):
            run = Path(trial["runs"]) / f"seed-{seed}"
            assert (run / "model.zip").is_file() and (run / "meta.json").is_file()
            assert load_config(run / "config.yaml", TrainConfig, complete=True).seed == seed
    best = max(document["trials"], key=lambda t: (t["rounds"], t["mean_return"]))
    assert document["best"]["values"] == best["values"] and document["best"]["rounds"] == 2
    trained = load_config(root / "best.yaml", TrainConfig, complete=True)
    assert trained.ppo.learning_rate == best["values"]["ppo.learning_rate"] and trained.name == "smoke-best"
    models = {p: p.stat().st_mtime_ns for p in root.glob("trials/*/*/model.zip")}
    again = tune_ppo(config, tmp_path, verbose=0)
    assert again["best"] == document["best"] and {p: p.stat().st_mtime_ns for p in models} == models
    argv = ["train", "--config", str(root / "best.yaml"), "--out", str(tmp_path / "runs"), "--no-progress"]
    assert main([*argv, "--total-timesteps", "128"]) == 0
    assert (tmp_path / "runs" / "smoke-best" / "model.zip").is_file()
    changed = TuneConfig.model_validate({**TUNE, "trials": 3})
    with pytest.raises(ValueError, match="holds a tune of another configuration"):
        tune_ppo(changed, tmp_path, verbose=0)
