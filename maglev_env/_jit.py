"""One place that compiles the physics kernels (numba), so every module caches them the same way."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numba


def _compile(function: Callable[..., Any], **options: Any) -> Callable[..., Any]:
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


def parallel_kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`kernel` with ``parallel=True``: ``numba.prange`` loops run on all cores."""
    return _compile(function, parallel=True)
