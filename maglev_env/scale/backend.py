"""Chunked batch work on a backend: ``local`` (this process) or ``ray`` (Ray tasks, a laptop or a cluster).

A batch (the points of a map, the episodes of an evaluation) is cut into chunks; ``function(shared, chunk)``
computes one chunk's result, on either backend the same function on the same inputs, so the results are
the same. :func:`run_chunks` returns the results in chunk order and shows progress. With a
:class:`ChunkStore`, every finished chunk is written to a folder (atomically) as it arrives and a rerun of
the same job loads those and computes only the missing ones: an interrupted job resumes.

A job is named by a :func:`job_key` over what decides its numbers: its inputs (a force model by its content,
:func:`model_fingerprint`), the package version and the digest of the package's sources; a folder of another
key is refused. Every chunk file is data (:mod:`maglev_env.scale.codec`, an ``.npz`` read without pickles)
carrying its job key, its index and its bounds, checked on load against its slot together with its item
count; a chunk that fails any check is computed again, never merged.

On Ray every chunk is one task, retried by Ray when its worker dies or its node is lost
(:data:`MAX_RETRIES` times); an exception raised by the function itself is deterministic and reported at
once (finished chunks are kept). A worker running other maglev_env code (another version or other sources)
is refused. Ray is imported only when the ``ray`` backend is used: it is the optional ``ray`` extra.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import maglev_env
from maglev_env import _jit
from maglev_env.forces.registry import resolve_force_model
from maglev_env.io import to_json, write_bytes_atomic, write_text_atomic
from maglev_env.scale.codec import CodecError, pack, unpack
from maglev_env.vehicles import vehicle_spec

BACKENDS = ("local", "ray")
"""Backend names (``--backend``)."""
MAX_RETRIES = 3
"""Times Ray runs a chunk again after its worker died."""
RAY_EXTRA = 'pip install -e ".[ray]"'
"""How to install the ``ray`` extra (named in the error when Ray is missing)."""
CONNECT_TIMEOUT_S = 30.0
"""Time limit on reaching a Ray cluster at an address (:func:`ensure_ray`)."""
REACH_TIMEOUT_S = 10.0
"""Part of :data:`CONNECT_TIMEOUT_S` for the first TCP connection to the address: a host that drops the
connection fails after this long, one that refuses it (nothing listens) at once."""
RAY_IMPORT_SETTINGS = {"RAY_gcs_rpc_server_connect_timeout_s": "5", "RAY_py_gcs_connect_timeout_s": "15"}
"""Ray's limits on one connection to a GCS, 5 s to open its channel and 15 s for its first answer (Ray's
default: 30 s), in the environment when :func:`ray_module` imports Ray (Ray reads them at its import), each
unless already set."""
RAY_CONNECT_SETTINGS = {"RAY_gcs_server_port_wait_time_s": "1", "RAY_CLIENT_MAX_CONNECTION_TIMEOUT_S": "10"}
"""Ray's limits while :func:`ensure_ray` connects to an address, each unless already set: one attempt at the
cluster's GCS (Ray's default is 20), and at most 10 s per attempt of a ``ray://`` client (read when
``ray.init`` imports its client)."""


class ChunkStoreWarning(UserWarning):
    """A stored chunk failed its check and is computed again."""


class BackendError(ValueError):
    """A backend that cannot be used (Ray missing, a cluster unreachable, a store of another job)."""


@dataclass(frozen=True)
class Backend:
    """Where chunks run: ``name`` in :data:`BACKENDS`; ``address`` of a Ray cluster (``None``: a local Ray
    started for this process, or the one already running in it; ``"auto"``: the cluster this machine belongs
    to; ``"ray://head:10001"``: a remote one)."""

    name: str = "local"
    address: str | None = None
    max_retries: int = MAX_RETRIES

    def __post_init__(self) -> None:
        if self.name not in BACKENDS:
            raise BackendError(f"backend {self.name!r} is not one of {list(BACKENDS)}")
        if self.address is not None and self.name != "ray":
            raise BackendError(f"an address ({self.address!r}) is for the ray backend only (this is {self.name!r})")


def chunk_bounds(n: int, chunk_size: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` covering ``range(n)`` in pieces of ``chunk_size`` (the last may be shorter)."""
    if not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk size must be a positive integer, got {chunk_size!r}")
    return [(start, min(start + chunk_size, n)) for start in range(0, n, chunk_size)]


def source_stamp() -> str:
    """The digest of this package's source files (:data:`maglev_env._jit.PACKAGE_STAMP`), in hex: code of the
    same version with other sources computes other numbers."""
    return _jit.PACKAGE_STAMP.hex()


def job_key(*parts: Any) -> str:
    """A digest naming one job: its kind and inputs, the package version and the digest of its sources (bytes
    taken as they are, anything else by its ``repr``: a force model enters by :func:`model_fingerprint`)."""
    digest = hashlib.sha256(maglev_env.__version__.encode())
    digest.update(b"\0" + _jit.PACKAGE_STAMP + b"\0")
    for part in parts:
        digest.update(part if isinstance(part, bytes) else repr(part).encode())
        digest.update(b"\0")
    return digest.hexdigest()


def model_fingerprint(model: Any, default_preset: str) -> str | None:
    """The content fingerprint of the force model a job runs with ``model`` (``None``: ``default_preset``; a
    preset name or path: resolved as the vehicles resolve it, reading the files as they are now; a model:
    itself); ``None`` for a model without a ``fingerprint`` method, whose results no store can keep."""
    resolved = resolve_force_model(default_preset if model is None else model)
    fingerprint = getattr(resolved, "fingerprint", None)
    return fingerprint() if callable(fingerprint) else None


MANIFEST = "manifest.json"
DAMAGED = object()
"""What :meth:`ChunkStore.load` returns for a chunk that failed its check."""


class ChunkStore:
    """A folder of finished chunks of one job: ``manifest.json`` (the job's key and chunk count) and
    ``chunk-<i>.npz`` (:func:`maglev_env.scale.codec.pack`: the result as plain arrays, with the job key, the
    index and the bounds ``(start, stop)`` of its slot) with its SHA-256 in ``chunk-<i>.sha256``, each written
    to a temporary name and renamed into place. A chunk that is damaged or not its slot's (another job's,
    another index's, other bounds, another item count) is computed again. A folder holding another job is
    refused (its chunks would be wrong results)."""

    def __init__(
        self, folder: str | Path, key: str, bounds: Sequence[tuple[int, int]], description: dict[str, Any]
    ) -> None:
        self.folder = Path(folder)
        self.key = key
        self.bounds = [(int(start), int(stop)) for start, stop in bounds]
        self.n_chunks = len(self.bounds)
        manifest = self.folder / MANIFEST
        if manifest.exists():
            try:
                found = json.loads(manifest.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise BackendError(f"{manifest}: not readable ({exc}); remove the folder or choose another") from None
            if not isinstance(found, dict) or found.get("key") != key or found.get("chunks") != self.n_chunks:
                described = found.get("description") if isinstance(found, dict) else None
                raise BackendError(
                    f"{self.folder} holds the chunks of another job ({described}; or of the same job with another "
                    "force model or other maglev_env code); give a new folder, or remove it to start again"
                )
        else:
            if self.folder.exists() and any(self.folder.iterdir()):
                raise BackendError(f"{self.folder} is not empty and holds no {MANIFEST}: give an empty or new folder")
            document = {
                "key": key,
                "chunks": self.n_chunks,
                "description": description,
                "version": maglev_env.__version__,
                "source": source_stamp(),
            }
            write_text_atomic(manifest, to_json(document))

    def path(self, index: int) -> Path:
        return self.folder / f"chunk-{index:06d}.npz"

    def digest_path(self, index: int) -> Path:
        return self.folder / f"chunk-{index:06d}.sha256"

    def done(self) -> list[int]:
        """Indices of the chunks already stored (with their digest)."""
        return [i for i in range(self.n_chunks) if self.path(i).is_file() and self.digest_path(i).is_file()]

    def header(self, index: int) -> dict[str, Any]:
        """What a chunk file carries of its slot: the job key, the index and the bounds."""
        start, stop = self.bounds[index]
        return {"key": self.key, "index": index, "start": start, "stop": stop}

    def load(self, index: int, count: Callable[[Any], int] | None = None) -> Any:
        """A stored chunk, verified against its SHA-256, read as data and checked against its slot (job key,
        index, bounds and, with ``count``, the number of items of its result); :data:`DAMAGED` (with a
        :class:`ChunkStoreWarning`) for one that fails, which is then computed again."""
        try:
            data = self.path(index).read_bytes()
            expected = self.digest_path(index).read_text().strip()
            if hashlib.sha256(data).hexdigest() != expected:
                raise CodecError("its SHA-256 differs from the one written with it")
            header, result = unpack(data)
        except (OSError, CodecError) as exc:
            return self._refuse(index, f"is damaged ({exc})")
        problem = self._misplaced(index, header, result, count)
        return result if problem is None else self._refuse(index, f"is not this slot's: {problem}")

    def _misplaced(
        self, index: int, header: dict[str, Any], result: Any, count: Callable[[Any], int] | None
    ) -> str | None:
        """Why a chunk read from slot ``index`` does not belong there (``None``: it does)."""
        start, stop = self.bounds[index]
        if header.get("key") != self.key:
            return f"it holds a chunk of another job (key {str(header.get('key'))[:12]}...)"
        if header.get("index") != index:
            return f"it holds chunk {header.get('index')} of this job"
        if (header.get("start"), header.get("stop")) != (start, stop):
            return f"it holds items {header.get('start')} to {header.get('stop')}, its slot {start} to {stop}"
        if count is not None:
            try:
                items = count(result)
            except (TypeError, AttributeError, KeyError, IndexError) as exc:
                return f"its result has no item count ({type(exc).__name__}: {exc})"
            if items != stop - start:
                return f"it holds {items} items, its slot holds {stop - start}"
        return None

    def _refuse(self, index: int, reason: str) -> Any:
        warnings.warn(
            f"chunk {index} ({self.path(index)}) {reason}; computing it again", ChunkStoreWarning, stacklevel=4
        )
        return DAMAGED

    def save(self, index: int, result: Any) -> None:
        """Write chunk ``index``'s result as data with its slot (a :class:`~maglev_env.scale.codec.CodecError`
        for a result that is not data the codec writes)."""
        data = pack(result, self.header(index))
        write_text_atomic(self.digest_path(index), hashlib.sha256(data).hexdigest() + "\n")
        write_bytes_atomic(self.path(index), data)


def run_chunks(
    function: Callable[[Any, Any], Any],
    shared: Any,
    chunks: Sequence[Any],
    backend: Backend | None = None,
    *,
    store: ChunkStore | None = None,
    count: Callable[[Any], int] | None = None,
    progress: bool = False,
    description: str = "chunks",
) -> list[Any]:
    """``[function(shared, chunk) for chunk in chunks]`` on ``backend`` (default local), chunks already in
    ``store`` loaded instead of computed and new ones saved as they finish. ``function`` must be importable
    by name (a module-level function) for Ray; ``shared`` is sent to the workers once. With ``count`` (the
    number of items of a result) every chunk is a ``(start, stop)`` pair and every result, loaded or
    computed, must hold ``stop - start`` items; with ``store`` the chunks are the store's bounds."""
    backend = backend or Backend()
    results: dict[int, Any] = {}
    if store is not None:
        if [tuple(chunk) for chunk in chunks] != store.bounds:
            raise ValueError(f"the store is for the chunks {store.bounds[:3]}... of {store.n_chunks}, not this job's")
        for index in store.done():
            result = store.load(index, count)
            if result is not DAMAGED:
                results[index] = result
    todo = [i for i in range(len(chunks)) if i not in results]
    bar = _progress(len(chunks), len(results), description, progress)
    try:
        run = _run_local if backend.name == "local" else _run_ray
        for index, result in run(function, shared, chunks, todo, backend):
            if count is not None:
                _check_count(index, chunks[index], result, count)
            if store is not None:
                store.save(index, result)
            results[index] = result
            bar.update(1)
    finally:
        bar.close()
    return [results[i] for i in range(len(chunks))]


def _check_count(index: int, bounds: tuple[int, int], result: Any, count: Callable[[Any], int]) -> None:
    """A computed chunk holds one item per index of its bounds (else the job's function is wrong: an error,
    not a result merged short)."""
    start, stop = bounds
    items = count(result)
    if items != stop - start:
        raise RuntimeError(f"chunk {index} (items {start} to {stop}) returned {items} items, not {stop - start}")


def _run_local(
    function: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any], todo: list[int], backend: Backend
) -> Iterator[tuple[int, Any]]:
    for index in todo:
        yield index, function(shared, chunks[index])


def ray_module() -> Any:
    """``ray`` (imported under :data:`RAY_IMPORT_SETTINGS`), or a :class:`BackendError` saying how to install
    it."""
    try:
        with _environment(RAY_IMPORT_SETTINGS):
            import ray
    except ImportError:
        raise BackendError(f"the ray backend needs Ray, which is not installed: {RAY_EXTRA}") from None
    return ray


def ensure_ray(address: str | None = None) -> Any:
    """Connect to Ray (start a local one if ``address`` is ``None`` and none runs in this process). Reaching
    an ``address`` has a time limit, :data:`CONNECT_TIMEOUT_S`: a TCP connection to it first
    (:data:`REACH_TIMEOUT_S`), then Ray's own connection under :data:`RAY_IMPORT_SETTINGS` (where Ray was
    imported by :func:`ray_module`) and :data:`RAY_CONNECT_SETTINGS`; a :class:`BackendError` naming the
    address and the limit when it fails."""
    if address is None:
        ray = ray_module()
        if not ray.is_initialized():
            try:
                ray.init(include_dashboard=False, logging_level="ERROR", log_to_driver=False)
            except (OSError, RuntimeError, ValueError) as exc:
                raise BackendError(f"cannot start a local Ray: {exc}") from None
        return ray
    with _environment(RAY_CONNECT_SETTINGS):
        ray = ray_module()
        if ray.is_initialized():
            return ray
        start = time.monotonic()
        _check_reachable(address)
        try:
            ray.init(address=address, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
        except (OSError, RuntimeError, ValueError) as exc:
            raise BackendError(
                f"cannot reach the Ray cluster at {address!r} within {CONNECT_TIMEOUT_S:g} s (gave up after "
                f"{time.monotonic() - start:.0f} s): {exc}"
            ) from None
    return ray


@contextmanager
def _environment(settings: dict[str, str]) -> Iterator[None]:
    """``settings`` in the environment (those not already set), removed again after."""
    added = {name: value for name, value in settings.items() if name not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


def _check_reachable(address: str) -> None:
    """A :class:`BackendError` unless a TCP connection to ``address`` (``host:port`` or ``ray://host:port``)
    opens within :data:`REACH_TIMEOUT_S`; ``auto`` and other forms are left to Ray."""
    target = address.removeprefix("ray://").rstrip("/")
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        return
    host = host.removeprefix("[").removesuffix("]")
    try:
        with socket.create_connection((host, int(port)), timeout=REACH_TIMEOUT_S):
            pass
    except OSError as exc:
        raise BackendError(
            f"cannot reach the Ray cluster at {address!r} within {CONNECT_TIMEOUT_S:g} s: nothing answers at "
            f"{host}:{port} ({exc.strerror or type(exc).__name__}); is the head running and the address right?"
        ) from None


def _versioned(function: Callable[[Any, Any], Any], shared: Any, chunk: Any) -> tuple[str, str, Any]:
    """A chunk's result with the package version and source digest of the worker that computed it (a cluster
    node with other maglev_env code would compute other numbers: :func:`check_worker`)."""
    return maglev_env.__version__, source_stamp(), function(shared, chunk)


def check_worker(version: str, stamp: str) -> None:
    """A :class:`BackendError` unless a worker's maglev_env ``version`` and source ``stamp`` are this
    process's."""
    if version != maglev_env.__version__:
        raise BackendError(
            f"a Ray worker runs maglev_env {version}, this process {maglev_env.__version__}: install the same "
            "code on every node"
        )
    if stamp != source_stamp():
        raise BackendError(
            f"a Ray worker runs maglev_env {version} from other sources (source digest {stamp[:12]}..., this "
            f"process {source_stamp()[:12]}...): install the same code on every node (a local Ray's workers "
            "read the sources when they start: were they edited since this process started?)"
        )


def _run_ray(
    function: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any], todo: list[int], backend: Backend
) -> Iterator[tuple[int, Any]]:
    ray = ensure_ray(backend.address)
    task = ray.remote(max_retries=backend.max_retries, retry_exceptions=False)(_versioned)
    shared_ref = ray.put(shared)
    function_ref = ray.put(function)
    pending = {task.remote(function_ref, shared_ref, chunks[i]): i for i in todo}
    try:
        while pending:
            finished, _ = ray.wait(list(pending), num_returns=1)
            for ref in finished:
                index = pending.pop(ref)
                try:
                    version, stamp, result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:  # the function raised: the same error as local
                    raise (exc.cause if isinstance(exc.cause, Exception) else exc) from None
                except ray.exceptions.RayError as exc:
                    raise BackendError(
                        f"chunk {index} failed on Ray after {backend.max_retries} retries: {exc}"
                    ) from None
                check_worker(version, stamp)
                yield index, result
    finally:
        for ref in pending:
            ray.cancel(ref)


@dataclass(frozen=True)
class Scale:
    """How a batch job runs: on which :class:`Backend`, in chunks of how many items (``None``: the job's
    default), keeping finished chunks in which folder (``store``; ``None``: none kept), with progress or not."""

    backend: Backend = Backend()
    chunk_size: int | None = None
    store: Path | None = None
    progress: bool = False

    def job_key(self, *parts: Any, force_model: Any, vehicle: Any) -> str | None:
        """The :func:`job_key` of a job of ``parts`` on ``force_model`` (``None``: the default preset of
        ``vehicle``'s kind, a parameter set) by its content (:func:`model_fingerprint`); ``None`` for a model
        without a fingerprint (a job no store can keep). A method, so the jobs' modules import no scale code."""
        model = model_fingerprint(force_model, vehicle_spec(vehicle).default_preset)
        return None if model is None else job_key(*parts, model)

    def run(
        self,
        function: Callable[[Any, tuple[int, int]], Any],
        shared: Any,
        n: int,
        *,
        default_chunk: int,
        key: str | None,
        description: dict[str, Any],
        what: str,
        count: Callable[[Any], int],
    ) -> list[Any]:
        """``function(shared, (start, stop))`` over ``range(n)`` cut into chunks, results in order; ``count``
        gives a result's number of items (each chunk's must be ``stop - start``). ``key`` (a :func:`job_key`)
        names the job in a store; ``None``, a job that cannot be named by its content, which no store keeps."""
        size = self.chunk_size or default_chunk
        bounds = chunk_bounds(n, size)
        store = None
        if self.store is not None:
            if key is None:
                raise BackendError(
                    f"the {what} job cannot be kept in a chunk store: its force model has no content fingerprint "
                    "(an EDSForceModel or a preset has); run it without a store"
                )
            key = job_key(key, size)  # (chunks of another size hold other points)
            store = ChunkStore(self.store, key, bounds, {**description, "chunk": size})
        return run_chunks(
            function,
            shared,
            bounds,
            self.backend,
            store=store,
            count=count,
            progress=self.progress,
            description=what,
        )


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, done: int, description: str, enabled: bool) -> Any:
    if not enabled:
        return _NoBar()
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm comes with the plot and train extras
        return _NoBar()
    return tqdm(total=total, initial=done, desc=description, unit="chunk", leave=False, file=sys.stderr)
