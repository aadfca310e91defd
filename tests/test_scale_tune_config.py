"""``maglev tune``'s configuration: searched keys and ranges are checked before any trial runs."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

from maglev_env.cli import main
from maglev_env.training.config import ConfigError, TrainConfig, TuneConfig, load_config
from maglev_env.training.tune import round_timesteps, trial_config

REPO = Path(__file__).resolve().parent.parent


def tune_file(tmp_path: Path, search: dict) -> Path:
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump({"name": "t", "search": search}))
    return path


@pytest.mark.parametrize(
    ("search", "message"),
    [
        ({"ppo.lerning_rate": {"kind": "uniform", "low": 0.1, "high": 0.2}}, "'ppo.lerning_rate' is not a key"),
        ({"seed": {"kind": "int", "low": 0, "high": 3}}, "'seed' is set by the tune itself"),
        ({"ppo.batch_size": {"kind": "int", "low": 1, "high": 64}}, "'ppo.batch_size' = 1 is not a valid"),
        ({"ppo.gamma": {"kind": "uniform", "low": 0.99, "high": 0.9}}, "a uniform range gives low < high"),
        ({"ppo.learning_rate": {"kind": "loguniform", "low": 0.0, "high": 0.1}}, "loguniform range needs low > 0"),
        ({"ppo.n_epochs": {"kind": "choice", "values": []}}, "a choice gives a non-empty 'values' list"),
    ],
)
def test_bad_searches_are_refused_naming_the_key(tmp_path, search, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_config(tune_file(tmp_path, search), TuneConfig)


def test_a_trial_config_is_the_base_with_the_searched_values():
    config = load_config(REPO / "configs" / "tune" / "maglev5dof-smoke.yaml", TuneConfig)
    values = {"ppo.learning_rate": 1e-3, "ppo.n_epochs": 3, "ppo.policy.net_arch": [64, 64]}
    trained = trial_config(config.train, values)
    assert (trained.ppo.learning_rate, trained.ppo.n_epochs, trained.ppo.policy.net_arch) == (1e-3, 3, [64, 64])
    assert trained.model_dump(exclude={"ppo"}) == config.train.model_dump(exclude={"ppo"})
    assert isinstance(trained, TrainConfig)
    assert [round_timesteps(1000, 3, r) for r in (1, 2, 3)] == [334, 667, 1000]


def test_tune_without_ray_names_the_extra(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SystemExit) as info:
        main(["tune", "--config", str(REPO / "configs" / "tune" / "maglev5dof-smoke.yaml"), "--out", str(tmp_path)])
    assert info.value.code == 2
    assert 'pip install -e ".[ray]"' in capsys.readouterr().err
