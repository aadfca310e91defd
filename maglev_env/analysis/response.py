"""What a time history says: early and late peaks, growth rate, trend (the ``maglev simulate`` contract)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import find_peaks

from maglev_env.forces.base import Array
from maglev_env.state import is_rotation
from maglev_env.units import DEG, MM

GROWS_RATIO = 1.5
"""A motion ``grows`` if its peak in the last second exceeds this multiple of its peak in the first."""
DECAYS_RATIO = 1.0 / GROWS_RATIO
"""... and ``decays`` below this multiple; otherwise it is ``bounded``."""
AT_REST = 1.0e-12
"""Peaks below this (m or rad) count as no motion at all."""


@dataclass(frozen=True)
class DofResponse:
    """Response of one coordinate, in SI (m or rad; growth rate in 1/s)."""

    peak_first_second: float
    peak_last_second: float
    growth_rate: float
    trend: str

    def to_dict(self, dof: str) -> dict[str, Any]:
        """JSON form in the command-line units (mm or degrees)."""
        scale = DEG if is_rotation(dof) else MM
        return {
            "peak_first_second": self.peak_first_second / scale,
            "peak_last_second": self.peak_last_second / scale,
            "growth_rate": self.growth_rate,
            "trend": self.trend,
        }


def envelope_growth_rate(t: Array, q: Array, *, limit: float = np.inf, t_min: float = 0.0) -> float:
    """Exponential growth rate (1/s) of ``|q(t)|``: least-squares slope of log peak amplitude vs time.

    Uses the local maxima of ``|q|`` (two per cycle) after ``t_min`` and while ``|q| <= limit`` (the
    linear range); a motion without peaks (a divergence) is fitted on its samples directly.
    """
    magnitude = np.abs(np.asarray(q, dtype=float))
    if magnitude.max() < AT_REST:
        return 0.0
    window = (t >= t_min) & (np.maximum.accumulate(magnitude) <= limit)
    tw, mw = t[window], magnitude[window]
    if tw.size < 3:
        tw, mw = t, magnitude
    peaks, _ = find_peaks(mw)
    if peaks.size >= 4:
        tw, mw = tw[peaks], mw[peaks]
    else:
        half = tw.size // 2
        tw, mw = tw[half:], mw[half:]
    keep = mw > AT_REST
    if keep.sum() < 2:
        return 0.0
    slope, _ = np.polyfit(tw[keep], np.log(mw[keep]), 1)
    return float(slope)


RUNAWAY_RATE = 0.1
"""A run that ends in contact counts a coordinate as growing if its envelope grew faster than this (1/s)."""


def dof_response(
    t: Array, q: Array, *, limit: float = np.inf, t_min: float = 0.0, event_time: float | None = None
) -> DofResponse:
    """Peaks in the first and last second of the record, growth rate and trend of one coordinate.

    If the run ended early (``event_time``: contact or leaving the force map), the record stops there: the
    last second is the one before the event, and a coordinate whose envelope was growing (faster than
    :data:`RUNAWAY_RATE`) ``grows``, however the peaks compare.
    """
    ended = event_time is not None and np.isfinite(event_time)
    if ended:
        keep = t <= event_time
        t, q = t[keep], q[keep]
    first = np.abs(q[t <= t[0] + 1.0]).max()
    last = np.abs(q[t >= t[-1] - 1.0]).max()
    rate = envelope_growth_rate(t, q, limit=limit, t_min=t_min)
    if max(first, last) < AT_REST:
        trend = "bounded"
    elif last > GROWS_RATIO * first or (ended and rate > RUNAWAY_RATE):
        trend = "grows"
    elif last < DECAYS_RATIO * first:
        trend = "decays"
    else:
        trend = "bounded"
    return DofResponse(float(first), float(last), rate, trend)


def overall_trend(trends: list[str]) -> str:
    """``grows`` if any coordinate grows, ``decays`` if every moving one decays, else ``bounded``."""
    if "grows" in trends:
        return "grows"
    if trends and all(tr == "decays" for tr in trends):
        return "decays"
    return "bounded"
