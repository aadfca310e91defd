"""Cached data that could be silently wrong: the force maps' fitted polynomials on disk, tabulated CSVs."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import stat

import gymnasium as gym
import numpy as np
import pytest

import maglev_env.forces.registry as registry
import maglev_env.forces.static_map as static_map
from maglev_env.forces import ForceTable, SplineForceMap, make_force_model, point_dipole_l_corner
from maglev_env.forces.static_map import ForceMapCacheWarning

H, G = np.linspace(0.005, 0.03, 14), np.linspace(0.004, 0.03, 12)
POINTS = (np.linspace(0.0051, 0.0299, 23), np.linspace(0.0041, 0.0299, 23))


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("MAGLEV_ENV_CACHE_DIR", str(folder))
    return folder


@pytest.fixture
def table() -> ForceTable:
    return ForceTable.from_function(point_dipole_l_corner, H, G)


def fresh_fit(table: ForceTable, monkeypatch) -> np.ndarray:
    """scipy's fit of ``table`` with no cache anywhere (the reference every cached load must equal)."""
    with monkeypatch.context() as patch:
        patch.setattr(static_map, "data_cache_directory", lambda: None)
        return SplineForceMap(table)._compiled.coefficients


def only_cache_file(folder):
    (path,) = folder.glob(f"{static_map.CACHE_PREFIX}*.npy")
    return path


def assert_loaded_without_fit(table: ForceTable, monkeypatch) -> SplineForceMap:
    """A map of ``table`` that must come from the cache: a scipy fit (TensorSplines.__init__) would fail."""
    with monkeypatch.context() as patch:
        patch.setattr(static_map.TensorSplines, "__init__", lambda *a, **k: pytest.fail("fitted, not loaded"))
        loaded = SplineForceMap(table)
    assert "_splines" not in loaded.__dict__
    return loaded


def test_a_valid_cache_is_used_and_equals_the_fit(cache_dir, table, monkeypatch):
    fitted = SplineForceMap(table)
    loaded = assert_loaded_without_fit(table, monkeypatch)  # and no warning (warnings are errors here)
    np.testing.assert_array_equal(loaded._compiled.coefficients, fitted._compiled.coefficients)
    np.testing.assert_array_equal(loaded._compiled.coefficients, fresh_fit(table, monkeypatch))


def test_one_flipped_bit_is_refitted_to_the_fresh_fit_bit_for_bit(cache_dir, table, monkeypatch):
    SplineForceMap(table)
    path = only_cache_file(cache_dir)
    damaged = bytearray(path.read_bytes())
    damaged[len(damaged) // 2] ^= 0x01  # one bit of one coefficient (the array fills most of the file)
    path.write_bytes(bytes(damaged))
    with pytest.warns(ForceMapCacheWarning, match=rf"{path.name}: checksum mismatch; refitting"):
        refitted = SplineForceMap(table)
    reference = fresh_fit(table, monkeypatch)
    assert np.array_equal(refitted._compiled.coefficients.view(np.uint64), reference.view(np.uint64))
    # The file was rewritten: the next map loads it, unwarned, and it is the fit again.
    np.testing.assert_array_equal(assert_loaded_without_fit(table, monkeypatch)._compiled.coefficients, reference)


def test_a_truncated_cache_is_refitted(cache_dir, table, monkeypatch):
    SplineForceMap(table)
    path = only_cache_file(cache_dir)
    path.write_bytes(path.read_bytes()[:-8])  # the last coefficient lost (a write cut short)
    with pytest.warns(ForceMapCacheWarning, match=rf"{path.name}: unreadable .*could only read"):
        refitted = SplineForceMap(table)
    np.testing.assert_array_equal(refitted._compiled.coefficients, fresh_fit(table, monkeypatch))
    assert_loaded_without_fit(table, monkeypatch)


@pytest.mark.parametrize("checksum", ["none", "its own"])
def test_a_cache_of_nans_is_refitted(cache_dir, table, monkeypatch, checksum):
    """All-NaN coefficients, bare (as numpy saves them) or behind a checksum that matches them."""
    SplineForceMap(table)
    path = only_cache_file(cache_dir)
    nans = np.full(SplineForceMap(table)._compiled.coefficients.shape, np.nan)
    if checksum == "none":
        np.save(path, nans)
        problem = "no checksum in front of the data"
    else:
        static_map._save_atomically(path, [nans])
        problem = "non-finite coefficients"
    with pytest.warns(ForceMapCacheWarning, match=problem):
        refitted = SplineForceMap(table)
    np.testing.assert_array_equal(refitted._compiled.coefficients, fresh_fit(table, monkeypatch))


def test_a_cache_of_another_shape_is_refitted(cache_dir, table, monkeypatch):
    """Coefficients with the right checksum for themselves but one spline short (no potential)."""
    SplineForceMap(table)
    path = only_cache_file(cache_dir)
    full = SplineForceMap(table)._compiled.coefficients
    static_map._save_atomically(path, [full[:, :, :2].copy()])
    with pytest.warns(ForceMapCacheWarning, match=r"shape \(13, 11, 2, 4, 4\); expected float64, \(13, 11, 3, 4, 4\)"):
        refitted = SplineForceMap(table)
    np.testing.assert_array_equal(refitted._compiled.coefficients, full)


def test_an_env_over_an_all_nan_cache_is_the_env_over_a_fresh_fit(cache_dir, monkeypatch):
    """The shipped image table's cache overwritten with NaN: gym.make warns, refits, and the
    environment is the one a fresh fit gives (was a LinAlgError in the equilibrium's eigenvalues)."""

    def first_step() -> tuple[np.ndarray, np.ndarray]:
        registry._spline_map_of.cache_clear()  # (in-process maps would hide the file)
        env = gym.make("Maglev5DOF-v0")
        observation, _ = env.reset(seed=0)
        return observation, env.step(np.full(env.action_space.shape, 0.1, np.float32))[0]

    monkeypatch.setattr(static_map, "data_cache_directory", lambda: None)
    reference = first_step()
    monkeypatch.undo()
    monkeypatch.setenv("MAGLEV_ENV_CACHE_DIR", str(cache_dir))
    shape = registry.image_model().static_map._compiled.coefficients.shape
    first_step()  # writes the cache
    path = only_cache_file(cache_dir)
    np.save(path, np.full(shape, np.nan))
    with pytest.warns(ForceMapCacheWarning, match=path.name):
        got = first_step()
    registry._spline_map_of.cache_clear()
    for a, b in zip(got, reference, strict=True):
        np.testing.assert_array_equal(a, b)


def write_table(path, scale: float = 1.0, drag: bool = False) -> None:
    """The point dipole's forces (times ``scale``) as a CSV; with ``drag``, a drag column and two comments."""
    hh, gg = np.meshgrid(H, G, indexing="ij")
    lift, guidance = point_dipole_l_corner(hh, gg)
    columns = [hh.ravel(), gg.ravel(), scale * lift.ravel(), scale * guidance.ravel()]
    header = "h_m,g_m,lift_N,guidance_N"
    if drag:
        columns.append(0.01 * scale * lift.ravel())
        header = "# source: a test\n# speed_m_s: 30\n" + header + ",drag_N"
    np.savetxt(path, np.column_stack(columns), delimiter=",", header=header, comments="", fmt="%.17g")


def static_forces(model) -> tuple[np.ndarray, np.ndarray]:
    forces = model.static_map.evaluate(*POINTS, derivatives=False)
    return forces.lift, forces.guidance


def test_a_rewritten_csv_gives_the_new_forces(cache_dir, tmp_path, monkeypatch):
    """The same path, rewritten in the same process with forces 1.5 times as large: the model follows the
    file (the in-process map was keyed by path alone) and equals a map built afresh from the new file."""
    path = tmp_path / "measured.csv"
    write_table(path)
    before = static_forces(make_force_model("tabulated", table=path))
    write_table(path, scale=1.5)
    after = static_forces(make_force_model("tabulated", table=path))
    monkeypatch.setattr(static_map, "data_cache_directory", lambda: None)
    afresh = SplineForceMap(ForceTable.from_csv(path)).evaluate(*POINTS, derivatives=False)
    np.testing.assert_array_equal(after[0], afresh.lift)
    np.testing.assert_array_equal(after[1], afresh.guidance)
    np.testing.assert_allclose(after[0], 1.5 * before[0], rtol=1e-12)  # (splines are linear in the data)


def test_the_disk_cache_is_keyed_by_the_table_not_its_path(cache_dir, tmp_path, monkeypatch):
    """The same numbers under another name load the first file's polynomials; other numbers under the first
    name get their own file."""
    write_table(tmp_path / "a.csv")
    make_force_model("tabulated", table=tmp_path / "a.csv")
    (tmp_path / "b.csv").write_bytes((tmp_path / "a.csv").read_bytes())
    with monkeypatch.context() as patch:
        patch.setattr(static_map.TensorSplines, "__init__", lambda *a, **k: pytest.fail("fitted, not loaded"))
        make_force_model("tabulated", table=tmp_path / "b.csv")
    assert len(list(cache_dir.glob(f"{static_map.CACHE_PREFIX}*.npy"))) == 1
    assert len(list(cache_dir.glob(f"{static_map.TABLE_CACHE_PREFIX}*.npy"))) == 1
    write_table(tmp_path / "a.csv", scale=2.0)
    make_force_model("tabulated", table=tmp_path / "a.csv")
    assert len(list(cache_dir.glob(f"{static_map.CACHE_PREFIX}*.npy"))) == 2
    assert len(list(cache_dir.glob(f"{static_map.TABLE_CACHE_PREFIX}*.npy"))) == 2


def parsed_afresh(path, monkeypatch) -> ForceTable:
    """The table of the CSV at ``path`` read with no cache anywhere (what every cached read must equal)."""
    with monkeypatch.context() as patch:
        patch.setattr(static_map, "data_cache_directory", lambda: None)
        return ForceTable.from_csv(path)


def assert_same_table(a: ForceTable, b: ForceTable) -> None:
    for name in ("h", "g", "lift", "guidance", "drag"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert (a.metadata, a.source, a.speed) == (b.metadata, b.source, b.speed)


@pytest.mark.parametrize("drag", [False, True])
def test_a_parsed_table_is_cached_and_equals_the_parse(cache_dir, tmp_path, monkeypatch, drag):
    """The second read of a CSV comes from the cache, not the parser, and is the parsed table to the bit
    (grid, forces, drag, comments); another name for the same text reuses the file."""
    write_table(tmp_path / "a.csv", drag=drag)
    first = ForceTable.from_csv(tmp_path / "a.csv")
    assert (first.drag is not None, bool(first.metadata)) == (drag, drag)
    assert_same_table(first, parsed_afresh(tmp_path / "a.csv", monkeypatch))
    (tmp_path / "b.csv").write_bytes((tmp_path / "a.csv").read_bytes())
    with monkeypatch.context() as patch:
        patch.setattr(ForceTable, "_parse", lambda *a: pytest.fail("parsed, not loaded"))
        again = ForceTable.from_csv(tmp_path / "b.csv", speed=30.0)
    assert_same_table(again, dataclasses.replace(parsed_afresh(tmp_path / "b.csv", monkeypatch), speed=30.0))
    assert len(list(cache_dir.glob(f"{static_map.TABLE_CACHE_PREFIX}*.npy"))) == 1


def test_a_damaged_table_cache_is_read_again(cache_dir, tmp_path, monkeypatch):
    """One flipped bit in the cached forces, and a cache whose checksum holds but whose lift has another
    shape: each warns, reads the CSV again (equal to a fresh parse) and rewrites the file."""
    write_table(tmp_path / "a.csv")
    ForceTable.from_csv(tmp_path / "a.csv")
    (path,) = cache_dir.glob(f"{static_map.TABLE_CACHE_PREFIX}*.npy")
    damaged = bytearray(path.read_bytes())
    damaged[len(damaged) // 2] ^= 0x01
    path.write_bytes(bytes(damaged))
    with pytest.warns(ForceMapCacheWarning, match=rf"force-table cache .*{path.name}: checksum mismatch; reading"):
        got = ForceTable.from_csv(tmp_path / "a.csv")
    assert_same_table(got, parsed_afresh(tmp_path / "a.csv", monkeypatch))
    arrays, _ = static_map._read_cache(path)  # (rewritten whole)
    arrays[2] = arrays[2][:-1].copy()  # lift one row short, behind a checksum of its own
    static_map._save_atomically(path, arrays)
    with pytest.warns(ForceMapCacheWarning, match=r"ForceTable.lift has shape \(13, 12\)"):
        got = ForceTable.from_csv(tmp_path / "a.csv")
    assert_same_table(got, parsed_afresh(tmp_path / "a.csv", monkeypatch))


def test_a_cache_file_under_another_tables_name_is_refused(cache_dir, tmp_path, monkeypatch):
    """Table a's intact cache file copied to the name table b's text keys (a restored or synced cache folder):
    b's read warns and parses b, not a's forces; the same for a fit's file."""
    write_table(tmp_path / "a.csv")
    write_table(tmp_path / "b.csv", scale=2.0)
    ForceTable.from_csv(tmp_path / "a.csv")
    (a_file,) = cache_dir.glob(f"{static_map.TABLE_CACHE_PREFIX}*.npy")
    b_file = static_map._table_cache_path((tmp_path / "b.csv").read_text())
    b_file.write_bytes(a_file.read_bytes())
    with pytest.warns(ForceMapCacheWarning, match=rf"{b_file.name}: checksum mismatch"):
        got = ForceTable.from_csv(tmp_path / "b.csv")
    assert_same_table(got, parsed_afresh(tmp_path / "b.csv", monkeypatch))
    for path in cache_dir.glob("*.npy"):
        path.unlink()
    SplineForceMap(ForceTable.from_function(point_dipole_l_corner, H, G))
    (fit_a,) = cache_dir.glob(f"{static_map.CACHE_PREFIX}*.npy")
    other = ForceTable.from_function(lambda h, g: point_dipole_l_corner(h, 2.0 * g), H, G)
    unfitted = SplineForceMap.__new__(SplineForceMap)  # (only to name the file other's fit would be cached in)
    unfitted.table = other
    unfitted._cache_path().write_bytes(fit_a.read_bytes())  # (the same shape: only the key tells them apart)
    with pytest.warns(ForceMapCacheWarning, match="checksum mismatch; refitting"):
        refitted = SplineForceMap(other)
    np.testing.assert_array_equal(refitted._compiled.coefficients, fresh_fit(other, monkeypatch))


def test_a_csv_that_fails_its_checks_is_never_cached(cache_dir, tmp_path):
    """A table with a hole (an empty lift cell) is refused with the same ValueError at every read, and leaves
    no cache file (a cached copy would be blamed on the cache at the next read)."""
    write_table(tmp_path / "holes.csv")
    lines = (tmp_path / "holes.csv").read_text().splitlines()
    h, g, _, guidance = lines[5].split(",")
    lines[5] = f"{h},{g},,{guidance}"
    (tmp_path / "holes.csv").write_text("\n".join(lines) + "\n")
    for _ in range(2):
        with pytest.raises(ValueError, match=r"holes\.csv', line 6: the lift_N field is empty"):
            ForceTable.from_csv(tmp_path / "holes.csv")
    assert not list(cache_dir.glob(f"{static_map.TABLE_CACHE_PREFIX}*.npy"))


def test_a_header_that_claims_a_huge_array_is_refitted(cache_dir, table, monkeypatch):
    """A damaged array header asking for ~70 TiB: a warning and a refit, not a MemoryError."""
    SplineForceMap(table)
    path = only_cache_file(cache_dir)
    with open(path, "wb") as stream:
        np.save(stream, np.zeros(32, dtype=np.uint8))
        np.lib.format.write_array_header_1_0(stream, {"descr": "<f8", "fortran_order": False, "shape": (10**13,)})
    with pytest.warns(ForceMapCacheWarning, match="unreadable"):
        refitted = SplineForceMap(table)
    np.testing.assert_array_equal(refitted._compiled.coefficients, fresh_fit(table, monkeypatch))


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail (instead of hanging the suite) if the block takes longer than ``seconds``: an open of a FIFO waits
    for a writer for ever, and SIGALRM's handler interrupts it."""

    def expire(signum, frame):
        raise RuntimeError(f"still blocked after {seconds} s")  # (not an OSError: the cache reader catches those)

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def test_a_fifo_in_place_of_a_fit_cache_is_refitted_not_waited_on(cache_dir, table, monkeypatch):
    """A FIFO where the fitted polynomials' file was is never opened for reading: a warning, a refit equal to the
    fresh fit, and a regular file in its place."""
    SplineForceMap(table)
    path = only_cache_file(cache_dir)
    path.unlink()
    os.mkfifo(path)
    with deadline(30), pytest.warns(ForceMapCacheWarning, match=rf"{path.name}: unreadable .*not a regular file"):
        refitted = SplineForceMap(table)
    np.testing.assert_array_equal(refitted._compiled.coefficients, fresh_fit(table, monkeypatch))
    assert stat.S_ISREG(path.stat().st_mode)
    assert_loaded_without_fit(table, monkeypatch)


def test_a_fifo_in_place_of_a_table_cache_is_read_again_not_waited_on(cache_dir, tmp_path, monkeypatch):
    """The same for a parsed table's cache file: the CSV is parsed again (equal to a fresh parse) and cached."""
    write_table(tmp_path / "a.csv", drag=True)
    ForceTable.from_csv(tmp_path / "a.csv")
    (path,) = cache_dir.glob(f"{static_map.TABLE_CACHE_PREFIX}*.npy")
    path.unlink()
    os.mkfifo(path)
    problem = rf"force-table cache .*{path.name}: unreadable .*not a regular file"
    with deadline(30), pytest.warns(ForceMapCacheWarning, match=problem):
        got = ForceTable.from_csv(tmp_path / "a.csv")
    assert_same_table(got, parsed_afresh(tmp_path / "a.csv", monkeypatch))
    assert stat.S_ISREG(path.stat().st_mode)


def test_a_cache_that_cannot_be_written_warns_once_and_the_fit_is_the_same(cache_dir, table, monkeypatch):
    """A full disk: the fit is made and used as it is (the same coefficients), nothing half-written stays, and
    one warning per folder says each process fits again."""
    import errno

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(static_map.tempfile, "mkstemp", full)
    monkeypatch.setattr(static_map, "_UNWRITABLE", set())
    with pytest.warns(ForceMapCacheWarning, match=r"cannot be written \(No space left on device\)") as caught:
        first = SplineForceMap(table)
        second = SplineForceMap(table)
    assert len(caught) == 1
    np.testing.assert_array_equal(first._compiled.coefficients, fresh_fit(table, monkeypatch))
    np.testing.assert_array_equal(second._compiled.coefficients, first._compiled.coefficients)
    assert not list(cache_dir.glob("*"))
