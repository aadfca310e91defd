"""What a time history says: early and late peaks, growth rate, trend (the ``maglev simulate`` contract)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import find_peaks

from maglev_env.forces.base import Array
from maglev_env.state import display_unit

RUNAWAY_RATE = 0.1
"""A motion ``grows`` if its envelope grows faster than this (1/s) in its linear range, ``decays`` if it
shrinks faster than this; otherwise it is ``bounded``."""
LINEAR_FACTOR = 10.0
"""The linear range of a run ends when the motion's running peak first exceeds this multiple of its peak
in the first :data:`ONSET` seconds (or an absolute ``limit``): growth is judged before saturation."""
ONSET = 0.1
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
        scale, _ = display_unit(dof)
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
        # Several modes beat: fit the envelope of the peaks (its own local maxima) when it has enough of them.
        outer, _ = find_peaks(mw)
        if outer.size >= 4:
            tw, mw = tw[outer], mw[outer]
    else:
        half = tw.size // 2
        tw, mw = tw[half:], mw[half:]
    keep = mw > AT_REST
    if keep.sum() < 2:
        return 0.0
    slope, _ = np.polyfit(tw[keep], np.log(mw[keep]), 1)
    return float(slope)


def linear_range_end(t: Array, magnitude: Array, limit: float | None = None) -> float:
    """Time at which the running peak of ``magnitude`` first exceeds the linear-range limit (or the end)."""
    if limit is None:
        limit = LINEAR_FACTOR * max(magnitude[t <= t[0] + ONSET].max(), AT_REST)
    over = np.maximum.accumulate(magnitude) > limit
    return float(t[np.argmax(over)] if over.any() else t[-1])


def linear_growth_rate(t: Array, q: Array, *, limit: float | None = None) -> float:
    """Growth rate (1/s) of ``|q|`` in the second half of its linear range (after the other modes'
    transients, before saturation): the quantity the eigenvalues predict."""
    magnitude = np.abs(np.asarray(q, dtype=float))
    end = linear_range_end(t, magnitude, limit)
    keep = t <= end
    return envelope_growth_rate(t[keep], magnitude[keep], t_min=t[0] + 0.5 * (end - t[0]))


def trend_of(rate: float) -> str:
    """``grows``, ``decays`` or ``bounded`` from a linear-range growth rate."""
    if rate > RUNAWAY_RATE:
        return "grows"
    return "decays" if rate < -RUNAWAY_RATE else "bounded"


def dof_responses(
    t: Array,
    q: Array,
    scales: Array,
    *,
    limit: float | None = None,
    event_time: float | None = None,
) -> list[DofResponse]:
    """Peaks in the first and last second, linear-range growth rate and trend of every coordinate.

    ``q (T, nq)`` in SI; ``scales (nq,)`` make the coordinates comparable (1 for translations, a radius of
    gyration for rotations). The linear range ends when the scaled motion's norm first exceeds ``limit``
    (m; default :data:`LINEAR_FACTOR` times its peak in the first :data:`ONSET` s); every coordinate's growth
    rate is fitted in the second half of that range, so one driven from rest by coupling is judged on the
    same stretch as the excited ones. If the run ended early (``event_time``: contact or leaving the force
    map) the record stops there. Judging in the linear range matters because an unstable EDS vehicle
    saturates (its flutter bursts into a limit cycle, its divergence settles against a wall): a run that
    starts already in that nonlinear range (a 1 mm kick at h0 = 25 mm) is honestly ``bounded``.
    """
    if event_time is not None and np.isfinite(event_time):
        keep = t <= event_time
        t, q = t[keep], q[keep]
    norm = np.linalg.norm(q * np.asarray(scales, dtype=float), axis=1)
    end = linear_range_end(t, norm, limit)
    window = t <= end
    out = []
    for k in range(q.shape[1]):
        first = np.abs(q[t <= t[0] + 1.0, k]).max()
        last = np.abs(q[t >= t[-1] - 1.0, k]).max()
        if max(first, last) < AT_REST:
            out.append(DofResponse(float(first), float(last), 0.0, "bounded"))
            continue
        rate = linear_growth_rate(t[window], q[window, k], limit=np.inf)
        out.append(DofResponse(float(first), float(last), rate, trend_of(rate)))
    return out


def overall_trend(trends: list[str]) -> str:
    """``grows`` if any coordinate grows, ``decays`` if every moving one decays, else ``bounded``."""
    if "grows" in trends:
        return "grows"
    if trends and all(tr == "decays" for tr in trends):
        return "decays"
    return "bounded"
