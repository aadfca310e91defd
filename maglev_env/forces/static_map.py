"""Static force maps F_L(h, g), F_G(g, h) on a rectilinear (h, g) grid, as bicubic splines.

One code path serves every static map: the magpylib L-corner image table shipped in ``maglev_env/data/``, a user's
measured table (the paper's "experimentally measured magnetic lift and guidance forces"), and the
closed-form point dipole (tabulated on the same grid, so tests can check the spline machinery against an
exact function). Interpolation and derivatives are scipy's ``RectBivariateSpline``, whose cell polynomials
are cached on disk (:meth:`SplineForceMap._cache_path`), so a process that finds them needs no scipy fit.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import tempfile
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from maglev_env._jit import PACKAGE_STAMP, data_cache_directory, open_regular_file
from maglev_env.forces.base import Array
from maglev_env.forces.bicubic import SplineData, TensorSplines
from maglev_env.units import MM, MU0

if TYPE_CHECKING:  # (scipy.interpolate is slow to import: only a fit needs it)
    from scipy.interpolate import RectBivariateSpline

REQUIRED_COLUMNS = ("h_m", "g_m", "lift_N", "guidance_N")
OPTIONAL_COLUMNS = ("drag_N",)
CSV_FORMAT = (
    "expected UTF-8 text: comment lines starting with '#', a header line naming the columns "
    "h_m, g_m, lift_N, guidance_N[, drag_N], then one line of numbers per (h, g) point"
)
"""What a force-table CSV must be (every error reading one ends with it)."""


class StaticForces(NamedTuple):
    """Static forces and their gap derivatives, each shaped like the gaps."""

    lift: Array
    guidance: Array
    lift_dh: Array
    lift_dg: Array
    guidance_dh: Array
    guidance_dg: Array


class LiftPotential(NamedTuple):
    """U(h, g) = integral of F_L from h to infinity (J), and its derivatives up to second order."""

    u: Array
    u_h: Array
    u_g: Array
    u_hh: Array
    u_hg: Array
    u_gg: Array


@dataclass(frozen=True)
class ForceTable:
    """Forces on one magnet on a rectilinear grid: ``lift[i, j]`` at ``(h[i], g[j])`` (SI units).

    ``drag`` is optional (measured tables may carry it); ``speed`` is the speed the table holds forces for
    (``None``: perfect-conductor, high-speed limit, to be scaled by a thin-sheet speed factor).
    """

    h: Array
    g: Array
    lift: Array
    guidance: Array
    drag: Array | None = None
    speed: float | None = None
    source: str = ""
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("h", "g"):
            axis = np.asarray(getattr(self, name), dtype=float)
            if axis.ndim != 1 or axis.size < 4:
                raise ValueError(f"ForceTable.{name} must be a 1-D grid of at least 4 points, got shape {axis.shape}")
            if not np.all(np.isfinite(axis)) or np.any(np.diff(axis) <= 0.0):
                raise ValueError(f"ForceTable.{name} must be finite and strictly increasing")
            if axis[0] <= 0.0:
                raise ValueError(f"ForceTable.{name} must hold positive gaps (m), got minimum {axis[0]!r}")
        shape = (np.size(self.h), np.size(self.g))
        for name in ("lift", "guidance", "drag"):
            values = getattr(self, name)
            if values is None:
                continue
            values = np.asarray(values, dtype=float)
            if values.shape != shape:
                raise ValueError(f"ForceTable.{name} has shape {values.shape}, expected (len(h), len(g)) = {shape}")
            if not np.all(np.isfinite(values)):
                raise ValueError(f"ForceTable.{name} holds NaN or infinite values")

    @classmethod
    def from_csv(cls, path: str | Path, *, speed: float | None = None, text: str | None = None) -> ForceTable:
        """Read a long-format CSV with columns ``h_m, g_m, lift_N, guidance_N[, drag_N]``.

        Lines starting with ``#`` are provenance comments (kept in ``metadata``). Rows may come in any order
        but must fill a full rectilinear grid: every (h, g) pair exactly once. ``text``: the file's contents,
        if already read (then parsed as they are; ``path`` only names the table). The parsed table is kept in
        the data cache keyed by the text (:func:`_table_cache_path`), so another process reads it without parsing.
        """
        path = Path(path)
        if text is None:
            text = decode_csv(read_csv(path), path)
        cached = _table_cache_path(text)
        parsed = None
        if cached is not None:
            parsed = _load_verified(cached, _table_from_arrays, "force-table", "reading the CSV again")
        fresh = parsed is None
        if fresh:
            parsed = cls._parse(text, str(path))
        table = cls(**parsed, speed=speed, source=str(path.name))  # (checked before it is cached)
        if fresh and cached is not None:
            _save_atomically(cached, _table_arrays(parsed))
        return table

    @staticmethod
    def _parse(text: str, name: str) -> dict:
        """The grid, forces and provenance comments of a force-table CSV's text (:meth:`from_csv`); a
        ``ValueError`` naming the file (``name``), the line and an excerpt of it if the text is not such a table."""
        lines = text.splitlines()
        comments = [line[1:].strip() for line in lines if line.startswith("#")]
        body = [(number, line) for number, line in enumerate(lines, 1) if line.strip() and not line.startswith("#")]
        if len(body) < 2:
            raise ValueError(f"force table {name!r} has no header line and data rows; {CSV_FORMAT}")
        data = _read_columns(body, name)
        h_axis, h_index = np.unique(data["h_m"], return_inverse=True)
        g_axis, g_index = np.unique(data["g_m"], return_inverse=True)
        if data.size != h_axis.size * g_axis.size or np.unique(h_index * g_axis.size + g_index).size != data.size:
            raise ValueError(
                f"force table {name!r} is not a full grid: {data.size} rows for "
                f"{h_axis.size} h values x {g_axis.size} g values"
            )

        def grid(column: str) -> Array:
            out = np.empty((h_axis.size, g_axis.size))
            out[h_index, g_index] = data[column]
            return out

        metadata = {}
        for line in comments:
            key, sep, value = line.partition(":")
            if sep:
                metadata[key.strip()] = value.strip()
        return {
            "h": h_axis,
            "g": g_axis,
            "lift": grid("lift_N"),
            "guidance": grid("guidance_N"),
            "drag": grid("drag_N") if "drag_N" in (data.dtype.names or ()) else None,
            "metadata": metadata,
        }

    @classmethod
    def from_function(
        cls, function: Callable[[Array, Array], tuple[Array, Array]], h: Array, g: Array, *, source: str = ""
    ) -> ForceTable:
        """Tabulate ``function(h, g) -> (lift, guidance)`` on the grid ``h x g``."""
        hh, gg = np.meshgrid(np.asarray(h, float), np.asarray(g, float), indexing="ij")
        lift, guidance = function(hh, gg)
        return cls(h=np.asarray(h, float), g=np.asarray(g, float), lift=lift, guidance=guidance, source=source)


def read_csv(path: Path) -> bytes:
    """The bytes of a force-table CSV; a ``ValueError`` if there is none or it is not a regular file (a FIFO would
    block the read for ever)."""
    try:
        with open_regular_file(path) as stream:
            return stream.read()
    except FileNotFoundError:
        raise ValueError(f"force table {str(path)!r} does not exist") from None
    except OSError as error:
        raise ValueError(f"force table {str(path)!r} cannot be read ({error.strerror or error})") from None


def decode_csv(content: bytes, path: str | Path) -> str:
    """A force-table CSV's bytes as text (UTF-8, a byte-order mark allowed); a short ``ValueError`` naming the
    line and byte that are not UTF-8 (a latin-1 or binary file) instead of a bare ``UnicodeDecodeError``."""
    try:
        return content.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        start = content.rfind(b"\n", 0, error.start) + 1
        line = content[start : start + 2 * EXCERPT].split(b"\n")[0].decode("utf-8", "backslashreplace")
        number = content.count(b"\n", 0, error.start) + 1
        problem = f"byte {error.start - start + 1} (0x{content[error.start]:02x}) is not UTF-8 text"
        raise _line_error(str(path), number, line, problem) from None


EXCERPT = 80
"""Characters of a bad line quoted in a CSV's error (a 1 MB line would make a 1 MB message)."""


def _line_error(name: str, number: int, line: str, problem: str) -> ValueError:
    excerpt = line if len(line) <= EXCERPT else line[:EXCERPT] + "..."
    return ValueError(f"force table {name!r}, line {number}: {problem}: {excerpt!r}; {CSV_FORMAT}")


def _read_columns(body: list[tuple[int, str]], name: str) -> np.ndarray:
    """The header line and numeric rows (with their line numbers) as a structured array: numpy's fast reader,
    or, for a file it refuses, a line-by-line read that names the first bad line (an empty field is one)."""
    number, header = body[0]
    names = [field.strip().strip("\"'").strip().replace(" ", "_") for field in header.split(",")]  # as genfromtxt
    missing = [column for column in REQUIRED_COLUMNS if column not in names]
    if missing:
        raise _line_error(name, number, header, f"the header lacks columns {missing}")
    if len(set(names)) != len(names):
        raise _line_error(name, number, header, "the header names a column twice")
    rows = body[1:]
    try:
        values = np.loadtxt([line for _, line in rows], delimiter=",", ndmin=2)
    except ValueError:
        values = None
    if values is None or values.shape[1] != len(names):
        values = np.array([_numbers(number, line, names, name) for number, line in rows])
    return np.rec.fromarrays(values.T, names=names)


def _numbers(number: int, line: str, names: list[str], name: str) -> list[float]:
    """One data line's numbers (an inline ``#`` comment dropped, as numpy's reader does)."""
    fields = line.split("#", 1)[0].split(",")
    if len(fields) != len(names):
        count = f"{len(fields)} field" + "s" * (len(fields) != 1)
        raise _line_error(name, number, line, f"{count} where the header has {len(names)}")
    values = []
    for column, text in zip(names, fields, strict=True):
        try:
            if "_" in text:  # (float() reads "1_000"; numpy's reader does not)
                raise ValueError(text)
            values.append(float(text))
        except ValueError:
            what = "empty" if not text.strip() else "not a number"
            raise _line_error(name, number, line, f"the {column} field is {what}") from None
    return values


FORCES, POTENTIAL, FORCES_AND_POTENTIAL, DRAG = slice(0, 2), slice(2, 3), slice(0, 3), slice(3, 4)
"""Which of :class:`SplineForceMap`'s compiled splines (lift, guidance, lift potential, drag) to evaluate."""


class SplineForceMap:
    """Bicubic-spline interpolation of a :class:`ForceTable`, with gap derivatives and the lift potential.

    scipy fits the splines; lift and guidance are evaluated by the compiled
    :class:`~maglev_env.forces.bicubic.TensorSplines` over the same coefficients (a test holds it to scipy's
    values). Gaps outside the table are clamped to its edge (scipy's behaviour); the vehicles detect contact
    and leaving the table themselves (:meth:`valid_gaps`).
    """

    def __init__(self, table: ForceTable) -> None:
        self.table = table
        breaks = (table.h, table.g)
        cached = self._cache_path()
        coefficients = None
        if cached is not None:
            unpack = _coefficients_of(self._coefficient_shape())
            coefficients = _load_verified(cached, unpack, "force-map", "refitting the table")
        if coefficients is not None:
            self._compiled = TensorSplines.from_coefficients(coefficients, breaks)
            return
        # Compiled evaluation of scipy's splines, in the order lift, guidance, potential (, drag).
        self._compiled = TensorSplines(list(self._splines.values()), breaks=breaks)
        if cached is not None:
            _save_atomically(cached, [self._compiled.coefficients])

    def _coefficient_shape(self) -> tuple[int, ...]:
        """``(I, J, K, 4, 4)``: cells along h and g, splines (lift, guidance, potential[, drag]), 4 x 4 terms."""
        return (np.size(self.table.h) - 1, np.size(self.table.g) - 1, 4 if self.table.drag is not None else 3, 4, 4)

    def _cache_path(self) -> Path | None:
        """Where this table's fitted cell polynomials are kept between processes (the fit needs scipy's
        interpolate, slow to import, and a fit of every table): keyed by the table's numbers, this package's
        sources and the scipy and numpy versions, so any change refits. The file holds the coefficients behind
        their SHA-256 (:func:`_load_verified`): a damaged file is refitted and rewritten, with a warning."""
        directory = data_cache_directory()
        if directory is None:
            return None
        import scipy

        key = hashlib.sha256(PACKAGE_STAMP)
        key.update(f"{scipy.__version__} {np.__version__}".encode())
        for array in (self.table.h, self.table.g, self.table.lift, self.table.guidance, self.table.drag):
            if array is None:
                key.update(b"none")
            else:  # (the shape too: two grids' axes could otherwise run together into the same bytes)
                array = np.ascontiguousarray(array, dtype=float)
                key.update(f"{array.shape}".encode() + array.tobytes())
        return directory / f"{CACHE_PREFIX}{PACKAGE_STAMP.hex()[:12]}-{key.hexdigest()[:24]}.npy"

    @functools.cached_property
    def _splines(self) -> dict[str, RectBivariateSpline]:
        """scipy's ``RectBivariateSpline`` fits (the reference the compiled splines reproduce), by name."""
        from scipy.interpolate import RectBivariateSpline

        table = self.table
        fit = {"lift": table.lift, "guidance": table.guidance, "potential": _lift_potential_grid(table)}
        if table.drag is not None:
            fit["drag"] = table.drag
        return {name: RectBivariateSpline(table.h, table.g, values, kx=3, ky=3) for name, values in fit.items()}

    @property
    def _lift(self) -> RectBivariateSpline:
        return self._splines["lift"]

    @property
    def _guidance(self) -> RectBivariateSpline:
        return self._splines["guidance"]

    @property
    def _potential(self) -> RectBivariateSpline:
        return self._splines["potential"]

    def valid_gaps(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return (float(self.table.h[0]), float(self.table.h[-1])), (float(self.table.g[0]), float(self.table.g[-1]))

    @property
    def spline_data(self) -> SplineData:
        """The compiled splines (lift, guidance, potential[, drag]) as the force kernels take them."""
        return self._compiled.data

    @property
    def has_drag(self) -> bool:
        return self.table.drag is not None

    def evaluate(self, h: Array, g: Array, *, derivatives: bool = True) -> StaticForces:
        """Lift, guidance and (unless ``derivatives=False``, then ``None``) their first derivatives at gaps
        ``h, g`` (any matching shape)."""
        if not derivatives:
            (lift,), (guidance,) = self._compiled(h, g, order=0, which=FORCES)
            return StaticForces(lift, guidance, None, None, None, None)  # type: ignore[arg-type]
        (lift, lift_dh, lift_dg), (guidance, guidance_dh, guidance_dg) = self._compiled(h, g, order=1, which=FORCES)
        return StaticForces(lift, guidance, lift_dh, lift_dg, guidance_dh, guidance_dg)

    def splines(self, h: Array, g: Array, *, order: int, potential: bool) -> Array:
        """``(K, T, *shape)``: lift, guidance (and the lift potential if ``potential``) with their derivatives
        up to ``order`` (:class:`~maglev_env.forces.bicubic.TensorSplines`), for the force model's kernel."""
        return self._compiled(h, g, order=order, which=FORCES_AND_POTENTIAL if potential else FORCES)

    def drag(self, h: Array, g: Array) -> Array:
        """Tabulated drag (N); only for tables that carry a ``drag_N`` column."""
        if not self.has_drag:
            raise ValueError(f"force table {self.table.source!r} has no drag_N column")
        return self._compiled(h, g, order=0, which=DRAG)[0, 0]

    def lift_potential(self, h: Array, g: Array, *, second_order: bool = True) -> LiftPotential:
        """U(h, g) = int_h^inf F_L(h', g) dh' and its derivatives (for the edge term); the
        second derivatives are ``None`` with ``second_order=False``."""
        values = self._compiled(h, g, order=2 if second_order else 1, which=POTENTIAL)[0]
        return LiftPotential(*values, *([None] * (6 - len(values))))  # type: ignore[arg-type]


CACHE_PREFIX = "maglev_env-force-map-"
TABLE_CACHE_PREFIX = "maglev_env-force-table-"
"""File-name prefixes of the cached fitted polynomials and of the cached parsed tables (see
:func:`_load_verified`)."""


class ForceMapCacheWarning(RuntimeWarning):
    """A cached force map or table failed its checks (damaged, truncated, of another shape): it is made again
    (refitted or re-read) and rewritten; or the cache cannot be written (a full disk): each process makes its
    data again."""


_UNWRITABLE: set[Path] = set()
"""Cache folders that could not be written in this process (warned once each)."""


def _digest(name: str, arrays: Sequence[Array]) -> Array:
    """SHA-256 of a cache file's name (which holds its key: a file copied under another table's name fails)
    and of its arrays' dtypes, shapes and bytes, as the 32 bytes stored in front of them."""
    digest = hashlib.sha256(name.encode())
    for array in arrays:
        array = np.ascontiguousarray(array)
        digest.update(f"{array.dtype.str}{array.shape}".encode())
        digest.update(array.data)
    return np.frombuffer(digest.digest(), dtype=np.uint8)


def _load_verified(path: Path, unpack: Callable[[list[Array]], tuple[Any, str]], kind: str, redo: str) -> Any:
    """What ``unpack`` makes of the arrays cached at ``path`` if the file holds them whole: the stored SHA-256
    matches, and ``unpack`` (which returns the value, or ``None`` and what is wrong) accepts their dtypes,
    shapes and values. ``None`` (make it again) if there is no file yet, or, with a
    :class:`ForceMapCacheWarning` naming the ``kind`` of cache, the file and what will ``redo`` it, if it fails
    any check."""
    try:
        arrays, problem = _read_cache(path)
        value, problem = unpack(arrays) if arrays is not None else (None, problem)
    except FileNotFoundError:
        return None
    except (OSError, ValueError, EOFError, MemoryError) as error:  # (a damaged header can claim any size)
        value, problem = None, f"unreadable ({type(error).__name__}: {error})"
    if value is None:
        warnings.warn(f"{kind} cache {path}: {problem}; {redo} and rewriting it", ForceMapCacheWarning, 3)
    return value


def _read_cache(path: Path) -> tuple[list[Array] | None, str]:
    """The arrays of a cache file if their checksum holds, or ``None`` and what is wrong (numpy's errors
    propagate)."""
    arrays = []
    with open_regular_file(path) as stream:  # (a FIFO is refused, not waited on)
        stored = np.lib.format.read_array(stream, allow_pickle=False)
        if stored.dtype != np.uint8 or stored.shape != (32,):
            return None, "no checksum in front of the data"
        while stream.peek(1)[:1]:
            arrays.append(np.lib.format.read_array(stream, allow_pickle=False))
    if not np.array_equal(_digest(path.name, arrays), stored):
        return None, "checksum mismatch"
    return arrays, ""


def _coefficients_of(shape: tuple[int, ...]) -> Callable[[list[Array]], tuple[Array | None, str]]:
    """The unpacking of a cached fit (:func:`_load_verified`): one finite float64 array of ``shape``."""

    def unpack(arrays: list[Array]) -> tuple[Array | None, str]:
        if len(arrays) != 1:
            return None, f"{len(arrays)} arrays; expected the coefficients alone"
        (coefficients,) = arrays
        if coefficients.dtype != np.dtype("<f8") or coefficients.shape != shape:
            return None, f"coefficients of {coefficients.dtype}, shape {coefficients.shape}; expected float64, {shape}"
        if not np.all(np.isfinite(coefficients)):
            return None, "non-finite coefficients"
        return coefficients, ""

    return unpack


def _table_cache_path(text: str) -> Path | None:
    """Where the parsed table of a CSV's ``text`` is kept between processes (parsing the shipped 1.2 MB table
    is a noticeable part of a start): keyed by the text, this package's sources and the numpy version."""
    directory = data_cache_directory()
    if directory is None:
        return None
    key = hashlib.sha256(PACKAGE_STAMP)
    key.update(np.__version__.encode())
    key.update(text.encode())
    return directory / f"{TABLE_CACHE_PREFIX}{PACKAGE_STAMP.hex()[:12]}-{key.hexdigest()[:24]}.npy"


def _table_arrays(parsed: dict) -> list[Array]:
    """A parsed table (:meth:`ForceTable._parse`) as the arrays of its cache file: h, g, lift, guidance, the
    provenance comments as UTF-8 JSON, and the drag if the table has one."""
    metadata = np.frombuffer(json.dumps(parsed["metadata"]).encode(), dtype=np.uint8)
    forces = [parsed[name] for name in ("h", "g", "lift", "guidance")]
    return (
        [np.asarray(a, dtype="<f8") for a in forces]
        + [metadata]
        + ([np.asarray(parsed["drag"], dtype="<f8")] if parsed["drag"] is not None else [])
    )


def _table_from_arrays(arrays: list[Array]) -> tuple[dict | None, str]:
    """The unpacking of a cached table (:func:`_load_verified`), checked as :class:`ForceTable` checks it."""
    if len(arrays) not in (5, 6) or arrays[4].dtype != np.uint8:
        return None, f"{len(arrays)} arrays; expected h, g, lift, guidance, comments[, drag]"
    h, g, lift, guidance, metadata = arrays[:5]
    parsed = {"h": h, "g": g, "lift": lift, "guidance": guidance, "drag": arrays[5] if len(arrays) == 6 else None}
    if any(a.dtype != np.dtype("<f8") for a in parsed.values() if a is not None):
        return None, "a force array that is not float64"
    try:
        parsed["metadata"] = json.loads(metadata.tobytes().decode())
        ForceTable(**parsed)
    except ValueError as error:  # (json's and UTF-8's decoding errors are ValueErrors too)
        return None, str(error)
    if not isinstance(parsed["metadata"], dict):
        return None, "comments that are not a mapping"
    return parsed, ""


def _save_atomically(path: Path, arrays: Sequence[Array]) -> None:
    """Write ``arrays`` to ``path`` behind their SHA-256 (:func:`_load_verified`), whole or not at all
    (processes making the same data at once race harmlessly), and remove what other versions of the package
    left there under the same prefix (~7 MB a fit); a cache that cannot be written is skipped, with one
    :class:`ForceMapCacheWarning` per folder and process."""
    temporary = None
    try:
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(handle, "wb") as stream:
            np.save(stream, _digest(path.name, arrays), allow_pickle=False)
            for array in arrays:
                np.save(stream, np.ascontiguousarray(array), allow_pickle=False)
        os.chmod(temporary, 0o644)  # (mkstemp's 0600 would hide it from other users of a shared install)
        os.replace(temporary, path)
        prefix = next(p for p in (CACHE_PREFIX, TABLE_CACHE_PREFIX) if path.name.startswith(p))
        version = path.name[: len(prefix) + 12]
        for stale in path.parent.glob(f"{prefix}*.npy"):
            if not stale.name.startswith(version):
                stale.unlink(missing_ok=True)
    except OSError as exc:  # (a full disk, say: no half-written file stays behind)
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)
        if path.parent not in _UNWRITABLE:
            _UNWRITABLE.add(path.parent)
            warnings.warn(
                f"maglev_env: the force-map cache in {path.parent} cannot be written ({exc.strerror or exc}); "
                "each process fits and parses its force tables again",
                ForceMapCacheWarning,
                stacklevel=3,
            )


def _lift_potential_grid(table: ForceTable) -> Array:
    """int_h^inf F_L dh' on the grid: the spline antiderivative up to the last row, plus a z^-4 tail.

    Beyond the table the lift of a magnet over a plane falls as the point dipole's, (h + t/2)^-4, whose
    integral from h_max is F_L(h_max) (h_max + t/2) / 3 (t = 6.35 mm, the magnet thickness).
    """
    from scipy.interpolate import CubicSpline

    spline = CubicSpline(table.h, table.lift, axis=0)
    antiderivative = spline.antiderivative()
    to_end = antiderivative(table.h[-1]) - antiderivative(table.h)
    tail = table.lift[-1] * (table.h[-1] + 0.5 * 6.35 * MM) / 3.0
    return to_end + tail[np.newaxis, :]


def point_dipole_l_corner(
    h: Array,
    g: Array,
    *,
    remanence: float = 1.2,
    magnet_size: tuple[float, float, float] = (50.8 * MM, 25.4 * MM, 6.35 * MM),
) -> tuple[Array, Array]:
    """Lift and guidance of a point dipole in a perfectly conducting L-corner.

    The magnet is a vertical dipole ``m = B_r V / mu0`` at its centre, ``z_c = h + t/2`` above the floor
    and ``y_c = g + w/2`` from the wall. Images: floor ``(y_c, -z_c), -m``; wall ``(-y_c, z_c), +m``;
    corner ``(-y_c, -z_c), -m``. With A = mu0 m^2 / (64 pi) the interaction energy is
    U = 2A / z^3 + A / y^3 + A (2 z^2 - y^2) / rho^5, rho^2 = y^2 + z^2, and
    F_L = -dU/dz_c, F_G = -dU/dy_c.
    """
    length, width, thickness = magnet_size
    moment = remanence * length * width * thickness / MU0
    amplitude = MU0 * moment**2 / (64.0 * math.pi)
    z = np.asarray(h, float) + 0.5 * thickness
    y = np.asarray(g, float) + 0.5 * width
    rho2 = y**2 + z**2
    rho5 = rho2**2.5
    rho7 = rho2**3.5
    corner = 2.0 * z**2 - y**2
    du_dz = -6.0 * amplitude / z**4 + amplitude * (4.0 * z / rho5 - 5.0 * corner * z / rho7)
    du_dy = -3.0 * amplitude / y**4 + amplitude * (-2.0 * y / rho5 - 5.0 * corner * y / rho7)
    return -du_dz, -du_dy
