"""The chunk codec: every result a chunk function returns, written as npz data and read back exactly."""

from __future__ import annotations

import dataclasses
import io
import json
from typing import Any

import numpy as np
import pytest

from maglev_env.control.loop_map import closed_loop_map, loop_design
from maglev_env.diagnostics.sweeps import analyse_grid
from maglev_env.envs.task import TaskConfig
from maglev_env.evaluation.rollout import Evaluation, evaluate
from maglev_env.params import Vehicle3DOFParams
from maglev_env.scale.codec import CodecError, decode, encode, pack, unpack
from maglev_env.units import MM

BASE = Vehicle3DOFParams(zeta=0.01)
AXES = {"h0": np.array([7.0, 25.0]) * MM, "g0": np.array([25.0, 12.7]) * MM, "speed": [3.0, 36.0]}
"""A grid with points of every kind: a divergence, flutter, stable and no equilibrium (at 3 m/s)."""


def assert_identical(a: Any, b: Any, where: str = "result") -> None:
    """``a`` and ``b`` of the same types all the way down, arrays of the same dtype, shape and bytes."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        if a.dtype == object:
            for index in np.ndindex(a.shape):
                assert_identical(a[index], b[index], f"{where}[{index}]")
        else:
            assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), where
            assert a.tobytes() == b.tobytes(), f"{where}: not bit for bit"
    elif isinstance(a, np.generic):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), where
    elif dataclasses.is_dataclass(a):
        for field in dataclasses.fields(a):
            assert_identical(getattr(a, field.name), getattr(b, field.name), f"{where}.{field.name}")
    elif isinstance(a, dict):
        assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for key in a:
            assert_identical(key, next(k for k in b if k == key), f"{where} key {key!r}")
            assert_identical(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{k}]")
    elif isinstance(a, float):
        assert np.float64(a).tobytes() == np.float64(b).tobytes(), f"{where}: {a!r} != {b!r}"
    elif isinstance(a, complex):
        assert np.complex128(a).tobytes() == np.complex128(b).tobytes(), f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def round_trip(value: Any) -> Any:
    header, back = unpack(pack(value, {"key": "k"}))
    assert header == {"key": "k"}
    skeleton, arrays = encode(value)
    assert all(a.dtype != object for a in arrays)
    json.dumps(skeleton)  # (plain JSON)
    assert_identical(decode(skeleton, arrays), back)
    return back


def test_a_stability_map_round_trips():
    smap = analyse_grid(BASE, AXES)
    assert {"divergence", "flutter", "stable", "no_equilibrium"} <= set(smap.classification)
    assert np.isnan(smap.eigenvalues).any() and np.iscomplexobj(smap.eigenvalues)
    assert_identical(smap, round_trip(smap))
    one_axis = analyse_grid(BASE, {"h0": np.array([20.0, 30.0]) * MM})
    assert_identical(one_axis, round_trip(one_axis))


@pytest.mark.parametrize(
    ("policy", "design_at"), [("lqr", None), ("lqr", {"h0": 25 * MM}), ("passive-damping", None), ("zero", None)]
)
def test_a_closed_loop_map_and_its_design_round_trip(policy, design_at):
    design = loop_design(policy, BASE, design_at=design_at)
    loop = closed_loop_map(BASE, {"h0": np.array([3.0, 25.0]) * MM, "speed": [3.0, 36.0]}, design)
    back = round_trip(loop)
    assert_identical(loop, back)
    assert isinstance(back.design.config, TaskConfig) and back.design.config == design.config


def test_an_evaluation_round_trips():
    evaluation = evaluate("lqr", "Maglev3DOFDivergence-v0", 2, seed=3)
    assert_identical(evaluation, round_trip(evaluation))
    made = Evaluation(
        "ppo",
        "Maglev3DOFRamp-v0",
        7,
        ("heave", "sway", "roll"),
        0.01,
        np.array([-1.5, np.nan]),
        np.array([3, 0]),
        ["contact", None],
        np.full((2, 4, 3), np.inf),
        np.zeros((2, 4, 3), dtype=np.float32),
        np.empty((2, 0, 6)),
        {"path": "runs/x/model.zip", "zeta": np.float64(0.25), "attainable": True, "n": np.int32(3)},
        None,
        {"time": np.arange(3) * 0.01, "speed": np.array([18.0, -0.0, 30.0]), "spectral_abscissa": np.array([])},
    )
    assert_identical(made, round_trip(made))


def test_a_robustness_chunk_round_trips():
    from maglev_env.evaluation.rollout import resolve_policy
    from maglev_env.scale.episodes import portable
    from maglev_env.scale.robustness import _sample_chunk

    handle = resolve_policy("zero", "Maglev3DOF-v0", {"randomize": {"h0": (0.02, 0.032)}})
    part = _sample_chunk((portable(handle)[0], "Maglev3DOF-v0", 0), (0, 2))
    assert part["failure"].dtype == object and isinstance(part["dofs"], tuple)
    assert_identical(part, round_trip(part))


def test_values_at_the_edges_round_trip_exactly():
    value = {
        "floats": [0.1, -0.0, float("nan"), float("inf"), -float("inf"), 5e-324, 1.7976931348623157e308],
        "ints": (0, -1, 2**80, True, False),
        "complex": complex(float("nan"), -0.0),
        "none": None,
        3: "an int key",
        (1, "a"): "a tuple key",
        "empty": [np.empty((0, 3)), np.array([], dtype=np.int8), np.zeros((2, 0), dtype=complex), [], (), {}],
        "scalars": [np.float32(1.5), np.int64(-3), np.bool_(True), np.str_("x"), np.complex64(1 - 2j), np.uint8(7)],
        "arrays": [
            np.array([np.nan, -np.nan, np.inf, -0.0]),
            np.array([1 + 2j, complex(np.nan, np.inf)], dtype=np.complex64),
            np.array([[True, False]]),
            np.array(["stable", "flutter"]),
            np.arange(12, dtype=np.uint16).reshape(3, 4)[:, ::2],  # (not contiguous)
            np.array(2.5),
            np.asfortranarray(np.arange(6.0).reshape(2, 3)),
        ],
        "objects": np.array([["a", None], [True, 1.5]], dtype=object),
        "object_empty": np.empty((0,), dtype=object),
        "text": "ünïcode \x00 and \n",
    }
    assert_identical(value, round_trip(value))
    assert list(round_trip({"b": 1, "a": 2})) == ["b", "a"]


class Outside:
    pass


@dataclasses.dataclass
class OutsideRecord:
    x: float = 1.0


@pytest.mark.parametrize(
    "value",
    [
        Outside(),
        OutsideRecord(),
        lambda: 0,
        b"bytes",
        {1, 2},
        np.array([Outside()], dtype=object),
        np.array([(1, 2.0)], dtype=[("a", int), ("b", float)]),
        np.array(["2020-01-01"], dtype="datetime64[D]"),
        np.float64,
        {"nested": [OutsideRecord()]},
    ],
    ids=[
        "object",
        "dataclass-outside",
        "function",
        "bytes",
        "set",
        "object-array",
        "structured-array",
        "datetime-array",
        "type",
        "nested-dataclass-outside",
    ],
)
def test_what_is_not_data_is_refused_when_written(value):
    with pytest.raises(CodecError):
        pack({"chunk": value}, {})


def test_an_object_array_holding_a_container_is_refused():
    cell = np.empty(1, dtype=object)
    cell[0] = [1, 2]
    with pytest.raises(CodecError, match="object array"):
        encode(cell)


@pytest.mark.parametrize(
    "skeleton",
    [
        {"dataclass": "tests.test_chunk_codec:OutsideRecord", "fields": {}},
        {"dataclass": "os:PathLike", "fields": {}},
        {"dataclass": "maglev_env.io:to_json", "fields": {}},
        {"dataclass": "maglev_env.params:Vehicle3DOFParams.__init__", "fields": {}},
        {"dataclass": "maglev_env.params:Vehicle3DOFParams", "fields": {"colour": 1}},
        {"array": 3},
        {"scalar": 0},
        {"pickle": "gASVAAAAAAAAAAA="},
        {"float": "not hex"},
    ],
)
def test_a_skeleton_naming_anything_else_is_refused_when_read(skeleton):
    with pytest.raises(CodecError):
        decode(skeleton, [np.zeros(2)])


def test_a_file_with_an_object_array_is_not_read():
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array(json.dumps({"header": {}, "skeleton": {"array": 0}})), a0=np.array([1], object))
    with pytest.raises(CodecError, match=r"pickle|Object arrays"):
        unpack(buffer.getvalue())


def test_a_dataclass_refusing_the_values_read_is_refused():
    skeleton, arrays = encode(Vehicle3DOFParams())
    skeleton["fields"]["h0"] = {"float": encode(-1.0)[0]["float"]}  # (a negative gap)
    with pytest.raises(CodecError, match="refuses the values read"):
        decode(skeleton, arrays)


def test_a_skeleton_naming_a_module_not_imported_imports_nothing(monkeypatch):
    """A class of a package module that no job imported (here the command line's ``__main__``, which runs the
    command when imported) is refused without importing it."""
    import sys

    import maglev_env.cli

    ran = []
    monkeypatch.setattr(maglev_env.cli, "main", lambda *args: ran.append(args) or 0)
    name = "maglev_env.cli.__main__"
    assert name not in sys.modules
    with pytest.raises(CodecError, match="no such class among the modules imported"):
        decode({"dataclass": f"{name}:Anything", "fields": {}}, [])
    assert not ran and name not in sys.modules
