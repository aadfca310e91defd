"""Numbers for people: the formatting every report and the command line share (no optional dependency)."""

from __future__ import annotations

import math
from typing import Any


def gain_margin_text(low: Any, high: Any) -> str:
    """``0.1 - 6.02``; ``-`` where the loop has no stable range to scale (the margin is undefined, NaN)."""
    if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in (low, high)):
        return "-"
    return f"{format_number(low)} - {format_number(high)}"


def format_number(value: Any, digits: int = 3) -> str:
    """A number for people: ``digits`` significant digits (``3.07``, not ``3.0650000000000004``); ``-`` for
    none, ``unbounded`` for an infinite one."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float) and not math.isfinite(value):
        return "not a number" if math.isnan(value) else ("unbounded" if value > 0 else "-unbounded")
    return f"{value:.{digits}g}"


def format_percent(value: float | None) -> str:
    """A fraction as a percentage (``1`` -> ``100 %``, ``1/3`` -> ``33.3 %``); ``-`` for none."""
    return "-" if value is None else f"{100.0 * value:.3g} %"


def format_settling(mean_s: float | None, fraction: float, episodes: int) -> str:
    """The settling time for people: ``never settled`` when no episode does, else the mean and how many did."""
    settled = round(fraction * episodes)
    if mean_s is None or settled == 0:
        return f"never settled (0 of {episodes} episodes)"
    return f"{format_number(mean_s)} s on average ({settled} of {episodes} episodes settle)"
