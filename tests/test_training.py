"""Typed configs, PPO training with checkpoints and resume, and the train / compare command lines."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from maglev_env.cli import main
from maglev_env.configs import CompareConfig, ConfigError, TrainConfig, TuneConfig, load_config
from maglev_env.training.ppo import latest_checkpoint, summary_line, train

REPO = Path(__file__).resolve().parent.parent
SMOKE = {
    "name": "smoke",
    "env": {"id": "Maglev3DOF-v0", "kwargs": {}},
    "num_envs": 4,
    "total_timesteps": 256,
    "checkpoint_every": 128,
    "seed": 3,
    "ppo": {"n_steps": 32, "batch_size": 64, "n_epochs": 2},
    "tensorboard": True,
}


def write(path: Path, data: object) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("path", sorted((REPO / "configs").glob("*/*.yaml")), ids=lambda p: p.name)
def test_every_shipped_config_loads_and_its_environments_build(path):
    model = {"ppo": TrainConfig, "tune": TuneConfig}.get(path.parent.name, CompareConfig)
    config = load_config(path, model)
    config = config.train if model is TuneConfig else config
    gym.make(config.env.id, **config.env.kwargs)
    for spec in getattr(config, "scenarios", {}).values():
        gym.make(config.env.id, **{**config.env.kwargs, **spec.kwargs})


def test_config_loader_names_unknown_keys_and_bad_values(tmp_path):
    bad = write(tmp_path / "bad.yaml", {"name": "x", "ppo": {"lerning_rate": 1e-3}, "num_envs": 0})
    with pytest.raises(ConfigError) as info:
        load_config(bad, TrainConfig)
    message = str(info.value)
    assert "ppo.lerning_rate: unknown key" in message
    assert "num_envs: Input should be greater than or equal to 1" in message
    assert str(bad) in message
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml", TrainConfig)
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must be a mapping"):
        load_config(tmp_path / "list.yaml", TrainConfig)
    (tmp_path / "code.yaml").write_text("name: !!python/object/apply:os.system ['echo hacked']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(tmp_path / "code.yaml", TrainConfig)
    with pytest.raises(ConfigError, match=r"env\.id"):
        load_config(write(tmp_path / "id.yaml", {"env": {"id": "CartPole-v1"}}), TrainConfig)
    with pytest.raises(ConfigError, match="policies"):
        load_config(write(tmp_path / "p.yaml", {"policies": ["zero", "pid"]}), CompareConfig)
    with pytest.raises(ConfigError, match="would leave the output folder"):
        load_config(write(tmp_path / "dots.yaml", {"name": ".."}), TrainConfig)
    with pytest.raises(ConfigError, match="cannot be environment arguments"):
        load_config(write(tmp_path / "n.yaml", {"env": {"kwargs": {"num_envs": 4}}}), TrainConfig)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    run = train(TrainConfig.model_validate(SMOKE), out, progress=False, command=["test"])
    return run


def test_smoke_training_saves_everything_beside_the_model(smoke_run):
    run = smoke_run
    assert (run / "model.zip").is_file()
    assert yaml.safe_load((run / "config.yaml").read_text()) == TrainConfig.model_validate(SMOKE).model_dump(
        mode="json"
    )
    meta = json.loads((run / "meta.json").read_text())
    assert meta["seed"] == 3 and meta["versions"]["maglev_env"] and meta["command"] == ["test"]
    assert meta["sessions"][0]["to_timesteps"] == 256
    path, steps = latest_checkpoint(run)
    assert steps == 256 and path.name == "model_256.zip"
    assert (run / "checkpoints" / "model_128.zip").is_file()
    assert not list(run.rglob("*.tmp*"))
    assert list((run / "tensorboard").rglob("events.out.tfevents.*"))


def test_resume_continues_from_the_last_checkpoint(smoke_run, tmp_path):
    import shutil

    import torch
    from stable_baselines3 import PPO

    run = tmp_path / "smoke"
    shutil.copytree(smoke_run, run)  # the module fixture stays as trained
    trained = PPO.load(run / "model.zip", device="cpu")
    # Resuming to where the run already is trains nothing and writes nothing: the same weights.
    train(TrainConfig.model_validate(SMOKE), tmp_path, resume=run, progress=False)
    same = PPO.load(run / "model.zip", device="cpu")
    for a, b in zip(trained.policy.parameters(), same.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    assert same.num_timesteps == 256 and same._n_updates == trained._n_updates
    # Resuming further trains on from those weights: two more rollouts of 128 steps.
    train(TrainConfig.model_validate({**SMOKE, "total_timesteps": 512}), tmp_path, resume=run, progress=False)
    after = PPO.load(run / "model.zip", device="cpu")
    assert after.num_timesteps == 512 and after._n_updates == trained._n_updates + 2 * SMOKE["ppo"]["n_epochs"]
    assert latest_checkpoint(run)[1] == 512
    meta = json.loads((run / "meta.json").read_text())
    assert [s["from_timesteps"] for s in meta["sessions"]] == [0, 256]
    env = gym.make("Maglev3DOF-v0")
    action, _ = after.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))


def test_a_resumed_run_is_reproducible(smoke_run, tmp_path):
    """Two resumes of the same checkpoint train to the same weights (envs and torch seeded with seed +
    timesteps done)."""
    import shutil

    import torch
    from stable_baselines3 import PPO

    config = TrainConfig.model_validate({**SMOKE, "total_timesteps": 384})
    models = []
    for copy in ("a", "b"):
        shutil.copytree(smoke_run, tmp_path / copy)
        train(config, tmp_path, resume=tmp_path / copy, progress=False)
        models.append(PPO.load(tmp_path / copy / "model.zip", device="cpu"))
    for a, b in zip(models[0].policy.parameters(), models[1].policy.parameters(), strict=True):
        assert torch.equal(a, b)
    meta = json.loads((tmp_path / "a" / "meta.json").read_text())
    assert [s["seed"] for s in meta["sessions"]] == [3, 3 + 256]


def test_overwrite_starts_the_run_folder_again(tmp_path):
    run = train(TrainConfig.model_validate(SMOKE), tmp_path, progress=False)
    train(TrainConfig.model_validate({**SMOKE, "total_timesteps": 128}), tmp_path, overwrite=True, progress=False)
    assert sorted(p.name for p in (run / "checkpoints").glob("*.zip")) == ["model_128.zip"]
    assert len(list((run / "tensorboard").iterdir())) == 1
    assert len(json.loads((run / "meta.json").read_text())["sessions"]) == 1


def test_checkpoints_hold_the_weights_of_their_timesteps(tmp_path):
    """A checkpoint interval that is not a multiple of the rollout (128 steps) still saves at rollout
    boundaries: each checkpoint's update count matches its timestep count."""
    from stable_baselines3 import PPO

    config = TrainConfig.model_validate({**SMOKE, "name": "odd", "checkpoint_every": 100, "total_timesteps": 384})
    run = train(config, tmp_path, progress=False)
    saved = sorted(run.glob("checkpoints/model_*.zip"), key=lambda p: int(p.stem.split("_")[1]))
    assert [p.name for p in saved] == ["model_128.zip", "model_256.zip", "model_384.zip"]
    for path in saved:
        model = PPO.load(path, device="cpu")
        assert model._n_updates == model.num_timesteps // 128 * SMOKE["ppo"]["n_epochs"]


def test_a_bad_config_leaves_no_run_folder(tmp_path):
    with pytest.raises(ValueError, match="bogus"):
        train(TrainConfig.model_validate({**SMOKE, "env": {"id": "Maglev3DOF-v0", "kwargs": {"bogus": 1}}}), tmp_path)
    with pytest.raises(ConfigError, match="batch_size"):
        train(TrainConfig.model_validate({**SMOKE, "ppo": {"n_steps": 32, "batch_size": 100}}), tmp_path)
    assert not (tmp_path / "smoke").exists()


def test_train_refuses_to_overwrite_a_run_silently(smoke_run, capsys):
    config = REPO / "configs" / "ppo" / "maglev5dof-demo.yaml"
    with pytest.raises(SystemExit) as info:
        main(["train", "--resume", str(smoke_run), "--config", str(config)])
    assert info.value.code == 2
    assert "--config" in capsys.readouterr().err
    with pytest.raises(ValueError, match="already holds a run"):
        train(TrainConfig.model_validate(SMOKE), smoke_run.parent, progress=False)


def test_compare_writes_report_json_and_plots(smoke_run, tmp_path):
    config = {
        "env": {"id": "Maglev3DOF-v0", "kwargs": {"max_episode_steps": 40}},
        "episodes": 3,
        "seed": 5,
        "policies": ["zero", "passive-damping", "lqr", "ppo"],
        "ppo_model": str(smoke_run / "model.zip"),
        "scenarios": {"nominal": {}, "noisy": {"kwargs": {"observation_noise": 0.01}}},
    }
    path = write(tmp_path / "compare.yaml", config)
    out = tmp_path / "compare"
    assert main(["compare", "--config", str(path), "--out", str(out), "--json"]) == 0

    def strict(constant):
        raise ValueError(f"results.json holds {constant}, which is not JSON")

    document = json.loads((out / "results.json").read_text(), parse_constant=strict)
    assert set(document["scenarios"]) == {"nominal", "noisy"}
    nominal = document["scenarios"]["nominal"]["policies"]
    assert set(nominal) == {"zero", "passive-damping", "lqr", "ppo"}
    assert nominal["lqr"]["closed_loop"]["stable"] is True
    assert nominal["zero"]["closed_loop"]["stable"] is False
    assert nominal["zero"]["closed_loop"]["gain_margin"] == {"low": None, "high": None}  # not stable at 1
    assert 0.0 <= nominal["lqr"]["closed_loop"]["gain_margin"]["low"] < 1.0
    assert document["config"]["seed"] == 5 and document["version"]
    targets = document["scenarios"]["nominal"]["targets"]
    assert targets["ppo_over_lqr_rms"] == pytest.approx(nominal["ppo"]["rms_scaled"] / nominal["lqr"]["rms_scaled"])
    report = (out / "report.md").read_text()
    assert "| LQR |" in report and "Scenario `noisy`" in report
    for name in ("histories_nominal.png", "metrics_noisy.png", "eigenvalues.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*.tmp"))


def test_training_logs_the_environments_metrics(tmp_path):
    """The env metrics of a run whose episodes end quickly (a tight envelope): their reward terms add up to the
    episode returns SB3's monitor records, failures are counted, and TensorBoard holds the tags."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    config = {
        **SMOKE,
        "name": "metrics",
        "total_timesteps": 1024,
        "env": {"id": "Maglev5DOF-v0", "kwargs": {"envelope": 0.11}},
    }
    run = train(TrainConfig.model_validate(config), tmp_path, progress=False, command=["test"])
    session = json.loads((run / "meta.json").read_text())["sessions"][-1]
    metrics = session["recent_env_metrics"]
    assert 0.0 < metrics["failure_rate"] <= 1.0
    terms = sum(metrics[f"reward_{t}"] for t in ("displacement", "velocity", "control", "failure"))
    assert terms == pytest.approx(session["recent_mean_episode_return"], rel=1e-5)
    assert metrics["reward_failure"] == pytest.approx(-100.0 * metrics["failure_rate"])
    assert metrics["cost"] >= 0.0 and 0.0 < metrics["rms_heave"] < 0.11
    line = summary_line(session)
    assert "trained to 1,024 steps" in line and f"failure rate {100 * metrics['failure_rate']:.3g} %" in line
    (events,) = (run / "tensorboard").rglob("events.out.tfevents.*")
    tags = EventAccumulator(str(events)).Reload().Tags()["scalars"]
    assert {"env/failure_rate", "env/reward_displacement", "env/cost", "env/rms_yaw"} <= set(tags)


def test_rl_zoo_hyperparameters_are_the_demo_configuration_for_every_id():
    """hyperparams/ppo.yml (for rl_zoo3) holds every registered id, with the demo run's PPO settings, for as
    many steps as the baselines page measured PPO with (the demo's, or longer where an id needs it); every
    id's SAC entry in hyperparams/sac.yml likewise trains as long as its measured SAC runs."""
    import json

    import maglev_env

    zoo = yaml.safe_load((REPO / "hyperparams" / "ppo.yml").read_text())
    demo = yaml.safe_load((REPO / "configs" / "ppo" / "maglev5dof-demo.yaml").read_text())
    measured = json.loads((REPO / "docs" / "baselines.json").read_text())["ids"]
    sac = yaml.safe_load((REPO / "hyperparams" / "sac.yml").read_text())
    assert sorted(zoo) == sorted(sac) == sorted(maglev_env.ENV_IDS)
    for env_id, entry in zoo.items():
        assert entry["n_envs"] == demo["num_envs"] and entry["n_timesteps"] >= demo["total_timesteps"]
        assert {run["timesteps"] for run in measured[env_id]["ppo"]} == {entry["n_timesteps"]}, env_id
        assert {run["timesteps"] for run in measured[env_id]["sac"]} == {sac[env_id]["n_timesteps"]}, env_id
        for key, value in demo["ppo"].items():
            if key != "policy":
                assert entry[key] == value, key
        policy = demo["ppo"]["policy"]
        assert policy["activation"] == "tanh"
        assert entry["policy_kwargs"] == (
            f"dict(net_arch={policy['net_arch']}, activation_fn=nn.Tanh, log_std_init={policy['log_std_init']})"
        )
