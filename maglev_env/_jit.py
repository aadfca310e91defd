"""One place that compiles the physics kernels (numba), so every module caches them the same way.

Numba's disk cache keys a compiled function by its own source file only, yet the machine code holds every
kernel it calls, compiled in: after an edit (or an upgrade) of a callee's module the caller's stale code
would be loaded, with the old physics or, where a signature changed, a crash. :func:`_key_cache_by_package`
keys every maglev_env kernel by all of the package's sources instead.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba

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
    stamp = _package_stamp()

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


_key_cache_by_package()


def _compile(function: Callable[..., Any], **options: Any) -> Callable[..., Any]:
    # error_model="numpy": a division by zero gives inf or NaN, which the step reports as a non-finite state,
    # not an exception; nogil: the compiled loops release the GIL, so blocks of rows run on threads at once.
    options = {"error_model": "numpy", "nogil": True, **options}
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
    leak; a numba without the (private) flag gets the plain :func:`kernel`."""
    try:
        return _compile(function, _nrt=False)
    except (KeyError, TypeError):  # pragma: no cover - numba without the _nrt option
        return _compile(function)
