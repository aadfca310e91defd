"""Trained policies are loaded as data: the same model as stable-baselines3's own load, with nothing in the
file unpickled, and an entry that could only be unpickled refused by name."""

from __future__ import annotations

import base64
import contextlib
import json
import pathlib
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import maglev_env  # noqa: F401
from maglev_env.cli import main
from maglev_env.control.trained import UntrustedModelError, load_model

pytest.importorskip("stable_baselines3")
cloudpickle = pytest.importorskip("cloudpickle")


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, Path]:
    """A PPO (trained one rollout, a tanh policy with its own sizes) and a SAC model of Maglev3DOF-v0."""
    import torch
    from stable_baselines3 import PPO, SAC

    folder = tmp_path_factory.mktemp("models")
    env = gym.make("Maglev3DOF-v0", max_episode_steps=40)
    policy = {"net_arch": [16, 8], "activation_fn": torch.nn.Tanh, "log_std_init": -1.0}
    ppo = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=1, device="cpu", policy_kwargs=policy)
    ppo.learn(64)
    sac = SAC(
        "MlpPolicy", env, buffer_size=200, learning_starts=10, seed=1, device="cpu", policy_kwargs={"net_arch": [8]}
    )
    sac.learn(20)
    paths = {"ppo": folder / "ppo.zip", "sac": folder / "sac.zip"}
    ppo.save(paths["ppo"])
    sac.save(paths["sac"])
    return paths


def rewrite_record(source: Path, target: Path, change) -> Path:
    """A copy of a saved model with its JSON ``data`` record edited (the weights kept; ``target`` may be
    ``source``)."""
    with zipfile.ZipFile(source) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    change(data)
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(target, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    return target


def payload(marker: Path) -> str:
    """A cloudpickle that, when unpickled, makes the file ``marker`` (any code could run there)."""

    class Payload:
        def __reduce__(self):
            return (pathlib.Path.touch, (marker,))

    return base64.b64encode(cloudpickle.dumps(Payload())).decode()


@pytest.mark.parametrize("algorithm", ["ppo", "sac"])
def test_a_model_loaded_as_data_is_the_model_sb3_loads(saved, algorithm):
    """Weights, settings, spaces and schedules equal SB3's own load; so do its deterministic actions, bit for bit."""
    import stable_baselines3

    path = saved[algorithm]
    ours, theirs = load_model(path), getattr(stable_baselines3, algorithm.upper()).load(path, device="cpu")
    assert type(ours) is type(theirs) and type(ours.policy) is type(theirs.policy)
    for (name, a), (_, b) in zip(ours.policy.state_dict().items(), theirs.policy.state_dict().items(), strict=True):
        assert bool((a == b).all()), name
    settings = ["learning_rate", "gamma", "seed", "n_envs", "num_timesteps", "policy_kwargs", "batch_size"]
    settings += ["n_steps", "n_epochs", "gae_lambda", "ent_coef", "vf_coef"] if algorithm == "ppo" else ["tau"]
    for name in settings:
        assert getattr(ours, name) == getattr(theirs, name), name
    assert ours.observation_space == theirs.observation_space and ours.action_space == theirs.action_space
    assert ours.lr_schedule(0.3) == theirs.lr_schedule(0.3)
    if algorithm == "ppo":
        assert ours.clip_range(0.3) == theirs.clip_range(0.3) == 0.2
    else:
        assert ours.train_freq == theirs.train_freq
    observations = np.random.default_rng(0).uniform(-1, 1, (64, 6)).astype(np.float32)
    np.testing.assert_array_equal(
        ours.predict(observations, deterministic=True)[0], theirs.predict(observations, deterministic=True)[0]
    )


@pytest.mark.parametrize("entry", ["lr_schedule", "policy_class", "observation_space", "policy_kwargs"])
def test_maglev_evaluate_runs_no_code_from_a_model(saved, tmp_path, capsys, entry):
    """A pickled entry made to run code (here: touch a file) is rebuilt from its readable fields, never unpickled:
    ``maglev evaluate`` evaluates the model and the file is never made (SB3's own load makes it)."""
    from stable_baselines3 import PPO

    marker = tmp_path / "ran"
    evil = rewrite_record(
        saved["ppo"], tmp_path / "evil.zip", lambda d: d[entry].update({":serialized:": payload(marker)})
    )
    argv = ["evaluate", "--policy", str(evil), "--env", "Maglev3DOF-v0", "--episodes", "1", "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
    assert not marker.exists()
    with contextlib.suppress(Exception):  # (what the test guards against; the loaded entry may be unusable)
        PPO.load(evil, device="cpu")
    assert marker.exists()


def test_the_closed_loop_map_loads_a_policy_as_data(saved, tmp_path):
    """The closed-loop map of a trained policy loads it through the same loader (no code from the file)."""
    from maglev_env.control.loop_map import loop_design
    from maglev_env.params import Vehicle3DOFParams

    marker = tmp_path / "ran"
    evil = rewrite_record(
        saved["ppo"], tmp_path / "evil.zip", lambda d: d["clip_range"].update({":serialized:": payload(marker)})
    )
    design = loop_design(str(evil), Vehicle3DOFParams())
    assert design.policy == "ppo" and design.gain.shape == (4, 6)
    assert not marker.exists()


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        (lambda d: d.update({"extra": {":type:": "<class 'object'>", ":serialized:": "AA=="}}), "a pickled 'extra'"),
        (
            lambda d: d["lr_schedule"].update({"value_schedule": "LinearSchedule(start=0.001, end=0.0)"}),
            "'lr_schedule' is a schedule other than a constant",
        ),
        (
            lambda d: d["policy_class"].update({"__init__": "<function Evil.__init__ at 0x0>"}),
            "'policy_class' is a class other than",
        ),
        (
            lambda d: d["policy_kwargs"].update({"activation_fn": "<class 'evil.Activation'>"}),
            "an activation_fn \"<class 'evil.Activation'>\"",
        ),
        (lambda d: d["policy_kwargs"].update({"optimizer_class": "<class 'evil.Adam'>"}), "which is not data"),
        (lambda d: d["action_space"].update({":type:": "<class 'gymnasium.spaces.dict.Dict'>"}), "a Box is expected"),
        (lambda d: d["action_space"].update({"low": "[-1.2345678 -1. -1. -1.]"}), "written rounded (-1.2345678)"),
    ],
)
def test_an_entry_that_only_unpickling_could_restore_is_refused_by_name(saved, tmp_path, change, fragment):
    bad = rewrite_record(saved["ppo"], tmp_path / "bad.zip", change)
    with pytest.raises(UntrustedModelError) as info:
        load_model(bad)
    assert str(bad) in str(info.value) and fragment in str(info.value)


def test_a_model_of_another_algorithm_is_refused_where_one_is_needed(saved):
    with pytest.raises(ValueError, match=r"sac\.zip: a SAC model, where a PPO model is needed"):
        load_model(saved["sac"], algorithm="PPO")


@pytest.mark.parametrize("train_freq", [(4, "step"), (2, "episode"), (300, "step")])
def test_an_off_policy_models_training_frequency_is_read_without_running_its_pickle(tmp_path, train_freq):
    from stable_baselines3 import SAC

    env = gym.make("Maglev3DOF-v0")
    SAC("MlpPolicy", env, buffer_size=10, train_freq=train_freq, seed=0, device="cpu").save(tmp_path / "sac.zip")
    loaded = load_model(tmp_path / "sac.zip")
    assert (loaded.train_freq.frequency, loaded.train_freq.unit.value) == train_freq
    assert loaded.train_freq == SAC.load(tmp_path / "sac.zip", device="cpu").train_freq


def test_a_stable_baselines3_that_unpickles_its_weights_is_refused(saved, monkeypatch):
    import stable_baselines3

    monkeypatch.setattr(stable_baselines3, "__version__", "2.7.1")
    with pytest.raises(ValueError, match=r"needs stable-baselines3 >= 2\.8 \(this is 2\.7\.1"):
        load_model(saved["ppo"])
