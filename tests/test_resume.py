"""``maglev train --resume``: a resume honours the run folder or refuses it, naming the file; it never
trains on settings other than its checkpoint's, and writes nothing it was not asked to."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest
import yaml
from test_trained_models import rewrite_record
from test_training import SMOKE as TRAINING_SMOKE

from maglev_env.cli import main
from maglev_env.configs import ConfigError, TrainConfig
from maglev_env.training.ppo import TRAINING_RECORD, train, training_settings

SMOKE = {**TRAINING_SMOKE, "tensorboard": False}


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished 256-step run (two rollouts of 4 x 32 steps), kept as trained: tests work on copies."""
    return train(TrainConfig.model_validate(SMOKE), tmp_path_factory.mktemp("runs"), progress=False)


@pytest.fixture
def run(trained, tmp_path) -> Path:
    copy = tmp_path / "smoke"
    shutil.copytree(trained, copy)
    return copy


def snapshot(folder: Path) -> dict[str, str]:
    """Every file in ``folder`` by relative path, with the SHA-256 of its bytes."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.rglob("*") if p.is_file()
    }


def edit_config(run: Path, change) -> None:
    document = yaml.safe_load((run / "config.yaml").read_text())
    change(document)
    (run / "config.yaml").write_text(yaml.safe_dump(document, sort_keys=False))


def refused(run: Path, capsys, *extra: str) -> str:
    """``maglev train --resume run``'s message, which must come with exit status 2 and leave the folder as it was."""
    before = snapshot(run)
    with pytest.raises(SystemExit) as info:
        main(["train", "--resume", str(run), "--no-progress", *extra])
    assert info.value.code == 2
    assert snapshot(run) == before
    return capsys.readouterr().err


def test_the_run_records_what_it_was_trained_with(trained):
    meta = json.loads((trained / "meta.json").read_text())
    assert meta[TRAINING_RECORD] == training_settings(TrainConfig.model_validate(SMOKE))
    assert meta[TRAINING_RECORD]["num_envs"] == 4 and meta[TRAINING_RECORD]["ppo"]["n_steps"] == 32


def test_an_empty_config_is_refused_and_left_empty(run, capsys):
    (run / "config.yaml").write_text("")
    message = refused(run, capsys, "--total-timesteps", "384")
    assert f"{run / 'config.yaml'}: empty" in message
    assert (run / "config.yaml").read_bytes() == b""


def test_a_config_missing_keys_is_refused(run, capsys):
    edit_config(run, lambda d: (d.pop("num_envs"), d["ppo"].pop("n_steps")))
    message = refused(run, capsys, "--total-timesteps", "384")
    assert "lacks the keys ['num_envs', 'ppo.n_steps']" in message


CHANGES = {
    "ppo.learning_rate": (lambda d: d["ppo"].update(learning_rate=1e-3), "is 0.001, trained with 0.0003"),
    "ppo.policy.net_arch": (lambda d: d["ppo"]["policy"].update(net_arch=[32]), "is [32], trained with [64, 64]"),
    "num_envs": (lambda d: d.update(num_envs=8), "is 8, trained with 4"),
    "seed": (lambda d: d.update(seed=4), "is 4, trained with 3"),
    "env.kwargs.observation_noise": (
        lambda d: d["env"]["kwargs"].update(observation_noise=0.01),
        "is 0.01, trained with unset",
    ),
}


@pytest.mark.parametrize(
    ("key", "recorded"),
    [(key, True) for key in CHANGES] + [(key, False) for key in CHANGES if not key.startswith("env.kwargs")],
)
def test_a_changed_training_key_is_refused_naming_it(run, capsys, key, recorded):
    """Against meta.json's record or, for a run that has none, the checkpoint's own hyperparameters and number
    of environments and meta.json's seed (the env arguments of such a run are known only from config.yaml)."""
    change, fragment = CHANGES[key]
    if not recorded:
        meta = json.loads((run / "meta.json").read_text())
        del meta[TRAINING_RECORD]
        (run / "meta.json").write_text(json.dumps(meta))
    edit_config(run, change)
    message = refused(run, capsys, "--total-timesteps", "384")
    assert f"{run / 'config.yaml'}: {key}" in message and fragment in message
    assert "only total_timesteps, checkpoint_every" in message


def test_a_changed_training_key_given_to_train_is_refused(run):
    config = TrainConfig.model_validate({**SMOKE, "total_timesteps": 384, "ppo": {**SMOKE["ppo"], "n_epochs": 3}})
    before = snapshot(run)
    with pytest.raises(ValueError, match=r"the configuration given: ppo\.n_epochs is 3, trained with 2"):
        train(config, resume=run, progress=False)
    assert snapshot(run) == before


def test_total_timesteps_may_change_in_config_yaml(run, capsys):
    """The edited file is honoured as it is (and not rewritten: its comment stays): 256 -> 384 trains one more
    rollout."""
    from stable_baselines3 import PPO

    edit_config(run, lambda d: d.update(total_timesteps=384))
    (run / "config.yaml").write_text("# resumed to 384 steps\n" + (run / "config.yaml").read_text())
    edited = (run / "config.yaml").read_bytes()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    assert "trained to 384 steps in" in capsys.readouterr().out  # (the session's summary line)
    assert PPO.load(run / "model.zip", device="cpu").num_timesteps == 384
    assert (run / "config.yaml").read_bytes() == edited
    session = json.loads((run / "meta.json").read_text())["sessions"][-1]
    assert (session["from_timesteps"], session["to_timesteps"]) == (256, 384)
    assert session["timesteps_per_s"] > 0


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("{bad", "not readable as JSON"),
        ("[256]", "a JSON list, not an object"),
        ('{"path": "model_256.zip"}', "'timesteps' is None, not a timestep count"),
        ('{"timesteps": "256", "path": "model_256.zip"}', "'timesteps' is '256', not a timestep count"),
        ('{"timesteps": 256, "path": "../model.zip"}', "'path' is '../model.zip', not a file name"),
        ('{"timesteps": 256, "path": "model_512.zip"}', "points at model_512.zip, which is missing"),
    ],
)
def test_a_malformed_latest_json_is_named(run, capsys, content, fragment):
    pointer = run / "checkpoints" / "latest.json"
    pointer.write_text(content)
    message = refused(run, capsys, "--total-timesteps", "384")
    assert str(pointer) in message and fragment in message


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("{bad", "not readable as JSON"),
        ('"meta"', "a JSON str, not an object"),
        ('{"sessions": 3}', "'sessions' must be a list of objects"),
        ('{"training_config": {"env": {}}}', "'training_config' must hold exactly ['env', 'num_envs', 'seed', 'ppo']"),
        (
            '{"training_config": {"env": {}, "num_envs": 0, "seed": 3, "ppo": {}}}',
            "'training_config' is not a valid record",
        ),
    ],
)
def test_a_malformed_meta_json_is_named(run, capsys, content, fragment):
    (run / "meta.json").write_text(content)
    message = refused(run, capsys, "--total-timesteps", "384")
    assert str(run / "meta.json") in message and fragment in message


def test_a_damaged_checkpoint_is_named(run, capsys):
    checkpoint = run / "checkpoints" / "model_256.zip"
    checkpoint.write_bytes(checkpoint.read_bytes()[:1000])
    message = refused(run, capsys, "--total-timesteps", "384")
    assert f"{checkpoint}: not a loadable PPO checkpoint" in message


def test_the_step_count_is_the_checkpoints_own(run, capsys):
    """latest.json claiming fewer steps than its checkpoint holds (once: trained 100 -> 640 instead of to 384,
    and a false steps/s) is refused, naming both counts."""
    pointer = run / "checkpoints" / "latest.json"
    pointer.write_text('{"timesteps": 100, "path": "model_256.zip"}')
    message = refused(run, capsys, "--total-timesteps", "384")
    assert f"{pointer}: says 100 timesteps, but model_256.zip holds 256" in message


@pytest.mark.parametrize("total", [None, "256", "200"])
def test_nothing_left_to_train_says_so_and_writes_nothing(run, capsys, total):
    before = snapshot(run)
    assert main(["train", "--resume", str(run), "--no-progress", *(["--total-timesteps", total] if total else [])]) == 0
    out = capsys.readouterr().out
    assert f"its checkpoint holds 256 timesteps of total_timesteps {total or 256}: nothing to train" in out
    assert "trained to" not in out  # (no summary of an earlier session)
    assert snapshot(run) == before


def test_nothing_left_to_train_still_writes_a_missing_final_model(run, capsys):
    """A run stopped between its last checkpoint and model.zip: the checkpoint is the final model."""
    final = (run / "model.zip").read_bytes()
    (run / "model.zip").unlink()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    assert "wrote its missing model.zip" in capsys.readouterr().out
    from stable_baselines3 import PPO

    got, want = PPO.load(run / "model.zip", device="cpu"), PPO.load(run / "checkpoints" / "model_256.zip")
    assert got.num_timesteps == 256 and len(final) > 0
    for a, b in zip(got.policy.parameters(), want.policy.parameters(), strict=True):
        assert bool((a == b).all())


def test_a_run_without_a_record_gets_one_from_its_checkpoint(run):
    meta = json.loads((run / "meta.json").read_text())
    recorded = meta.pop(TRAINING_RECORD)
    (run / "meta.json").write_text(json.dumps(meta))
    train(TrainConfig.model_validate({**SMOKE, "total_timesteps": 384}), resume=run, progress=False)
    assert json.loads((run / "meta.json").read_text())[TRAINING_RECORD] == recorded


def test_load_run_config_is_strict_where_load_config_is_not(run):
    from maglev_env.configs import load_config
    from maglev_env.training.ppo import load_run_config

    (run / "config.yaml").write_text("num_envs: 4\n")
    assert load_config(run / "config.yaml", TrainConfig).num_envs == 4  # (a --config may rely on defaults)
    with pytest.raises(ConfigError, match=r"lacks the keys \['name', 'env', 'total_timesteps'"):
        load_run_config(run)


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("n_steps", 16, "ppo.n_steps is 16 in it, 32 in meta.json"),
        ("ent_coef", 0.5, "ppo.ent_coef is 0.5 in it, 0.0 in meta.json"),
        ("learning_rate", 0.01, "ppo.learning_rate is 0.01 in it, 0.0003 in meta.json"),
        ("n_envs", 8, "num_envs is 8 in it, 4 in meta.json"),
        ("seed", 11, "seed is 11 in it, 3 in meta.json"),
        ("clip_range_vf", 0.001, "clip_range_vf is 0.001 in it, None in a run of meta.json's settings"),
        ("sde_sample_freq", 7, "sde_sample_freq is 7 in it, -1 in a run of meta.json's settings"),
    ],
)
def test_a_checkpoint_edited_away_from_its_record_is_refused_naming_both(run, capsys, key, value, expected):
    """The checkpoint's own hyperparameters, env count and seed must be those the run recorded: one edited inside
    model_256.zip (or copied in from another run) would otherwise train on with its own while config.yaml and
    meta.json say otherwise."""
    checkpoint = run / "checkpoints" / "model_256.zip"
    rewrite_record(checkpoint, checkpoint, lambda data: data.update({key: value}))
    message = refused(run, capsys, "--total-timesteps", "384")
    assert str(checkpoint) in message and expected in message


def test_a_checkpoint_of_another_run_is_refused(run, tmp_path, capsys):
    other = train(TrainConfig.model_validate({**SMOKE, "seed": 4, "name": "other"}), tmp_path / "o", progress=False)
    shutil.copy(other / "checkpoints" / "model_256.zip", run / "checkpoints" / "model_256.zip")
    assert "seed is 4 in it, 3 in meta.json" in refused(run, capsys, "--total-timesteps", "384")


def test_a_resume_runs_no_code_from_its_checkpoint(run, tmp_path, capsys):
    """A pickled entry of the checkpoint's record (here its lr_schedule, made to touch a file when unpickled) is
    rebuilt from the readable fields, never unpickled: the resume trains and the file is never made."""
    import base64
    import pathlib

    import cloudpickle

    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (pathlib.Path.touch, (marker,))

    payload = base64.b64encode(cloudpickle.dumps(Payload())).decode()
    checkpoint = run / "checkpoints" / "model_256.zip"
    rewrite_record(checkpoint, checkpoint, lambda data: data["lr_schedule"].update({":serialized:": payload}))
    assert main(["train", "--resume", str(run), "--no-progress", "--total-timesteps", "384"]) == 0
    assert not marker.exists()
    from stable_baselines3 import PPO

    PPO.load(checkpoint, device="cpu")  # (what SB3's own load does with it: the test can fail)
    assert marker.exists()


def test_a_resume_leaves_the_checkpoint_it_starts_from_as_it_was(run):
    """The resumed session checkpoints at the next multiple of checkpoint_every (384), not again at its start."""
    before = snapshot(run / "checkpoints")
    train(TrainConfig.model_validate({**SMOKE, "total_timesteps": 384}), resume=run, progress=False)
    after = snapshot(run / "checkpoints")
    assert {name: after[name] for name in before if name != "latest.json"} == {
        name: digest for name, digest in before.items() if name != "latest.json"
    }
    assert "model_384.zip" in after


def test_a_checkpoint_with_network_arguments_of_its_own_is_refused(run, capsys):
    """A network argument the run's settings do not give (here the optimiser's) is a setting of its own too."""
    checkpoint = run / "checkpoints" / "model_256.zip"
    rewrite_record(
        checkpoint, checkpoint, lambda data: data["policy_kwargs"].update({"optimizer_kwargs": {"eps": 0.5}})
    )
    message = refused(run, capsys, "--total-timesteps", "384")
    assert "policy_kwargs is {" in message and "'optimizer_kwargs': {'eps': 0.5}" in message


def test_train_checks_the_name_of_a_config_made_in_code(tmp_path):
    """The run folder's name is checked before any path is built (with --overwrite a bad one would delete there)."""
    config = TrainConfig.model_validate(SMOKE).model_copy(update={"name": "../escaped"})
    (tmp_path / "escaped").mkdir()
    (tmp_path / "escaped" / "keep.txt").write_text("mine")
    with pytest.raises(ConfigError, match="would leave the output folder"):
        train(config, tmp_path / "out", overwrite=True, progress=False)
    assert (tmp_path / "escaped" / "keep.txt").read_text() == "mine" and not (tmp_path / "out").exists()
