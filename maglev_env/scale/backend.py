"""Chunked batch work on a backend: ``local`` (this process) or ``ray`` (Ray tasks, a laptop or a cluster).

A batch (the points of a map, the episodes of an evaluation) is cut into chunks; ``function(shared, chunk)``
computes one chunk's result, on either backend the same function on the same inputs, so the results are
the same. :func:`run_chunks` returns the results in chunk order and shows progress. With a
:class:`ChunkStore`, every finished chunk is written to a folder (atomically) as it arrives and a rerun of
the same job loads those and computes only the missing ones: an interrupted job resumes.

On Ray every chunk is one task, retried by Ray when its worker dies or its node is lost
(:data:`MAX_RETRIES` times); an exception raised by the function itself is deterministic and reported at
once (finished chunks are kept). Ray is imported only when the ``ray`` backend is used: it is the optional
``ray`` extra.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import maglev_env
from maglev_env.io import to_json, write_bytes_atomic, write_text_atomic

BACKENDS = ("local", "ray")
"""Backend names (``--backend``)."""
MAX_RETRIES = 3
"""Times Ray runs a chunk again after its worker died."""
RAY_EXTRA = 'pip install -e ".[ray]"'
"""How to install the ``ray`` extra (named in the error when Ray is missing)."""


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


def job_key(*parts: Any) -> str:
    """A digest naming one job: its kind, inputs and the package version (bytes taken as they are, anything
    else by its ``repr``)."""
    digest = hashlib.sha256(maglev_env.__version__.encode())
    for part in parts:
        digest.update(part if isinstance(part, bytes) else repr(part).encode())
        digest.update(b"\0")
    return digest.hexdigest()


MANIFEST = "manifest.json"
DAMAGED = object()
"""What :meth:`ChunkStore.load` returns for a chunk that failed its check."""


class ChunkStore:
    """A folder of finished chunks of one job: ``manifest.json`` (the job's key and chunk count) and
    ``chunk-<i>.pkl`` with its SHA-256 in ``chunk-<i>.sha256``, each written to a temporary name and renamed
    into place; a chunk that fails its check is computed again. A folder holding another job is refused (its
    chunks would be wrong results)."""

    def __init__(self, folder: str | Path, key: str, n_chunks: int, description: dict[str, Any]) -> None:
        self.folder = Path(folder)
        self.key, self.n_chunks = key, n_chunks
        manifest = self.folder / MANIFEST
        if manifest.exists():
            try:
                found = json.loads(manifest.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise BackendError(f"{manifest}: not readable ({exc}); remove the folder or choose another") from None
            if found.get("key") != key or found.get("chunks") != n_chunks:
                raise BackendError(
                    f"{self.folder} holds the chunks of another job ({found.get('description')}); give a new "
                    "folder, or remove it to start again"
                )
        else:
            if self.folder.exists() and any(self.folder.iterdir()):
                raise BackendError(f"{self.folder} is not empty and holds no {MANIFEST}: give an empty or new folder")
            document = {"key": key, "chunks": n_chunks, "description": description, "version": maglev_env.__version__}
            write_text_atomic(manifest, to_json(document))

    def path(self, index: int) -> Path:
        return self.folder / f"chunk-{index:06d}.pkl"

    def digest_path(self, index: int) -> Path:
        return self.folder / f"chunk-{index:06d}.sha256"

    def done(self) -> list[int]:
        """Indices of the chunks already stored (with their digest)."""
        return [i for i in range(self.n_chunks) if self.path(i).is_file() and self.digest_path(i).is_file()]

    def load(self, index: int) -> Any:
        """A stored chunk, verified against its SHA-256; :data:`DAMAGED` (with a :class:`ChunkStoreWarning`)
        for one that is damaged, which is then computed again."""
        try:
            data = self.path(index).read_bytes()
            expected = self.digest_path(index).read_text().strip()
            if hashlib.sha256(data).hexdigest() != expected:
                raise ValueError("its SHA-256 differs from the one written with it")
            return pickle.loads(data)
        except (OSError, ValueError, pickle.UnpicklingError, EOFError) as exc:
            warnings.warn(f"{self.path(index)} is damaged ({exc}); computing it again", ChunkStoreWarning, stacklevel=3)
            return DAMAGED

    def save(self, index: int, result: Any) -> None:
        data = pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL)
        write_text_atomic(self.digest_path(index), hashlib.sha256(data).hexdigest() + "\n")
        write_bytes_atomic(self.path(index), data)


def run_chunks(
    function: Callable[[Any, Any], Any],
    shared: Any,
    chunks: Sequence[Any],
    backend: Backend | None = None,
    *,
    store: ChunkStore | None = None,
    progress: bool = False,
    description: str = "chunks",
) -> list[Any]:
    """``[function(shared, chunk) for chunk in chunks]`` on ``backend`` (default local), chunks already in
    ``store`` loaded instead of computed and new ones saved as they finish. ``function`` must be importable
    by name (a module-level function) for Ray; ``shared`` is sent to the workers once."""
    backend = backend or Backend()
    results: dict[int, Any] = {}
    if store is not None:
        if store.n_chunks != len(chunks):
            raise ValueError(f"the store is for {store.n_chunks} chunks, this job has {len(chunks)}")
        for index in store.done():
            result = store.load(index)
            if result is not DAMAGED:
                results[index] = result
    todo = [i for i in range(len(chunks)) if i not in results]
    bar = _progress(len(chunks), len(results), description, progress)
    try:
        run = _run_local if backend.name == "local" else _run_ray
        for index, result in run(function, shared, chunks, todo, backend):
            if store is not None:
                store.save(index, result)
            results[index] = result
            bar.update(1)
    finally:
        bar.close()
    return [results[i] for i in range(len(chunks))]


def _run_local(
    function: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any], todo: list[int], backend: Backend
) -> Iterator[tuple[int, Any]]:
    for index in todo:
        yield index, function(shared, chunks[index])


def ray_module() -> Any:
    """``ray``, or a :class:`BackendError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise BackendError(f"the ray backend needs Ray, which is not installed: {RAY_EXTRA}") from None
    return ray


def ensure_ray(address: str | None = None) -> Any:
    """Connect to Ray (start a local one if ``address`` is ``None`` and none runs in this process)."""
    ray = ray_module()
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {address!r}" if address else "a local Ray"
            raise BackendError(f"cannot start or reach {where}: {exc}") from None
    return ray


def _versioned(function: Callable[[Any, Any], Any], shared: Any, chunk: Any) -> tuple[str, Any]:
    """A chunk's result with the package version of the worker that computed it (a cluster node with another
    maglev_env would compute other numbers)."""
    return maglev_env.__version__, function(shared, chunk)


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
                    version, result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:  # the function raised: the same error as local
                    raise (exc.cause if isinstance(exc.cause, Exception) else exc) from None
                except ray.exceptions.RayError as exc:
                    raise BackendError(
                        f"chunk {index} failed on Ray after {backend.max_retries} retries: {exc}"
                    ) from None
                if version != maglev_env.__version__:
                    raise BackendError(
                        f"a Ray worker runs maglev_env {version}, this process {maglev_env.__version__}: install "
                        "the same version on every node"
                    )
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

    def run(
        self,
        function: Callable[[Any, tuple[int, int]], Any],
        shared: Any,
        n: int,
        *,
        default_chunk: int,
        key: str,
        description: dict[str, Any],
        what: str,
    ) -> list[Any]:
        """``function(shared, (start, stop))`` over ``range(n)`` cut into chunks, results in order."""
        size = self.chunk_size or default_chunk
        bounds = chunk_bounds(n, size)
        key = job_key(key, size)  # (chunks of another size hold other points)
        store = None if self.store is None else ChunkStore(self.store, key, len(bounds), {**description, "chunk": size})
        return run_chunks(function, shared, bounds, self.backend, store=store, progress=self.progress, description=what)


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
