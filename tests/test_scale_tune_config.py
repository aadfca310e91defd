"""``maglev tune``'s configuration: searched keys and ranges are checked before any trial runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from maglev_env.cli import main
from maglev_env.configs import ConfigError, TrainConfig, TuneConfig, load_config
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


def _tree(root: Path, skip: Path) -> set[str]:
    """Every path under ``root`` outside ``skip`` (what a command may not touch)."""
    return {str(p.relative_to(root)) for p in root.rglob("*") if skip not in (p, *p.parents)}


@pytest.mark.parametrize("name", ["..", ".", "", "a/b", "../escaped", "x/../../../escaped", "a\\b", "a b"])
def test_a_tune_name_that_is_not_one_folder_name_is_refused(monkeypatch, capsys, tmp_path, name):
    monkeypatch.setitem(sys.modules, "ray", None)  # (were the name accepted, no Ray: nothing would be run)
    out = tmp_path / "parent" / "out"
    out.mkdir(parents=True)
    (tmp_path / "parent" / "ray").mkdir()  # (what a tune named '..' would have deleted)
    config = tmp_path / "tune.yaml"
    config.write_text(yaml.safe_dump({"name": name, "search": {"ppo.n_epochs": {"kind": "int", "low": 2, "high": 3}}}))
    before = _tree(tmp_path, out)
    with pytest.raises(SystemExit) as info:
        main(["tune", "--config", str(config), "--out", str(out)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert str(config) in err and "name:" in err and "letters, digits" in err, err
    assert _tree(tmp_path, out) == before and list(out.iterdir()) == []


def test_every_name_under_out_follows_one_rule(tmp_path):
    for model, document in [
        (TrainConfig, {"name": "a/../b"}),
        (TrainConfig, {"name": "..."}),
        (TuneConfig, {"name": "..", "search": {"ppo.n_epochs": {"kind": "int", "low": 2, "high": 3}}}),
        (TuneConfig, {"train": {"name": ".."}, "search": {"ppo.n_epochs": {"kind": "int", "low": 2, "high": 3}}}),
    ]:
        path = tmp_path / "c.yaml"
        path.write_text(yaml.safe_dump(document))
        with pytest.raises(ConfigError, match=r"would leave the output folder \(--out\); allowed: 1 to 100 letters"):
            load_config(path, model)
    assert TrainConfig(name="run-1.a_b").name == "run-1.a_b"
    for name in ("", "a b", "caf\u00e9", "n" * 101, "a:b"):
        with pytest.raises(ValueError, match="cannot be a file or folder name under --out; allowed: 1 to 100 letters"):
            TrainConfig(name=name)
    with pytest.raises(ValueError, match="at most 95 characters"):
        TuneConfig(name="n" * 96, search={"ppo.n_epochs": {"kind": "int", "low": 2, "high": 3}})


BOMB = "env:\n  kwargs:\n    a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
    f"    {chr(c + 1)}: &{chr(c + 1)} [{','.join([f'*{chr(c)}'] * 9)}]\n" for c in range(ord("a"), ord("i"))
)
"""A billion laughs: 9 ** 9 strings from 9 levels of 9 aliases in under 650 bytes, where a training config takes
any value (the environment's arguments)."""

LONG_STRING_ALIASES = "env:\n  kwargs:\n    s: &s " + "x" * 200_000 + "\n    t: [" + ", ".join(["*s"] * 99) + "]\n"
"""A 200 kB string and 99 aliases of it: 20 MB once expanded, in a file under the size limit."""

BOUNDED_LOAD = """
import resource, sys, time
from maglev_env.configs import ConfigError, TrainConfig, dump_config, load_config
with open("/proc/self/status") as status:
    used = next(int(line.split()[1]) for line in status if line.startswith("VmSize")) * 1024
resource.setrlimit(resource.RLIMIT_AS, (used + 512 * 2**20, resource.RLIM_INFINITY))
start = time.perf_counter()
try:
    config = load_config(sys.argv[1], TrainConfig)
except ConfigError as exc:
    print(f"{time.perf_counter() - start:.3f}", exc, sep="\\n")
else:
    print(f"{time.perf_counter() - start:.3f}", "accepted", sep="\\n")
    dump_config(config)  # (what maglev train writes next)
"""
"""Load a config (and, accepted, dump it as ``maglev train`` does) in a process of 512 MiB more address space
than its imports take: a config that expands past that fails there, not on the machine."""


@pytest.mark.parametrize(
    ("document", "message"),
    [
        (BOMB, "more than 10000 values with its aliases (*name) expanded"),
        ("x: &x 1\na: [" + ", ".join(["*x"] * 101) + "]\n", "more than 100 aliases"),
        ("a: &a [*a]\n", "a recursive structure"),
        ("a: " + "[" * 60 + "]" * 60 + "\n", "nested more than 50 deep"),
        ("seed: " + "9" * 5000 + "\n", "a value that cannot be read"),
        (LONG_STRING_ALIASES, "more than 10000 values with its aliases"),
        ("seed: 1\nnum_envs: 4\nseed: 2\n", "the key 'seed' is given twice"),
    ],
)
def test_a_yaml_bomb_is_refused_fast_in_bounded_memory(tmp_path, document, message):
    path = tmp_path / "bomb.yaml"
    path.write_text(document)
    assert len(BOMB) < 650
    run = subprocess.run(
        [sys.executable, "-c", BOUNDED_LOAD, str(path)], capture_output=True, text=True, timeout=60, check=False
    )
    assert run.returncode == 0, run.stderr[-2000:]
    elapsed, text = run.stdout.split("\n", 1)
    assert float(elapsed) < 1.0
    assert str(path) in text and message in text, text


def test_a_config_file_is_size_limited_and_utf8(tmp_path):
    big, latin = tmp_path / "big.yaml", tmp_path / "latin.yaml"
    big.write_text("# " + "x" * 300_000 + "\n")
    latin.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(ConfigError, match="larger than 256 KiB"):
        load_config(big, TrainConfig)
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        load_config(latin, TrainConfig)
