"""``maglev robustness``: randomised vehicles, one seeded episode each, failure rate and RMS with intervals."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

from maglev_env.cli import main
from maglev_env.evaluation.rollout import evaluate
from maglev_env.scale.robustness import robustness, wilson_interval

RANDOMIZE = {"h0": (0.020, 0.032), "zeta": (0.0, 0.02)}


@pytest.fixture(scope="module")
def document():
    return robustness("lqr", "Maglev3DOF-v0", RANDOMIZE, 12, seed=5)


def test_samples_are_the_envs_own_draws_and_episodes(document):
    """Sample i is the single env reset with seed 5 + i (its parameters), and the evaluation's episode i."""
    drawn = document["per_sample"]["parameters"]
    for i in (0, 7, 11):
        _, info = gym.make("Maglev3DOF-v0", randomize=RANDOMIZE).reset(seed=5 + i)
        assert drawn["h0"][i] == info["param/h0"] and drawn["zeta"][i] == info["param/zeta"]
    assert len(set(drawn["h0"])) == 12 and all(0.020 <= h <= 0.032 for h in drawn["h0"])
    evaluation = evaluate("lqr", "Maglev3DOF-v0", 12, 5, {"randomize": RANDOMIZE})
    summary = evaluation.summary()
    assert document["failure_rate"] == summary["failure_rate"] and document["failures"] == summary["failures"]
    per_episode = np.sqrt(np.nanmean(evaluation.scaled**2, axis=(1, 2)))
    np.testing.assert_array_equal(document["per_sample"]["scaled_rms"], per_episode)
    survived = [f is None for f in evaluation.failures]
    assert document["scaled_rms"]["mean"] == pytest.approx(per_episode[survived].mean(), rel=1e-12)
    low, high = document["scaled_rms"]["ci"]
    assert low < document["scaled_rms"]["mean"] < high


def test_wilson_interval_is_the_textbook_formula():
    """(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), z = 1.959964 (95 %)."""
    z = 1.959963984540054
    for k, n in ((0, 20), (3, 40), (40, 40)):
        p = k / n
        centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        expected = ((centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n))
        assert wilson_interval(k, n) == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_cli_robustness_writes_json_and_histogram(tmp_path, capsys):
    out = tmp_path / "rob"
    argv = ["robustness", "--policy", "lqr", "--env", "Maglev3DOF-v0", "--randomize", "h0=20:32"]
    assert main([*argv, "--randomize", "zeta=0:0.02", "--samples", "12", "--seed", "5", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "12 randomised vehicles (h0 20..32 mm, zeta 0..0.02; seeds 5..16)" in text and "95% interval" in text
    saved = json.loads((out / "robustness.json").read_text())
    assert saved["randomize"] == {"h0": [0.02, 0.032], "zeta": [0.0, 0.02]}
    assert (
        saved["per_sample"]["scaled_rms"]
        == robustness("lqr", "Maglev3DOF-v0", RANDOMIZE, 12, 5)["per_sample"]["scaled_rms"]
    )
    assert (out / "robustness.png").stat().st_size > 10_000 and saved["version"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--randomize", "h0=30:20"], "argument --randomize: expected NAME=LOW:HIGH with LOW <= HIGH"),
        (["--randomize", "colour=1:2"], "argument --randomize: cannot randomise 'colour'"),
        (["--randomize", "h0=-5:20"], "argument --randomize: h0 = -5 mm is out of range; allowed (0, 200] mm"),
        (["--randomize", "h0=20:30", "--randomize", "h0=21:22"], "h0 is given twice"),
        (["--randomize", "h0=20:30", "--samples", "1"], "argument --samples"),
    ],
)
def test_cli_robustness_refusals(capsys, extra, message):
    with pytest.raises(SystemExit) as info:
        main(["robustness", "--policy", "lqr", "--env", "Maglev3DOF-v0", *extra])
    assert info.value.code == 2
    assert message in capsys.readouterr().err


def edited_preset(path, circulation: float | None = None):
    """A copy of the shipped 3-DOF preset at ``path`` (its circulation changed if given)."""
    from maglev_env.forces.registry import data_file

    document = json.loads(data_file("presets/cai1995_3dof.json").read_text())
    if circulation is not None:
        document["terms"]["circulation"] = circulation
    path.write_text(json.dumps(document))
    return str(path)


def test_stored_episodes_resume_and_an_edited_env_preset_is_another_job(tmp_path, monkeypatch):
    """Evaluations and robustness runs in a store come back as computed (the chunks read as data); after the
    env's preset was edited the same call is refused, not answered with the old episodes."""
    from maglev_env.scale import Backend, BackendError, Scale
    from maglev_env.scale import episodes as episodes_module
    from maglev_env.scale.episodes import evaluate_chunked

    kwargs, drawn = {"preset": edited_preset(tmp_path / "mine.json")}, {"h0": (0.02, 0.03)}
    jobs = {
        "evaluate": lambda scale: evaluate_chunked("zero", "Maglev3DOF-v0", 3, 4, kwargs, scale=scale).summary(),
        "robustness": lambda scale: robustness("zero", "Maglev3DOF-v0", drawn, 3, 4, kwargs, scale=scale),
    }
    for name, job in jobs.items():
        scale = Scale(Backend(), chunk_size=2, store=tmp_path / name)
        first = job(scale)
        with monkeypatch.context() as patch:
            patch.setattr(episodes_module, "evaluate", lambda *a, **k: pytest.fail("computed, not loaded"))
            assert json.dumps(job(scale), sort_keys=True) == json.dumps(first, sort_keys=True)
    edited_preset(tmp_path / "mine.json", circulation=0.9)
    for name, job in jobs.items():
        with pytest.raises(BackendError, match="another job"):
            job(Scale(Backend(), chunk_size=2, store=tmp_path / name))
