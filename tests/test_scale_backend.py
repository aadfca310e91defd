"""The local backend, chunk stores (keys by content, chunks tied to their slot, data only) and the errors of the
Ray backend that need no Ray running (Ray missing, a worker of other code, an unreachable address)."""

from __future__ import annotations

import ast
import hashlib
import io
import json
import pickle
import re
import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import maglev_env
import maglev_env.scale
from maglev_env import _jit
from maglev_env.cli import main
from maglev_env.diagnostics.sweeps import StabilityMap, analyse_grid
from maglev_env.forces.registry import data_file, load_preset
from maglev_env.forces.static_map import point_dipole_l_corner
from maglev_env.params import Vehicle3DOFParams
from maglev_env.scale import Backend, BackendError, ChunkStore, Scale, chunk_bounds, job_key, run_chunks
from maglev_env.scale.backend import ChunkStoreWarning
from maglev_env.units import MM


def squares(offset: int, bounds: tuple[int, int]) -> np.ndarray:
    return (offset + np.arange(*bounds)) ** 2


def run_squares(scale: Scale, key: str | None = "k") -> list[list[int]]:
    parts = scale.run(squares, 10, 5, default_chunk=99, key=key, description={}, what="t", count=len)
    return [part.tolist() for part in parts]


def test_chunks_cover_the_batch_once():
    assert chunk_bounds(7, 3) == [(0, 3), (3, 6), (6, 7)]
    assert chunk_bounds(6, 3) == [(0, 3), (3, 6)]
    with pytest.raises(ValueError, match="positive integer"):
        chunk_bounds(6, 0)


def test_local_chunks_with_a_store_resume(tmp_path):
    scale = Scale(Backend(), chunk_size=2, store=tmp_path / "store")
    assert run_squares(scale) == [[100, 121], [144, 169], [196]]
    # A stored chunk is loaded, not computed: change what one holds and the rerun returns it as stored.
    store = ChunkStore(tmp_path / "store", job_key("k", 2), chunk_bounds(5, 2), {})
    store.save(1, np.array([-1, -2]))
    assert run_squares(scale) == [[100, 121], [-1, -2], [196]]
    # Another chunk size is another job: refused in the same folder.
    with pytest.raises(BackendError, match="another job"):
        run_squares(Scale(Backend(), 3, tmp_path / "store"))


def test_a_damaged_stored_chunk_is_computed_again(tmp_path):
    scale = Scale(Backend(), chunk_size=2, store=tmp_path / "store")
    first = run_squares(scale)
    store = ChunkStore(tmp_path / "store", job_key("k", 2), chunk_bounds(5, 2), {})
    store.save(0, np.array([-1, -2]))  # (a stored value, recognisable if it were loaded)
    data = bytearray(store.path(0).read_bytes())
    data[-30] ^= 0xFF  # flip a byte: the file may still load, its digest does not match
    store.path(0).write_bytes(bytes(data))
    store.path(2).write_bytes(store.path(2).read_bytes()[:3])  # truncated
    with pytest.warns(ChunkStoreWarning, match="damaged"):
        assert run_squares(scale) == first
    assert store.load(0).tolist() == first[0]  # (rewritten, and verified)


def test_a_store_is_not_made_in_a_folder_holding_other_files(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(BackendError, match="not empty"):
        ChunkStore(tmp_path, "key", [(0, 1), (1, 2)], {})


def test_backend_names_and_addresses_are_checked():
    with pytest.raises(BackendError, match="not one of"):
        Backend("dask")
    with pytest.raises(BackendError, match="ray backend only"):
        Backend("local", "auto")
    assert [r.tolist() for r in run_chunks(squares, 0, chunk_bounds(3, 1))] == [[0], [1], [4]]


def test_the_ray_backend_without_ray_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # (import ray raises ImportError)
    with pytest.raises(SystemExit) as info:
        main(["map", "--sweep", "h0=10:20:10", "--backend", "ray"])
    assert info.value.code == 2
    assert 'argument --backend: the ray backend needs Ray, which is not installed: pip install -e ".[ray]"' in (
        capsys.readouterr().err
    )
    with pytest.raises(SystemExit):
        main(["evaluate", "--policy", "zero", "--episodes", "1", "--backend", "ray"])
    assert "pip install" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["map", "--sweep", "h0=10:20:10", "--address", "auto"])
    assert "argument --address: an address ('auto') is for the ray backend only" in capsys.readouterr().err


def test_the_scale_benchmark_table_reports_every_figure():
    from maglev_env.bench import scale_table

    document = {
        "points": 100,
        "local": {"seconds": 2.0, "points_per_s": 50.0},
        "ray": {"10": {"seconds": 1.0, "points_per_s": 100.0, "over_local": 2.0}},
        "ray_workers": 2,
        "ray_connect_s": 3.0,
        "task_overhead_s": 0.004,
        "chunk_for_overhead_share": {"share": 0.05, "chunk": 4, "default": 2000},
        "closed_loop": {"points": 10, "local_points_per_s": 5.0, "ray_points_per_s": 9.0, "chunk": 250},
    }
    text = scale_table(document)
    for figure in ("2.00 s", "50 points/s", "chunks of     10", "2.00x local", "4.00 ms", "4 points", "Ray 9 points/s"):
        assert figure in text, figure


# --- Stale or misplaced chunks -------------------------------------------------------------------------------------

BASE = Vehicle3DOFParams()
H0 = np.array([18.0, 22.0, 25.0, 28.0, 32.0]) * MM
"""Five points in chunks of two: three chunks of 2, 2 and 1 points."""


def chunked_map(store: Path, preset: Any = None, values: np.ndarray = H0) -> StabilityMap:
    return analyse_grid(BASE, {"h0": values}, preset, scale=Scale(chunk_size=2, store=store))


def assert_same_map(a: StabilityMap, b: StabilityMap) -> None:
    for name in ("values", "eigenvalues", "spectral_abscissa", "mode_kinds", "participation", "equilibrium_gaps"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert list(a.classification) == list(b.classification)


def write_table(path: Path, scale: float = 1.0) -> None:
    """A force table (the point dipole, forces times ``scale``) as a user's CSV."""
    h, g = np.arange(1.0, 80.01, 1.0) * MM, np.arange(1.0, 60.01, 1.0) * MM
    hh, gg = np.meshgrid(h, g, indexing="ij")
    lift, guidance = point_dipole_l_corner(hh, gg)
    rows = np.column_stack([hh.ravel(), gg.ravel(), scale * lift.ravel(), scale * guidance.ravel()])
    np.savetxt(path, rows, delimiter=",", header="h_m,g_m,lift_N,guidance_N", comments="", fmt="%.12e")


def write_preset(folder: Path, circulation: float = 0.0) -> Path:
    """A preset of the table in ``folder/measured.csv``, with a circulatory term."""
    path = folder / "measured.json"
    document = {
        "name": "measured",
        "model": "tabulated",
        "options": {"table": str(folder / "measured.csv"), "speed_law": "thin_sheet_dipole"},
        "terms": {"circulation": circulation},
    }
    path.write_text(json.dumps(document))
    return path


def test_a_corrected_force_table_is_not_answered_from_the_old_chunks(tmp_path):
    """The same command after the preset's CSV was corrected: the chunks of the old table are refused (a new
    folder gives the new table's map), whether the preset is named by path or passed loaded."""
    write_table(tmp_path / "measured.csv")
    preset = write_preset(tmp_path)
    old = chunked_map(tmp_path / "by-path", str(preset))
    chunked_map(tmp_path / "loaded", load_preset(preset))
    write_table(tmp_path / "measured.csv", scale=1.5)
    for store, model in ((tmp_path / "by-path", str(preset)), (tmp_path / "loaded", load_preset(preset))):
        with pytest.raises(BackendError, match="another job"):
            chunked_map(store, model)
    new = chunked_map(tmp_path / "new", str(preset))
    assert_same_map(new, analyse_grid(BASE, {"h0": H0}, str(preset)))
    assert not np.array_equal(new.mass, old.mass)


def test_edited_terms_and_another_package_source_are_other_jobs(tmp_path, monkeypatch, capsys):
    """``maglev map --preset P --chunks DIR`` again after P's terms were edited, or under other code of the
    same version: refused, not the old map."""
    preset = tmp_path / "mine.json"
    document = json.loads(data_file("presets/cai1995_3dof.json").read_text())
    preset.write_text(json.dumps(document))
    argv = ["map", "--preset", str(preset), "--sweep", "h0=20:30:5", "--chunk-size", "2", "--json"]
    assert main([*argv, "--chunks", str(tmp_path / "a")]) == 0
    capsys.readouterr()
    document["terms"]["circulation"] = 0.9
    preset.write_text(json.dumps(document))
    with pytest.raises(SystemExit) as info:
        main([*argv, "--chunks", str(tmp_path / "a")])
    assert info.value.code == 2 and "holds the chunks of another job" in capsys.readouterr().err
    assert main([*argv, "--chunks", str(tmp_path / "b")]) == 0
    capsys.readouterr()
    monkeypatch.setattr(_jit, "PACKAGE_STAMP", b"other sources")
    with pytest.raises(SystemExit) as info:
        main([*argv, "--chunks", str(tmp_path / "b")])
    assert info.value.code == 2 and "holds the chunks of another job" in capsys.readouterr().err


def test_a_job_key_covers_the_package_sources(monkeypatch):
    before = job_key("map", 1)
    monkeypatch.setattr(_jit, "PACKAGE_STAMP", b"other sources")
    assert job_key("map", 1) != before


def test_a_job_key_covers_the_default_presets_content(monkeypatch):
    """No preset named: the key is the vehicle's default preset's, by content."""
    from maglev_env.forces import registry

    def key(model):
        return Scale().job_key("map", force_model=model, vehicle=BASE)

    before = key(None)
    assert before == key("cai1995_3dof") == key(load_preset("cai1995_3dof"))
    real = registry.read_preset

    def edited(name):
        document = real(name)
        return {**document, "terms": {**document["terms"], "circulation": 0.5}}

    monkeypatch.setattr(registry, "read_preset", edited)
    assert key(None) != before


def swap(store: ChunkStore, a: int, b: int) -> None:
    """Swap two stored chunks, each file with its digest."""
    for path in (store.path, store.digest_path):
        temporary = path(a).with_suffix(".swap")
        path(a).rename(temporary)
        path(b).rename(path(a))
        temporary.rename(path(b))


def store_of(folder: Path) -> ChunkStore:
    """The store a map wrote to ``folder`` (its key read from the manifest)."""
    key = json.loads((folder / "manifest.json").read_text())["key"]
    return ChunkStore(folder, key, chunk_bounds(len(H0), 2), {})


def test_swapped_chunks_are_computed_again(tmp_path):
    expected = chunked_map(tmp_path / "s")
    swap(store_of(tmp_path / "s"), 0, 1)
    with pytest.warns(ChunkStoreWarning, match="chunk 0"):
        assert_same_map(chunked_map(tmp_path / "s"), expected)
    assert_same_map(chunked_map(tmp_path / "s"), expected)  # (rewritten in their places)


def test_a_chunk_of_another_job_is_computed_again(tmp_path):
    expected = chunked_map(tmp_path / "a")
    chunked_map(tmp_path / "b", values=H0 + 1 * MM)  # (another sweep of as many points)
    a, b = store_of(tmp_path / "a"), store_of(tmp_path / "b")
    for path in (ChunkStore.path, ChunkStore.digest_path):
        path(a, 1).write_bytes(path(b, 1).read_bytes())
    with pytest.warns(ChunkStoreWarning, match="another job"):
        assert_same_map(chunked_map(tmp_path / "a"), expected)


def test_a_chunk_of_another_size_is_computed_again(tmp_path):
    """The last, 1-point, chunk in the place of the first (of 2 points): refused, not a 4-point map."""
    expected = chunked_map(tmp_path / "s")
    store = store_of(tmp_path / "s")
    for path in (store.path, store.digest_path):
        path(0).write_bytes(path(2).read_bytes())
    with pytest.warns(ChunkStoreWarning):
        result = chunked_map(tmp_path / "s")
    assert len(result.values) == len(H0)
    assert_same_map(result, expected)


def test_a_chunk_holding_too_few_points_for_its_slot_is_computed_again(tmp_path):
    """A chunk written for slot 0 (its key, index and bounds right) whose map has one point, not two."""
    expected = chunked_map(tmp_path / "s")
    store = store_of(tmp_path / "s")
    store.save(0, analyse_grid(BASE, {"h0": H0[:1]}))
    with pytest.warns(ChunkStoreWarning, match="1 items, its slot holds 2"):
        assert_same_map(chunked_map(tmp_path / "s"), expected)


def test_a_job_without_a_content_key_is_not_stored(tmp_path):
    """A force model without a fingerprint: runs without a store, refused with one (no key could tell it)."""
    assert run_squares(Scale(chunk_size=2), key=None) == [[100, 121], [144, 169], [196]]
    with pytest.raises(BackendError, match="no content fingerprint"):
        run_squares(Scale(chunk_size=2, store=tmp_path / "s"), key=None)
    assert not (tmp_path / "s").exists()


def short_second(offset: int, bounds: tuple[int, int]) -> np.ndarray:
    """:func:`squares`, one short in the chunk from 2."""
    return squares(offset, bounds)[: 1 if bounds[0] == 2 else None]


def test_a_computed_chunk_of_the_wrong_size_is_an_error(tmp_path):
    """Never merged short: an error naming the chunk, nothing stored of it."""
    scale = Scale(chunk_size=2, store=tmp_path / "s")
    with pytest.raises(RuntimeError, match=r"chunk 1 \(items 2 to 4\) returned 1 items, not 2"):
        scale.run(short_second, 0, 5, default_chunk=9, key="k", description={}, what="t", count=len)
    assert not (tmp_path / "s" / "chunk-000001.npz").exists()


class Planted:
    """Unpickled, it creates the file ``path``: what a pickle in a chunk folder could do."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def test_a_pickle_in_a_chunk_folder_is_never_loaded(tmp_path):
    """A chunk replaced by a pickle, or by an npz holding an object array (a pickle inside), each beside a digest
    that matches: damaged, computed again, nothing unpickled."""
    expected = chunked_map(tmp_path / "s")
    store = store_of(tmp_path / "s")
    marker = tmp_path / "unpickled"
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array("{}"), a0=np.array([Planted(marker)], dtype=object))
    for index, data in ((0, pickle.dumps(Planted(marker))), (1, buffer.getvalue())):
        store.path(index).write_bytes(data)
        store.digest_path(index).write_text(hashlib.sha256(data).hexdigest() + "\n")
    with pytest.warns(ChunkStoreWarning, match="damaged"):
        assert_same_map(chunked_map(tmp_path / "s"), expected)
    assert not marker.exists()


def test_the_scale_package_reads_no_pickles():
    """Chunks are data (npz read without pickles): no module of maglev_env.scale imports a pickler."""
    picklers = {"pickle", "cloudpickle", "dill", "joblib", "shelve", "marshal", "_pickle"}
    for path in sorted(Path(maglev_env.scale.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not {n.split(".")[0] for n in names} & picklers, f"{path.name} imports {names}"


def test_a_chunk_file_is_npz_data_with_its_slot(tmp_path):
    chunked_map(tmp_path / "s")
    store = store_of(tmp_path / "s")
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == sorted(
        ["manifest.json"] + [f"chunk-{i:06d}.{ext}" for i in range(3) for ext in ("npz", "sha256")]
    )
    with np.load(store.path(2), allow_pickle=False) as archive:
        assert all(archive[name].dtype != object for name in archive.files)
        header = json.loads(str(archive["meta"][()]))["header"]
    assert header["key"] == store.key and header["index"] == 2 and (header["start"], header["stop"]) == (4, 5)


# --- Ray workers and addresses (no Ray started) --------------------------------------------------------------------


def test_a_worker_of_other_code_is_refused():
    from maglev_env.scale.backend import _versioned, check_worker

    version, stamp, result = _versioned(squares, 1, (0, 3))
    assert (version, stamp) == (maglev_env.__version__, _jit.PACKAGE_STAMP.hex()) and result.tolist() == [1, 4, 9]
    check_worker(version, stamp)
    with pytest.raises(BackendError, match="install the same code on every node"):
        check_worker(version, "0" * 64)
    with pytest.raises(BackendError, match=r"runs maglev_env 0\.0\.0"):
        check_worker("0.0.0", stamp)


def closed_port() -> int:
    """A local port nothing listens on (bound and released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_ray_address_fails_within_the_limit():
    ray = pytest.importorskip("ray")
    from maglev_env.scale.backend import CONNECT_TIMEOUT_S, ensure_ray

    if ray.is_initialized():
        pytest.skip("a Ray runs in this process")
    address = f"127.0.0.1:{closed_port()}"
    start = time.monotonic()
    with pytest.raises(BackendError, match=rf"{re.escape(address)}.*within {CONNECT_TIMEOUT_S:g} s"):
        ensure_ray(address)
    assert time.monotonic() - start < CONNECT_TIMEOUT_S
    assert not ray.is_initialized()
    with pytest.raises(BackendError, match=re.escape(f"ray://{address}")):
        ensure_ray(f"ray://{address}")
