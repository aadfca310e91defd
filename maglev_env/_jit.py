"""One place that compiles the physics kernels (numba), so every module caches them the same way, and runs
them on all cores (:func:`on_all_cores`).

Numba's disk cache keys a compiled function by its own source file only, yet the machine code holds every
kernel it calls, compiled in: after an edit (or an upgrade) of a callee's module the caller's stale code
would be loaded, with the old physics or, where a signature changed, a crash. :func:`_key_cache_by_package`
keys every maglev_env kernel by all of the package's sources instead.

A fork (``os.fork``, multiprocessing's ``"fork"``) waits for a compile running on another thread to finish:
numba's compiler lock, held at the fork, would stay held in the child, whose first compile would then hang.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import os
import sys
import threading
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numba
import numba.core.event

PACKAGE = Path(__file__).resolve().parent


def _package_stamp() -> bytes:
    """A digest of every source file of the package (paths and contents)."""
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.digest()


def _key_cache_by_package() -> None:
    """Put in front of numba's cache locators ones that stamp this package's kernels with
    :func:`_package_stamp` (numba's private locator list; if it moves, numba's own per-file keys remain)."""
    try:
        from numba.core import caching

        standard = [caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator]
        locators = caching.CacheImpl._locator_classes
    except (ImportError, AttributeError):  # pragma: no cover - a numba without these internals
        return
    stamp = PACKAGE_STAMP

    def keyed(base: type) -> type:
        class PackageLocator(base):  # type: ignore[misc, valid-type]
            def get_source_stamp(self) -> bytes:
                return stamp

            @classmethod
            def from_function(cls, py_func, py_file):  # type: ignore[no-untyped-def]
                if not Path(py_file).resolve().is_relative_to(PACKAGE):
                    return None
                return super().from_function(py_func, py_file)

        PackageLocator.__name__ = f"MaglevEnv{base.__name__}"
        return PackageLocator

    if not any(k.__name__.startswith("MaglevEnv") for k in locators):
        locators[:0] = [keyed(base) for base in standard]


PACKAGE_STAMP = _package_stamp()
"""The digest of this package's sources, computed once per process (compiled and cached data are keyed by it)."""
_key_cache_by_package()


def data_cache_directory() -> Path | None:
    """Where derived data (the force maps' fitted cell polynomials, the parsed force tables) is cached:
    ``MAGLEV_ENV_CACHE_DIR``, else ``NUMBA_CACHE_DIR`` (an empty one means a cold start for both), else the
    package's ``__pycache__`` (as numba's own cache), else ``$XDG_CACHE_HOME/maglev_env`` (``~/.cache``); None
    if none is writable."""
    chosen = os.environ.get("MAGLEV_ENV_CACHE_DIR") or os.environ.get("NUMBA_CACHE_DIR")
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "maglev_env"
    for directory in [Path(chosen)] if chosen else [PACKAGE / "__pycache__", home]:
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(directory, os.W_OK):
            return directory
    return None


def _compile(function: Callable[..., Any], **options: Any) -> Callable[..., Any]:
    # error_model="numpy": a division by zero gives inf or NaN, which the step reports as a non-finite state,
    # not an exception; nogil: the compiled loops release the GIL, so blocks of rows run on threads at once;
    # fastmath "contract" only: a * b + c may become one fused multiply-add (one rounding instead of two, the
    # spline's Horner steps; the agent step ~10 % faster), no reassociation and no finite-math assumptions
    # (NaN checks stay valid).
    options = {"error_model": "numpy", "nogil": True, "fastmath": {"contract"}, **options}
    try:
        return numba.njit(cache=True, **options)(function)
    except RuntimeError as error:  # numba: "cannot cache function ...: no locator available"
        warnings.warn(f"numba cannot cache {function.__name__} ({error}); compiling it per process", stacklevel=2)
        return numba.njit(**options)(function)


def kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit`` with the compiled code cached on disk; without a writable cache location (a read-only
    install and no writable home), compiled per process instead of failing at import."""
    return _compile(function)


def row_kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`kernel` for the per-point and per-row functions of the inner loops, which create no arrays:
    compiled without numba's reference counting (``_nrt=False``). With it, every array handed to such a
    call costs an atomic increment and decrement, 2-5x the arithmetic of a magnet's force (measured: 62 vs
    111-290 ns a point). Numba refuses to compile one of these that allocates, so the flag cannot hide a
    leak; a numba without the (private) flag (:data:`HAS_NRT_OPTION`) gets the plain :func:`kernel`."""
    return _compile(function, _nrt=False) if HAS_NRT_OPTION else _compile(function)


def inlined_row_kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`row_kernel` whose body numba inlines into every compiled caller (``inline="always"``, at numba's
    IR level), for the small functions every RK4 stage calls (the force chain, a vehicle's ``rhs_row``):
    there, passing their arguments costs as much as their arithmetic. Each call site compiles them again
    (so callers call them from one site, in a loop), trading first-compile time for step time (the
    benchmarks page gives both)."""
    options = {"inline": "always"}
    return _compile(function, _nrt=False, **options) if HAS_NRT_OPTION else _compile(function, **options)


def _has_nrt_option() -> bool:
    """Whether this numba's CPU target takes the private ``_nrt`` option (numba only rejects an unknown
    option at the first compile, too late to fall back, so it is looked up here)."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:  # pragma: no cover - a numba without it
        return False
    return hasattr(CPUTargetOptions, "_nrt")


HAS_NRT_OPTION = _has_nrt_option()


class _FirstCompileNotice(numba.core.event.Listener):
    """Says once on stderr that the package's kernels are being compiled (the first run on a machine, or
    after an upgrade; the benchmarks page gives how long it takes); numba signals compiles only on a cache
    miss, so a warm start is silent."""

    def __init__(self) -> None:
        self.told = False

    def on_start(self, event: Any) -> None:
        dispatcher = (event.data or {}).get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if not self.told and module.startswith("maglev_env"):
            self.told = True
            print(
                "maglev_env: compiling the physics kernels for this machine (once: they are cached on disk)...",
                file=sys.stderr,
                flush=True,
            )

    def on_end(self, event: Any) -> None:
        pass


numba.core.event.register("numba:compile", _FirstCompileNotice())


def bound_call(dispatcher: Any, *args: Any) -> Callable[[], Any]:
    """``dispatcher(*args)`` as a call of no arguments that skips numba's per-call dispatch: the compiled
    entry point for exactly these argument types (from the disk cache, or compiled once), with the arguments
    bound. Resolving the types of nested tuples of arrays costs numba ~10-30 us a call, more than a small
    batch's arithmetic; the entry point only unboxes them. For arguments that stay the same objects (arrays
    updated in place): a changed argument needs a new bound call."""
    entry = dispatcher.compile(tuple(numba.typeof(a) for a in args))
    return functools.partial(entry, *args)


def threads() -> int:
    """Cores this process may run on (at most 8)."""
    try:
        return min(len(os.sched_getaffinity(0)), 8)
    except AttributeError:  # pragma: no cover - not Linux
        return min(os.cpu_count() or 1, 8)


_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max(threads() - 1, 1), thread_name_prefix="maglev-rows")
        return _POOL


def _numba_compiler_lock() -> Any | None:
    """numba's global compiler lock (private: ``numba.core.compiler_lock.global_compiler_lock``, an RLock
    every compile and cache load holds), or None with a warning where this numba has no such lock."""
    try:
        from numba.core.compiler_lock import global_compiler_lock as lock
    except ImportError:
        lock = None
    if not (callable(getattr(lock, "acquire", None)) and callable(getattr(lock, "release", None))):
        warnings.warn(
            f"numba {numba.__version__} has no numba.core.compiler_lock.global_compiler_lock: a process forked "
            "while another thread compiles a maglev_env kernel may hang; fork before stepping environments "
            "from threads, or use the 'spawn' start method",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    return lock


_COMPILER_LOCK = _numba_compiler_lock()


def _before_fork() -> None:
    """Wait for a compile on another thread to finish and hold the locks over the fork: a lock held at the
    fork stays held for ever in the child (whose copy of the holding thread does not exist)."""
    if _COMPILER_LOCK is not None:
        _COMPILER_LOCK.acquire()
    _POOL_LOCK.acquire()


def _after_fork_in_parent() -> None:
    _POOL_LOCK.release()
    if _COMPILER_LOCK is not None:
        _COMPILER_LOCK.release()


def _after_fork_in_child() -> None:
    """The child is this one thread: it owns the locks taken before the fork; the parent's pool threads do
    not exist here, so the pool is made anew at its next use."""
    global _POOL
    _POOL = None
    _POOL_LOCK.release()
    if _COMPILER_LOCK is not None:
        _COMPILER_LOCK.release()


os.register_at_fork(before=_before_fork, after_in_parent=_after_fork_in_parent, after_in_child=_after_fork_in_child)


def on_all_cores(run_rows: Callable[[int, int], None], n: int, minimum: int) -> None:
    """``run_rows(a, b)`` over contiguous blocks of the ``n`` rows, one per core (this thread takes the
    first), from ``minimum`` rows up; else one call. The compiled kernels (and numpy's LAPACK loops) release
    the GIL, so the blocks run at once, and each row's numbers are those of one core (rows are independent)."""
    workers = min(threads(), n)
    if workers < 2 or n < minimum:
        run_rows(0, n)
        return
    bounds = [n * i // workers for i in range(workers + 1)]
    futures = [_pool().submit(run_rows, a, b) for a, b in itertools.pairwise(bounds[1:])]
    run_rows(bounds[0], bounds[1])
    for future in futures:
        future.result()
