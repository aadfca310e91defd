"""One place that compiles the physics kernels (numba), so every module caches them the same way."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numba


def kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit`` with the compiled code cached on disk; without a writable cache location (a read-only
    install and no writable home), compiled per process instead of failing at import."""
    try:
        return numba.njit(cache=True)(function)
    except RuntimeError as error:  # numba: "cannot cache function ...: no locator available"
        warnings.warn(f"numba cannot cache {function.__name__} ({error}); compiling it per process", stacklevel=2)
        return numba.njit(function)
