"""Saved results: strict JSON and atomic writes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from maglev_env.io import json_safe, to_json, write_text_atomic


def test_to_json_is_strict_json():
    document = {"a": math.nan, "b": [np.float64(1.5), np.inf, -np.inf], "c": np.arange(2), "d": (np.int64(3),)}
    text = to_json(document)

    def strict(constant):
        raise ValueError(constant)

    assert json.loads(text, parse_constant=strict) == {"a": None, "b": [1.5, None, None], "c": [0, 1], "d": [3]}
    assert json_safe({1: np.bool_(True)}) == {"1": True}


def test_write_text_atomic_replaces_whole_files_only(tmp_path, monkeypatch):
    path = write_text_atomic(tmp_path / "sub" / "out.json", "first\n")
    assert path.read_text() == "first\n"

    def fail(*_args):
        raise OSError("disk full")

    monkeypatch.setattr("maglev_env.io.os.replace", fail)
    with pytest.raises(OSError):
        write_text_atomic(path, "second\n")
    assert path.read_text() == "first\n"  # the old file is intact
