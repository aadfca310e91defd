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


def inline_kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`kernel` inlined into its compiled callers (numba ``inline="always"``): for the small per-point
    and per-row functions of the inner loops, where a call's argument passing (reference counts of every
    array in its tuples) would cost more than the arithmetic."""
    return _compile(function, inline="always")


def parallel_kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`kernel` with ``parallel=True``: ``numba.prange`` loops run on all cores."""
    return _compile(function, parallel=True)
