"""The paper's 3-DOF claims (a1-a4, v = 36 m/s), each checked with a margin.

Every check returns :class:`ClaimResult` rows whose ``margin`` is positive when the claim holds, in
``margin_unit``; ``margin / margin_scale`` is what the calibration (``tools/calibrate_3dof.py``) balances.
The same functions feed ``maglev reproduce``, the test suite and the calibration: a claim is written once.
The eigen-analysis checks are cheap (``linear_claims``); the nonlinear RK4 checks (Figs. 4-7) are not.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import bisect

from maglev_env.analysis.response import envelope_growth_rate, run_response
from maglev_env.diagnostics.stability import DOMINANT_FRACTION, StabilityReport, analyse
from maglev_env.diagnostics.sweeps import StabilityMap, stability_map
from maglev_env.forces.model import EDSForceModel
from maglev_env.params import Vehicle3DOFParams
from maglev_env.physics.equilibrium import find_equilibrium
from maglev_env.physics.integrators import simulate
from maglev_env.physics.linearize import stiffness_matrix
from maglev_env.physics.vehicle_3dof import build_vehicle_3dof
from maglev_env.units import DEG, MM

BAND_PAPER_MM = (19.0, 35.0)
"""Fig. 2: slip-roll flutter for h in 19-35 mm at g1 = g2 = 12.7 mm."""
BAND_TOLERANCE_MM = 3.0
BAND_SWEEP_MM = (5.0, 40.0)
DAMPING_RATIOS = (0.01, 0.02, 0.05, 0.10)
"""The damping ratios of Figs. 5 and 7."""
UNSTABLE_BELOW_ZETA = 0.03
"""Fig. 5: unstable at zeta = 0.01, 0.02; stable at 0.05, 0.10."""
DIVERGENCE_GAPS_MM = (10.0, 15.0, 20.0, 25.0)
"""Fig. 3: g0 values at h = 7 mm; divergence only at 25 mm."""
GROWTH_TOLERANCE = 0.10
"""Claim a2: nonlinear growth within 10 % of the largest real part while the motion is small."""
SMALL_PERTURBATION = {"slip": 1.0e-6, "roll": 5.0e-6}
"""Perturbation for the growth-rate comparison (m, rad): far inside the linear range."""
LINEAR_LIMIT = 1.0e-4
"""Fit the growth rate only while |slip| stays below this (m)."""
FIGURE_PERTURBATION = {"heave": 0.001 * MM, "slip": 0.001 * MM, "roll": 0.0005 * DEG}
"""Perturbation of the time-history figures (Figs. 4-7). The paper does not give its own; this one is small
enough that the growth shows over the 5 s before the flutter saturates into a limit cycle (about 1 mm of
slip with the shipped preset) or a gap closes."""
T_END = 5.0
"""Length of the paper's time histories (s)."""


@dataclass
class ClaimResult:
    """One checked claim: a row of ``claims.json``."""

    id: str
    claim: str
    expected: str
    observed: str
    passed: bool
    margin: float
    margin_unit: str = "-"
    margin_scale: float = 1.0
    required: bool = True
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def normalised_margin(self) -> float:
        return self.margin / self.margin_scale

    def record(self) -> dict[str, Any]:
        """The row a preset file records for this claim (its calibration record)."""
        return {
            "id": self.id,
            "pass": bool(self.passed),
            "margin": float(self.margin),
            "unit": self.margin_unit,
            "observed": self.observed,
            "required": self.required,
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "claim": self.claim,
            "expected": self.expected,
            "observed": self.observed,
            "pass": bool(self.passed),
            "margin": float(self.margin),
            "margin_unit": self.margin_unit,
            "required": self.required,
        }


def boolean_claim(claim_id: str, claim: str, expected: str, observed: str, ok: bool, **kw: Any) -> ClaimResult:
    """A yes/no claim: margin +1 or -1."""
    return ClaimResult(claim_id, claim, expected, observed, ok, 1.0 if ok else -1.0, **kw)


def operating_point(base: Vehicle3DOFParams | None = None, **changes: float) -> Vehicle3DOFParams:
    """The paper's 3-DOF vehicle (h0 = 25 mm, g0 = 12.7 mm, zeta = 0 unless changed)."""
    base = base if base is not None else Vehicle3DOFParams(h0=25 * MM, g0=12.7 * MM, zeta=0.0)
    return dataclasses.replace(base, **changes)


def reports(model: EDSForceModel, params: list[Vehicle3DOFParams]) -> list[StabilityReport]:
    """Eigen-analysis of several operating points in one batch."""
    return analyse(build_vehicle_3dof(params, model))


def flutter_intervals(
    model: EDSForceModel, base: Vehicle3DOFParams | None = None, *, step_mm: float = 0.25
) -> tuple[StabilityMap, list[tuple[float, float]]]:
    """Sweep h0 (zeta = 0) and bisect each flutter interval's edges to 0.005 mm."""
    base = operating_point(base, zeta=0.0)
    values = np.arange(BAND_SWEEP_MM[0], BAND_SWEEP_MM[1] + 1e-9, step_mm) * MM
    smap = stability_map(base, "h0", values, model)
    flutter = smap.classification == "flutter"

    def indicator(h0: float) -> float:
        return 1.0 if reports(model, [dataclasses.replace(base, h0=h0)])[0].classification == "flutter" else -1.0

    intervals = []
    i = 0
    while i < len(values):
        if not flutter[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(values) and flutter[j + 1]:
            j += 1
        lo = values[i] if i == 0 else bisect(indicator, values[i - 1], values[i], xtol=5e-6)
        hi = values[j] if j == len(values) - 1 else bisect(indicator, values[j], values[j + 1], xtol=5e-6)
        intervals.append((float(lo), float(hi)))
        i = j + 1
    return smap, intervals


def check_a1(
    model: EDSForceModel, base: Vehicle3DOFParams | None = None, *, step_mm: float = 0.25
) -> tuple[list[ClaimResult], StabilityMap]:
    """a1: coupled slip-roll flutter for h0 in 19-35 mm (edges within 3 mm), stable at 10 mm (Fig. 2)."""
    smap, intervals = flutter_intervals(model, base, step_mm=step_mm)
    if intervals:
        lo, hi = intervals[0][0] / MM, intervals[-1][1] / MM
        margin = BAND_TOLERANCE_MM - max(abs(lo - BAND_PAPER_MM[0]), abs(hi - BAND_PAPER_MM[1]))
        observed = f"flutter for h0 in {lo:.2f}-{hi:.2f} mm"
        if len(intervals) > 1:
            observed += f" with {len(intervals) - 1} stable gap(s)"
            margin = min(margin, 0.0)
    else:
        margin, observed = -3.0 * BAND_TOLERANCE_MM, "no flutter for h0 in 5-40 mm"
    results = [
        ClaimResult(
            "a1.band",
            "g0 = 12.7 mm, zeta = 0: coupled slip-roll flutter band in h0 (Fig. 2)",
            "one band, 19-35 mm, each edge within 3 mm",
            observed,
            margin > 0,
            margin,
            "mm",
            BAND_TOLERANCE_MM,
            details={"intervals_mm": [[a / MM, b / MM] for a, b in intervals]},
        )
    ]
    r10, r25 = reports(model, [operating_point(base, h0=10 * MM, zeta=0.0), operating_point(base, zeta=0.0)])
    results.append(
        boolean_claim(
            "a1.stable_10mm",
            "g0 = 12.7 mm, zeta = 0: h0 = 10 mm is stable (Figs. 2, 4)",
            "stable",
            f"{r10.classification}, max Re(s) = {r10.spectral_abscissa:+.2g} 1/s",
            r10.classification == "stable",
        )
    )
    results.append(
        mode_claim("a1.modes", "h0 = 25 mm: the flutter modes are coupled slip-roll (Fig. 2)", r25, "flutter")
    )
    return results, smap


def mode_claim(claim_id: str, claim: str, report: StabilityReport, kind: str) -> ClaimResult:
    """Slip and roll both dominant in every unstable mode of ``kind``: margin = least of their shares - 0.3."""
    modes = [m for m in report.modes if m.kind == kind]
    share = min((min(m.participation["slip"], m.participation["roll"]) for m in modes), default=0.0)
    margin = share - DOMINANT_FRACTION if modes else -1.0
    observed = "; ".join(
        f"{m.frequency_hz:.2f} Hz: " + ", ".join(f"{k} {v:.2f}" for k, v in m.participation.items()) for m in modes
    )
    return ClaimResult(
        claim_id,
        claim,
        f"slip and roll each >= {DOMINANT_FRACTION} of the largest scaled amplitude",
        f"participation {observed}" if modes else f"no {kind}",
        margin > 0,
        margin,
        "-",
        DOMINANT_FRACTION,
    )


def check_a3(model: EDSForceModel, base: Vehicle3DOFParams | None = None) -> list[ClaimResult]:
    """a3: h0 = 25 mm, g0 = 12.7 mm: unstable at zeta = 0.01 and 0.02, stable at 0.05 and 0.10 (Fig. 5)."""
    results = []
    for zeta, r in zip(
        DAMPING_RATIOS, reports(model, [operating_point(base, zeta=z) for z in DAMPING_RATIOS]), strict=True
    ):
        unstable = zeta < UNSTABLE_BELOW_ZETA
        ok = (r.classification != "stable") == unstable
        results.append(
            ClaimResult(
                f"a3.zeta_{zeta:.2f}",
                f"h0 = 25 mm, g0 = 12.7 mm, zeta = {zeta:.2f} (Fig. 5)",
                "unstable" if unstable else "stable",
                f"{r.classification}, max Re(s) = {r.spectral_abscissa:+.3f} 1/s",
                ok,
                r.spectral_abscissa if unstable else -r.spectral_abscissa,
                "1/s",
                0.2,
            )
        )
    return results


def lowest_stiffness_eigenvalue(
    model: EDSForceModel, params: list[Vehicle3DOFParams], slip_offset: np.ndarray | None = None
) -> np.ndarray:
    """Smallest real part of the eigenvalues of M^-1 K per row (1/s^2): negative means divergence. K at the
    equilibrium, or displaced from it laterally by ``slip_offset (N,)`` (m; the vehicle held there)."""
    vehicle = build_vehicle_3dof([dataclasses.replace(p, zeta=0.0) for p in params], model)
    x = find_equilibrium(vehicle)
    if slip_offset is not None:
        x[:, vehicle.dof_names.index("slip")] += slip_offset
    k = stiffness_matrix(vehicle, x)
    return np.linalg.eigvals(k / vehicle.mass_matrix_diagonal[:, :, np.newaxis]).real.min(axis=1)


def check_a4(model: EDSForceModel, base: Vehicle3DOFParams | None = None) -> list[ClaimResult]:
    """a4: h0 = 7 mm: divergence at g0 = 25 mm only, in slip and roll, not removed by zeta <= 0.10 (Figs. 3, 7)."""
    params = [operating_point(base, h0=7 * MM, g0=g * MM, zeta=0.0) for g in DIVERGENCE_GAPS_MM]
    lowest = lowest_stiffness_eigenvalue(model, params)
    rs = reports(model, params)
    results = []
    for g, r, lam in zip(DIVERGENCE_GAPS_MM, rs, lowest, strict=True):
        want = g == DIVERGENCE_GAPS_MM[-1]
        results.append(
            ClaimResult(
                f"a4.g0_{g:.0f}mm",
                f"h0 = 7 mm, g0 = {g:.0f} mm, zeta = 0 (Fig. 3)",
                "divergence" if want else "no divergence",
                f"{r.classification}, lowest eigenvalue of M^-1 K = {lam:+.1f} 1/s^2",
                (r.classification == "divergence") == want,
                -lam if want else lam,
                "1/s^2",
                20.0,
            )
        )
    results.append(
        mode_claim("a4.modes", "g0 = 25 mm: the divergence is in slip and roll (Fig. 6)", rs[-1], "divergence")
    )
    damped = reports(model, [operating_point(base, h0=7 * MM, g0=25 * MM, zeta=z) for z in DAMPING_RATIOS])
    for zeta, r in zip(DAMPING_RATIOS, damped, strict=True):
        results.append(
            ClaimResult(
                f"a4.zeta_{zeta:.2f}",
                f"h0 = 7 mm, g0 = 25 mm, zeta = {zeta:.2f}: damping does not remove it (Fig. 7)",
                "divergence",
                f"{r.classification}, max Re(s) = {r.spectral_abscissa:+.3f} 1/s",
                r.classification == "divergence",
                r.spectral_abscissa,
                "1/s",
                0.2,
            )
        )
    return results


def linear_claims(
    model: EDSForceModel, base: Vehicle3DOFParams | None = None, *, step_mm: float = 0.25
) -> list[ClaimResult]:
    """Every claim that needs only eigen-analysis: what the calibration optimises."""
    a1, _ = check_a1(model, base, step_mm=step_mm)
    return a1 + check_a3(model, base) + check_a4(model, base)


@dataclass
class TimeHistories:
    """RK4 runs of one figure: ``t (T,)``, ``q (T, runs, 3)`` displacements from equilibrium (SI)."""

    t: np.ndarray
    q: np.ndarray
    labels: list[str]
    event_time: np.ndarray
    """When each run hit contact or left the force map (s; NaN if never)."""
    scales: np.ndarray
    """``(runs, 3)`` coordinate scales (1, 1, roll radius of gyration)."""
    events: list[str] = field(default_factory=list)
    """What ended each run early ("none", "contact", "left_force_map")."""


def time_histories(
    model: EDSForceModel,
    params: list[Vehicle3DOFParams],
    labels: list[str],
    perturbation: dict[str, float] | None = None,
    t_end: float = T_END,
) -> TimeHistories:
    """Nonlinear RK4 runs (1 kHz) of several operating points from the same perturbation, one batch."""
    vehicle = build_vehicle_3dof(params, model)
    x_eq = find_equilibrium(vehicle)
    x0 = x_eq.copy()
    for name, value in (perturbation or FIGURE_PERTURBATION).items():
        x0[:, vehicle.dof_names.index(name)] += value
    traj = simulate(vehicle, x0, t_end, 1e-3, record_every=5)
    return TimeHistories(
        traj.t,
        traj.x[:, :, :3] - x_eq[np.newaxis, :, :3],
        labels,
        traj.event_time,
        vehicle.dof_scales,
        traj.event_names(),
    )


def figure_runs(model: EDSForceModel, base: Vehicle3DOFParams | None = None) -> dict[str, TimeHistories]:
    """The runs behind Figs. 4-7."""
    z = DAMPING_RATIOS
    return {
        "fig4": time_histories(
            model, [operating_point(base, h0=10 * MM), operating_point(base)], ["h0 = 10 mm", "h0 = 25 mm"]
        ),
        "fig5": time_histories(model, [operating_point(base, zeta=v) for v in z], [f"zeta = {v:.2f}" for v in z]),
        "fig6": time_histories(
            model,
            [operating_point(base, h0=7 * MM, g0=15 * MM), operating_point(base, h0=7 * MM, g0=25 * MM)],
            ["g0 = 15 mm", "g0 = 25 mm"],
        ),
        "fig7": time_histories(
            model, [operating_point(base, h0=7 * MM, g0=25 * MM, zeta=v) for v in z], [f"zeta = {v:.2f}" for v in z]
        ),
    }


def _trend(runs: TimeHistories, run: int, dof: int) -> str:
    """Trend of one coordinate in the linear range (scaled motion below LINEAR_LIMIT), the definition
    ``maglev simulate`` uses."""
    response = run_response(
        runs.t, runs.q[:, run, :], runs.scales[run], limit=LINEAR_LIMIT, event_time=float(runs.event_time[run])
    )
    return response.dofs[dof].trend


def nonlinear_claims(
    model: EDSForceModel, runs: dict[str, TimeHistories], base: Vehicle3DOFParams | None = None
) -> list[ClaimResult]:
    """a2 and the time-domain halves of a3 and a4, from the figure runs (plus one small-motion run)."""
    fig4, fig5, fig6, fig7 = runs["fig4"], runs["fig5"], runs["fig6"], runs["fig7"]
    results = []
    trends10 = {d: _trend(fig4, 0, k) for k, d in ((1, "slip"), (2, "roll"))}
    trends25 = {d: _trend(fig4, 1, k) for k, d in ((1, "slip"), (2, "roll"))}
    results.append(
        boolean_claim(
            "a2.bounded_10mm",
            "RK4, zeta = 0, h0 = 10 mm: slip and roll stay bounded (Fig. 4b, c)",
            "not growing",
            f"slip {trends10['slip']}, roll {trends10['roll']}",
            all(t != "grows" for t in trends10.values()),
        )
    )
    results.append(
        boolean_claim(
            "a2.grows_25mm",
            "RK4, zeta = 0, h0 = 25 mm: slip and roll grow (Fig. 4b, c)",
            "grows",
            f"slip {trends25['slip']}, roll {trends25['roll']}",
            all(t == "grows" for t in trends25.values()),
        )
    )
    small = time_histories(model, [operating_point(base)], ["small"], SMALL_PERTURBATION)
    abscissa = reports(model, [operating_point(base)])[0].spectral_abscissa
    rate = envelope_growth_rate(small.t, small.q[:, 0, 1], limit=LINEAR_LIMIT, t_min=1.0)
    error = abs(rate - abscissa) / max(abs(abscissa), 1e-12)
    results.append(
        ClaimResult(
            "a2.growth_rate",
            "RK4 growth at h0 = 25 mm matches the largest real part while the motion is small",
            f"within {GROWTH_TOLERANCE:.0%} of max Re(s) > 0",
            f"slip envelope {rate:+.3f} 1/s vs max Re(s) {abscissa:+.3f} 1/s ({error:.1%} apart)",
            abscissa > 0 and error <= GROWTH_TOLERANCE,
            GROWTH_TOLERANCE - error if abscissa > 0 else -1.0,
            "-",
            GROWTH_TOLERANCE,
        )
    )
    heave_peak = np.abs(fig4.q[:, 1, 0]).max() / MM
    heave_rate = envelope_growth_rate(fig4.t, fig4.q[:, 1, 0])
    results.append(
        boolean_claim(
            "a2.heave_divergence",
            "Fig. 4a: heave divergence at h0 = 25 mm, zeta = 0 (not reproduced: see the docs, Physics, Known gaps)",
            "heave diverges",
            f"heave decouples in the linear model; RK4 heave peak {heave_peak:.3g} mm, envelope {heave_rate:+.2f} 1/s",
            False,
            required=False,
        )
    )
    for i, zeta in enumerate(DAMPING_RATIOS):
        trends = [_trend(fig5, i, k) for k in (1, 2)]
        unstable = zeta < UNSTABLE_BELOW_ZETA
        ok = all(t == "grows" for t in trends) if unstable else all(t != "grows" for t in trends)
        results.append(
            boolean_claim(
                f"a3.rk4_zeta_{zeta:.2f}",
                f"RK4, h0 = 25 mm, zeta = {zeta:.2f}: slip and roll "
                f"{'grow' if unstable else 'do not grow'} (Fig. 5b, c)",
                "grows" if unstable else "decays or bounded",
                f"slip {trends[0]}, roll {trends[1]}",
                ok,
            )
        )
    trends15 = [_trend(fig6, 0, k) for k in (1, 2)]
    trends25 = [_trend(fig6, 1, k) for k in (1, 2)]
    results.append(
        boolean_claim(
            "a4.rk4_g0",
            "RK4, h0 = 7 mm, zeta = 0: g0 = 15 mm bounded, g0 = 25 mm slip and roll diverge (Fig. 6)",
            "15 mm not growing; 25 mm grows",
            f"15 mm: slip {trends15[0]}, roll {trends15[1]}; 25 mm: slip {trends25[0]}, roll {trends25[1]}",
            all(t != "grows" for t in trends15) and all(t == "grows" for t in trends25),
        )
    )
    trends7 = [[_trend(fig7, i, k) for k in (1, 2)] for i in range(len(DAMPING_RATIOS))]
    results.append(
        boolean_claim(
            "a4.rk4_damping",
            "RK4, h0 = 7 mm, g0 = 25 mm: slip and roll diverge at every zeta <= 0.10 (Fig. 7)",
            "grows at every zeta",
            ", ".join(f"zeta {z:.2f}: {'/'.join(t)}" for z, t in zip(DAMPING_RATIOS, trends7, strict=True)),
            all(t == "grows" for pair in trends7 for t in pair),
        )
    )
    return results
