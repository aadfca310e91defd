"""``maglev evaluate --video``: the first evaluated episode, frame by frame, as MP4 or GIF."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from maglev_env.cli import main
from maglev_env.evaluation.rollout import evaluate, resolve_policy
from maglev_env.evaluation.video import record_episode


def test_the_video_is_the_first_evaluated_episode(tmp_path):
    """The passive 5-DOF vehicle fails; the GIF has the reset's frame and one per step of that same episode."""
    evaluation = evaluate("zero", "Maglev5DOF-v0", episodes=2, seed=4)
    out = record_episode(resolve_policy("zero", "Maglev5DOF-v0"), "Maglev5DOF-v0", tmp_path / "zero.gif", seed=4)
    assert out["steps"] == evaluation.lengths[0] < 500 and out["failure"] == evaluation.failures[0] is not None
    with Image.open(tmp_path / "zero.gif") as gif:
        assert gif.n_frames == out["frames"] == out["steps"] + 1 and gif.size == (960, 320)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    assert (first != last).any()  # (the vehicle moved, the banner came)
    assert not list(tmp_path.glob(".*partial*"))


def test_cli_writes_an_mp4_and_reports_it(tmp_path, capsys):
    import imageio_ffmpeg

    path = tmp_path / "lqr.mp4"
    assert (
        main(
            ["evaluate", "--policy", "lqr", "--env", "Maglev3DOF-v0", "--episodes", "1", "--video", str(path), "--json"]
        )
        == 0
    )
    video = json.loads(capsys.readouterr().out)["video"]
    assert video["frames"] == 501 and video["failure"] is None
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == 501 and seconds == pytest.approx(5.01, abs=0.02)


@pytest.mark.parametrize(
    ("name", "fragment"), [("out.avi", "must end in one of"), ("missing/out.gif", "does not exist")]
)
def test_cli_refuses_a_video_it_cannot_write(tmp_path, capsys, name, fragment):
    with pytest.raises(SystemExit) as info:
        main(["evaluate", "--policy", "zero", "--episodes", "1", "--video", str(tmp_path / name)])
    assert info.value.code == 2 and fragment in capsys.readouterr().err
