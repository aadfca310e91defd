"""What a time history says: peaks, linear range, growth rates, each coordinate's role and the trend (the
``maglev simulate`` contract).

Amplitudes are compared *scaled* (translations in m, rotations times their radius of gyration), so that
"1 % of the largest motion" compares the motion each coordinate causes, not numbers in mixed units. The rules:

* **Linear range.** From the start until the run departs from the linearised model's prediction by more than
  :data:`LINEAR_TOLERANCE` of its size (when a prediction is given, as ``maglev simulate`` does), otherwise
  until the scaled motion's running peak exceeds ``limit`` (default :data:`LINEAR_FACTOR` times its peak in
  the first :data:`ONSET` s). The run is ``saturated`` if it left that range before its end: an unstable EDS
  vehicle saturates (its flutter bursts into a limit cycle, its divergence settles against a wall).
* **Growth rate.** The envelope of each coordinate fitted over the second half of the linear range (after the
  other modes' transients, before saturation): the quantity the eigenvalues predict. A linear range shorter
  than :data:`MIN_FIT_S` (a kick already in the nonlinear range) cannot be fitted; the whole record's second
  half is, and then the rate describes the nonlinear motion (a limit cycle is ``bounded``).
* **Role.** ``negligible``: its peak in the fitted range stays below :data:`MOTION_FLOOR` of the largest
  coordinate's; too small to judge, whatever its rate. ``driven``: at rest at t = 0 and growing faster than
  every eigenvalue allows, by more than :data:`DRIVEN_EXCESS` of the spectral abscissa (at least
  :data:`RUNAWAY_RATE`): no linear motion outgrows the abscissa, so it is pumped by the other coordinates
  (at second order, as heave under slip and roll: twice the mode's rate) or still rising from rest; its rate
  is not a rate of the vehicle's modes. ``excited``: kicked at t = 0. ``coupled``: set moving by the others,
  at a rate the eigenvalues allow.
* **Trend.** ``grows`` / ``decays`` / ``bounded`` from the rate (beyond +-:data:`RUNAWAY_RATE`) for excited
  and coupled coordinates; ``driven`` or ``negligible`` for the others. The overall trend is ``grows`` if any
  judged coordinate grows, ``decays`` if all decay, else ``bounded``.
"""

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
"""Without a linear prediction, the linear range ends when the motion's running peak first exceeds this
multiple of its peak in the first :data:`ONSET` seconds (or an absolute ``limit``)."""
ONSET = 0.1
LINEAR_TOLERANCE = 0.10
"""The linear range ends when the run departs from the linearised model's prediction by more than this
fraction of the scaled motion's running peak."""
MIN_FIT_S = 0.5
"""Shortest linear range (s) a growth rate is fitted on."""
MOTION_FLOOR = 0.01
"""A coordinate whose peak stays below this fraction of the largest scaled coordinate's is ``negligible`` (the
1 % of the paper's "only heave" claims); one below it at t = 0 was at rest."""
DRIVEN_EXCESS = 0.5
"""A coordinate at rest at t = 0 is ``driven`` if its rate exceeds the spectral abscissa sigma by more than this
fraction of |sigma| (at least :data:`RUNAWAY_RATE`): half-way from a mode's sigma to the 2 sigma of a
second-order drive."""
AT_REST = 1.0e-12
"""Peaks below this (m or rad) count as no motion at all."""
ROLES = ("excited", "coupled", "driven", "negligible")
JUDGED = ("excited", "coupled")
"""Roles whose trend follows their growth rate."""


@dataclass(frozen=True)
class DofResponse:
    """Response of one coordinate, in SI (m or rad; growth rate in 1/s)."""

    peak_first_second: float
    peak_last_second: float
    growth_rate: float
    trend: str
    role: str = "excited"

    def to_dict(self, dof: str) -> dict[str, Any]:
        """JSON form in the command-line units (mm or degrees)."""
        scale, _ = display_unit(dof)
        return {
            "peak_first_second": self.peak_first_second / scale,
            "peak_last_second": self.peak_last_second / scale,
            "growth_rate": self.growth_rate,
            "trend": self.trend,
            "role": self.role,
            "driven": self.role == "driven",
        }


@dataclass(frozen=True)
class RunResponse:
    """What one run says: per-coordinate responses, the linear range and the overall trend."""

    dofs: list[DofResponse]
    trend: str
    linear_range_end_s: float
    """When the run left its linear range (its last time if it never did)."""
    saturated: bool
    """The run left its linear range before it ended."""
    fit_window_s: tuple[float, float]
    """The stretch the growth rates are fitted on (s)."""

    def to_dict(self) -> dict[str, Any]:
        """Run-level JSON fields (the per-coordinate ones come from :meth:`DofResponse.to_dict`)."""
        return {
            "trend": self.trend,
            "saturated": self.saturated,
            "linear_range_end_s": self.linear_range_end_s,
            "fit_window_s": list(self.fit_window_s),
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


def linear_range_end(
    t: Array, magnitude: Array, limit: float | None = None, *, departure: Array | None = None
) -> float:
    """Time at which the linear range ends (or the last time).

    With ``departure`` (the scaled size of the run's difference from the linear prediction), when it first
    exceeds :data:`LINEAR_TOLERANCE` of the running peak of ``magnitude``; otherwise when the running peak of
    ``magnitude`` first exceeds ``limit`` (default :data:`LINEAR_FACTOR` times its peak in the first
    :data:`ONSET` s).
    """
    running = np.maximum.accumulate(magnitude)
    if departure is not None:
        over = np.asarray(departure) > LINEAR_TOLERANCE * np.maximum(running, AT_REST)
    else:
        if limit is None:
            limit = LINEAR_FACTOR * max(magnitude[t <= t[0] + ONSET].max(), AT_REST)
        over = running > limit
    return float(t[np.argmax(over)] if over.any() else t[-1])


def linear_growth_rate(t: Array, q: Array, *, limit: float | None = None) -> float:
    """Growth rate (1/s) of ``|q|`` in the second half of its linear range (after the other modes'
    transients, before saturation): the quantity the eigenvalues predict."""
    magnitude = np.abs(np.asarray(q, dtype=float))
    end = linear_range_end(t, magnitude, limit)
    keep = t <= end
    return envelope_growth_rate(t[keep], magnitude[keep], t_min=t[0] + 0.5 * (end - t[0]))


def linear_prediction(a: Array, x0: Array, t: Array) -> Array:
    """``exp(A t) x0`` at the (evenly spaced) times ``t``: the linearised model's run from the same offset
    ``x0 (nx,)`` (from the equilibrium); ``(T, nx)``."""
    from scipy.sparse.linalg import expm_multiply

    t = np.asarray(t, dtype=float)
    return expm_multiply(
        np.asarray(a, dtype=float), np.asarray(x0, dtype=float), start=t[0], stop=t[-1], num=t.size, endpoint=True
    )


def trend_of(rate: float) -> str:
    """``grows``, ``decays`` or ``bounded`` from a linear-range growth rate."""
    if rate > RUNAWAY_RATE:
        return "grows"
    return "decays" if rate < -RUNAWAY_RATE else "bounded"


def coordinate_roles(initial: Array, peak: Array, rates: Array, spectral_abscissa: float | None = None) -> list[str]:
    """Role of each coordinate (see the module docstring) from its scaled offset at t = 0, its scaled peak
    over the fitted range and its growth rate (1/s); without ``spectral_abscissa`` none is ``driven``."""
    initial, peak = np.abs(np.asarray(initial, dtype=float)), np.abs(np.asarray(peak, dtype=float))
    largest_peak, largest_initial = max(peak.max(), AT_REST), max(initial.max(), AT_REST)
    ceiling = np.inf
    if spectral_abscissa is not None:
        ceiling = spectral_abscissa + max(DRIVEN_EXCESS * abs(spectral_abscissa), RUNAWAY_RATE)
    roles = []
    for start, top, rate in zip(initial, peak, np.asarray(rates, dtype=float), strict=True):
        at_rest = start < MOTION_FLOOR * largest_initial
        if top < MOTION_FLOOR * largest_peak or top < AT_REST:
            roles.append("negligible")
        elif at_rest and rate > ceiling:
            roles.append("driven")
        else:
            roles.append("coupled" if at_rest else "excited")
    return roles


def judged_trend(role: str, rate: float) -> str:
    """The trend of a coordinate: from its rate if its role is judged, else the role itself."""
    return trend_of(rate) if role in JUDGED else role


def run_response(
    t: Array,
    q: Array,
    scales: Array,
    *,
    limit: float | None = None,
    event_time: float | None = None,
    q_linear: Array | None = None,
    spectral_abscissa: float | None = None,
) -> RunResponse:
    """Peaks in the first and last second, linear range, growth rates, roles and trends of a run.

    ``q (T, nq)`` offsets from the equilibrium in SI; ``scales (nq,)`` make the coordinates comparable (1 for
    translations, a radius of gyration for rotations); ``q_linear (T, nq)`` the linearised model's run from the
    same offset (the linear range is where the two agree), else ``limit`` (m, scaled norm) bounds it;
    ``spectral_abscissa`` (1/s) lets a coordinate be called ``driven``. If the run ended early (``event_time``:
    contact or leaving the force map) the record stops there.
    """
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    if event_time is not None and np.isfinite(event_time):
        keep = t <= event_time
        t, q = t[keep], q[keep]
        q_linear = None if q_linear is None else np.asarray(q_linear)[keep]
    scales = np.asarray(scales, dtype=float)
    scaled = q * scales
    norm = np.linalg.norm(scaled, axis=1)
    departure = None if q_linear is None else np.linalg.norm((q - q_linear) * scales, axis=1)
    end = linear_range_end(t, norm, limit, departure=departure)
    saturated = end < t[-1]
    fit_end = end if end - t[0] >= MIN_FIT_S else t[-1]
    window = t <= fit_end
    fit_start = t[0] + 0.5 * (fit_end - t[0])
    rates = [
        envelope_growth_rate(t[window], q[window, k], t_min=fit_start) if np.abs(q[:, k]).max() >= AT_REST else 0.0
        for k in range(q.shape[1])
    ]
    roles = coordinate_roles(scaled[0], np.abs(scaled[window]).max(axis=0), rates, spectral_abscissa)
    dofs = []
    for k, (role, rate) in enumerate(zip(roles, rates, strict=True)):
        first = np.abs(q[t <= t[0] + 1.0, k]).max()
        last = np.abs(q[t >= t[-1] - 1.0, k]).max()
        dofs.append(DofResponse(float(first), float(last), float(rate), judged_trend(role, rate), role))
    judged = [d.trend for d in dofs if d.role in JUDGED]
    return RunResponse(dofs, overall_trend(judged), float(end), bool(saturated), (float(fit_start), float(fit_end)))


def envelope_amplitudes(
    t: Array, q: Array, sigma: float, window: tuple[float, float], roles: list[str], *, signed: bool = False
) -> Array:
    """Per coordinate, the amplitude ``a`` at t = 0 of the envelope ``a e^(sigma t)`` through its largest ``|q|``
    in ``window`` (s): where the linear range says the mode shows; NaN for a coordinate whose role is not
    judged (driven, negligible). ``signed``: with the sign of ``q`` there (a divergence drifts one way)."""
    t, magnitude = np.asarray(t, dtype=float), np.abs(np.asarray(q, dtype=float))
    inside = np.flatnonzero((t >= window[0]) & (t <= window[1]))
    out = np.full(magnitude.shape[1], np.nan)
    if inside.size == 0:
        return out
    for k, role in enumerate(roles):
        if role in JUDGED:
            at = inside[np.argmax(magnitude[inside, k])]
            sign = np.sign(q[at, k]) if signed else 1.0
            out[k] = sign * magnitude[at, k] * np.exp(-sigma * t[at])
    return out


def overall_trend(trends: list[str]) -> str:
    """``grows`` if any coordinate grows, ``decays`` if every moving one decays, else ``bounded``."""
    if "grows" in trends:
        return "grows"
    if trends and all(tr == "decays" for tr in trends):
        return "decays"
    return "bounded"
