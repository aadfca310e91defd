"""The local backend, chunk stores and the error when Ray is asked for but missing (no Ray started here)."""

from __future__ import annotations

import sys

import pytest

from maglev_env.cli import main
from maglev_env.scale import Backend, BackendError, ChunkStore, Scale, chunk_bounds, job_key, run_chunks


def square_sum(offset: int, bounds: tuple[int, int]) -> int:
    return sum((offset + i) ** 2 for i in range(*bounds))


def test_chunks_cover_the_batch_once():
    assert chunk_bounds(7, 3) == [(0, 3), (3, 6), (6, 7)]
    assert chunk_bounds(6, 3) == [(0, 3), (3, 6)]
    with pytest.raises(ValueError, match="positive integer"):
        chunk_bounds(6, 0)


def test_local_chunks_with_a_store_resume(tmp_path):
    scale = Scale(Backend(), chunk_size=2, store=tmp_path / "store")
    first = scale.run(square_sum, 10, 5, default_chunk=99, key="k", description={}, what="t")
    assert first == [10**2 + 11**2, 12**2 + 13**2, 14**2]
    # A stored chunk is loaded, not computed: change what one holds and the rerun returns it as stored.
    store = ChunkStore(tmp_path / "store", job_key("k", 2), 3, {})
    store.save(1, -1)
    assert scale.run(square_sum, 10, 5, default_chunk=99, key="k", description={}, what="t") == [221, -1, 196]
    # Another chunk size is another job: refused in the same folder.
    with pytest.raises(BackendError, match="another job"):
        Scale(Backend(), 3, tmp_path / "store").run(
            square_sum, 10, 5, default_chunk=9, key="k", description={}, what="t"
        )


def test_a_damaged_stored_chunk_is_computed_again(tmp_path):
    from maglev_env.scale.backend import ChunkStoreWarning

    scale = Scale(Backend(), chunk_size=2, store=tmp_path / "store")
    first = scale.run(square_sum, 10, 5, default_chunk=99, key="k", description={}, what="t")
    store = ChunkStore(tmp_path / "store", job_key("k", 2), 3, {})
    store.save(0, -1)  # (a stored value, recognisable if it were loaded)
    data = bytearray(store.path(0).read_bytes())
    data[-2] ^= 0xFF  # flip a byte: the pickle may still load, its digest does not match
    store.path(0).write_bytes(bytes(data))
    store.path(2).write_bytes(store.path(2).read_bytes()[:3])  # truncated
    with pytest.warns(ChunkStoreWarning, match="damaged"):
        again = scale.run(square_sum, 10, 5, default_chunk=99, key="k", description={}, what="t")
    assert again == first
    assert store.load(0) == first[0]  # (rewritten, and verified)


def test_a_store_is_not_made_in_a_folder_holding_other_files(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(BackendError, match="not empty"):
        ChunkStore(tmp_path, "key", 2, {})


def test_backend_names_and_addresses_are_checked():
    with pytest.raises(BackendError, match="not one of"):
        Backend("dask")
    with pytest.raises(BackendError, match="ray backend only"):
        Backend("local", "auto")
    assert run_chunks(square_sum, 0, chunk_bounds(3, 1)) == [0, 1, 4]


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
