"""The paper's 5-DOF claims (b1-b3, v = 36 m/s, y0 = 10 mm) with margins, and the runs of Figs. 9-12.

Time-domain checks judge growth in the linear range (as the 3-DOF claims do) with the rules of
:mod:`maglev_env.analysis.response` (``maglev simulate``'s): a coordinate ``grows`` if its envelope grows faster
than RUNAWAY_RATE while it is small, and it is judged only if it moves at least MOTION_FLOOR (1 %) of the
largest coordinate and, started at rest, does not outgrow every eigenvalue (``driven``: pumped at second order
by the others, at about twice the mode's rate). Cross-motion (b3) is measured in scaled amplitudes:
translations in m, rotations times their radius of gyration, so "1 % of the excited motion" compares the
motion each coordinate causes, not numbers in mixed units.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from maglev_env.analysis.claims_3dof import ClaimResult, boolean_claim
from maglev_env.analysis.response import (
    RUNAWAY_RATE,
    coordinate_roles,
    judged_trend,
    linear_growth_rate,
    linear_range_end,
)
from maglev_env.diagnostics.stability import StabilityReport, analyse
from maglev_env.forces.base import ForceModel
from maglev_env.params import Vehicle5DOFParams
from maglev_env.physics.equilibrium import find_equilibrium
from maglev_env.physics.integrators import simulate
from maglev_env.physics.vehicle_5dof import build_vehicle_5dof
from maglev_env.state import DOF_5DOF
from maglev_env.units import DEG, MM

T_END = 5.0
CROSS_MOTION_LIMIT = 0.01
"""Claim b3: the motions not excited stay within 1 % of the excited ones."""
GROWTH_TOLERANCE = 0.10
LINEAR_LIMIT = 1.0e-4
"""Growth is judged while every scaled amplitude stays below this (m)."""
PERTURBATIONS = {
    "heave+roll": {"heave": 0.001 * MM, "roll": 0.001 * DEG},
    "slip": {"slip": 0.001 * MM},
    "heave": {"heave": 0.001 * MM},
    "roll": {"roll": 0.001 * DEG},
}
"""Initial offsets of Figs. 9-12 (the paper gives none): small, so growth shows before saturation."""


def operating_point(base: Vehicle5DOFParams | None = None, **changes: float) -> Vehicle5DOFParams:
    """The paper's 5-DOF vehicle (z0 = y0 = 10 mm, z_c = 3.175 mm, zeta = 0.01 unless changed)."""
    base = base if base is not None else Vehicle5DOFParams(z0=10 * MM, y0=10 * MM, zc=3.175 * MM, zeta=0.01)
    return dataclasses.replace(base, **changes)


@dataclass
class Runs:
    """RK4 runs: ``t (T,)``, ``q (T, runs, 5)`` scaled displacements from equilibrium (m), labels."""

    t: np.ndarray
    q: np.ndarray
    q_si: np.ndarray
    labels: list[str]
    event_time: np.ndarray
    events: list[str] = dataclasses.field(default_factory=list)
    """What ended each run early ("none", "contact", "left_force_map")."""


def run(model: ForceModel, cases: list[tuple[Vehicle5DOFParams, str]], t_end: float = T_END) -> Runs:
    """One batch of RK4 runs (1 kHz), each from its own perturbation of :data:`PERTURBATIONS`."""
    vehicle = build_vehicle_5dof([p for p, _ in cases], model)
    x_eq = find_equilibrium(vehicle)
    x0 = x_eq.copy()
    for i, (_, name) in enumerate(cases):
        for dof, value in PERTURBATIONS[name].items():
            x0[i, DOF_5DOF.index(dof)] += value
    traj = simulate(vehicle, x0, t_end, 1e-3, record_every=5)
    q_si = traj.x[:, :, :5] - x_eq[np.newaxis, :, :5]
    scaled = q_si * vehicle.dof_scales[np.newaxis]
    return Runs(traj.t, scaled, q_si, [n for _, n in cases], traj.event_time, traj.event_names())


def _linear_window(runs: Runs, index: int) -> np.ndarray:
    """Samples of the linear range: until any scaled amplitude first exceeds LINEAR_LIMIT."""
    return runs.t <= linear_range_end(runs.t, np.abs(runs.q[:, index, :]).max(axis=1), LINEAR_LIMIT)


def growth_rates(runs: Runs, index: int) -> np.ndarray:
    """Linear-range growth rate (1/s) of each coordinate, the range ending when any scaled amplitude first
    exceeds LINEAR_LIMIT."""
    q, keep = runs.q[:, index, :], _linear_window(runs, index)
    return np.array([linear_growth_rate(runs.t[keep], q[keep, k], limit=np.inf) for k in range(5)])


@dataclass(frozen=True)
class Motions:
    """Per coordinate of one run: linear-range growth rate (1/s), role, trend and peak share of the largest."""

    rates: np.ndarray
    roles: list[str]
    trends: list[str]
    shares: np.ndarray


def motions(runs: Runs, index: int, spectral_abscissa: float) -> Motions:
    """Rates, roles and trends of run ``index`` by ``maglev simulate``'s rules (linear range: LINEAR_LIMIT)."""
    q, keep = runs.q[:, index, :], _linear_window(runs, index)
    rates = growth_rates(runs, index)
    peak = np.abs(q[keep]).max(axis=0)
    roles = coordinate_roles(q[0], peak, rates, spectral_abscissa)
    trends = [judged_trend(role, rate) for role, rate in zip(roles, rates, strict=True)]
    return Motions(rates, roles, trends, peak / max(peak.max(), 1e-300))


def figure_runs(model: ForceModel, base: Vehicle5DOFParams | None = None) -> dict[str, Runs]:
    """The runs behind Figs. 9-12."""
    z10 = [operating_point(base, zeta=z) for z in (0.01, 0.05)]
    return {
        "fig9": run(model, [(p, "heave+roll") for p in z10]),
        "fig10": run(model, [(p, "slip") for p in z10]),
        "fig11": run(model, [(operating_point(base, zeta=0.05, z0=z * MM), "slip") for z in (10, 25)]),
        "fig12": run(model, [(operating_point(base, zc=0.0), name) for name in ("heave", "slip", "roll")]),
    }


def reports(model: ForceModel, params: list[Vehicle5DOFParams]) -> list[StabilityReport]:
    return analyse(build_vehicle_5dof(params, model))


def _describe(rates: np.ndarray) -> str:
    return ", ".join(f"{d} {r:+.2f}" for d, r in zip(DOF_5DOF, rates, strict=True)) + " 1/s"


def _describe_motions(m: Motions) -> str:
    """Rates in 1/s, each with its trend; an unjudged coordinate with its share of the largest motion."""
    parts = []
    for dof, rate, role, trend, share in zip(DOF_5DOF, m.rates, m.roles, m.trends, m.shares, strict=True):
        note = f"{trend}, {share:.2%} of the largest" if role in ("driven", "negligible") else trend
        parts.append(f"{dof} {rate:+.2f} ({note})")
    return ", ".join(parts) + " 1/s"


def check_b1(model: ForceModel, runs: dict[str, Runs], base: Vehicle5DOFParams | None = None) -> list[ClaimResult]:
    """b1: z0 = 10 mm, z_c = 3.175 mm: zeta = 0.01 flutters, all five motions grow from either perturbation;
    zeta = 0.05 is stable and the motions decay (Figs. 9, 10)."""
    r01, r05 = reports(model, [operating_point(base, zeta=0.01), operating_point(base, zeta=0.05)])
    results = [
        ClaimResult(
            "b1.flutter_0.01",
            "z0 = 10 mm, z_c = 3.175 mm, zeta = 0.01: flutter (Figs. 9, 10)",
            "flutter",
            f"{r01.classification}, max Re(s) = {r01.spectral_abscissa:+.3f} 1/s",
            r01.classification == "flutter",
            r01.spectral_abscissa,
            "1/s",
            0.2,
        ),
        ClaimResult(
            "b1.stable_0.05",
            "z0 = 10 mm, z_c = 3.175 mm, zeta = 0.05: stable (Figs. 9, 10)",
            "stable",
            f"{r05.classification}, max Re(s) = {r05.spectral_abscissa:+.3f} 1/s",
            r05.classification == "stable",
            -r05.spectral_abscissa,
            "1/s",
            0.2,
        ),
    ]
    for fig, perturbation in (("fig9", "heave and roll"), ("fig10", "slip")):
        for index, (zeta, report) in enumerate(((0.01, r01), (0.05, r05))):
            m = motions(runs[fig], index, report.spectral_abscissa)
            want = "grow" if zeta == 0.01 else "do not grow"
            ok = all(t == "grows" for t in m.trends) if zeta == 0.01 else all(t != "grows" for t in m.trends)
            expected = (
                "every motion grows, each at least 1 % of the largest and not driven at second order"
                if zeta == 0.01
                else "no motion grows"
            )
            results.append(
                boolean_claim(
                    f"b1.rk4_{fig}_zeta_{zeta:.2f}",
                    f"RK4, perturbed in {perturbation}, zeta = {zeta:.2f}: all five motions {want} "
                    f"({fig.replace('fig', 'Fig. ')})",
                    expected,
                    _describe_motions(m),
                    ok,
                )
            )
    return results


def _flutter_modes(report: StabilityReport) -> str:
    modes = [m for m in report.modes if m.kind == "flutter"]
    return "; ".join(f"{m.frequency_hz:.2f} Hz {'+'.join(m.dominant)} (Re {m.eigenvalue.real:+.2f})" for m in modes)


def check_b2(model: ForceModel, runs: dict[str, Runs], base: Vehicle5DOFParams | None = None) -> list[ClaimResult]:
    """b2: z0 = 25 mm, zeta = 0.05: flutter remains, in modes dominated by slip and yaw (Fig. 11)."""
    (r25,) = reports(model, [operating_point(base, z0=25 * MM, zeta=0.05)])
    modes = [m for m in r25.modes if m.kind == "flutter"]
    others = {"heave", "roll", "pitch"}
    slip_yaw = [m for m in modes if {"slip", "yaw"} & set(m.dominant) and not others & set(m.dominant)]
    ok = r25.classification == "flutter" and bool(modes) and len(slip_yaw) == len(modes)
    text = _flutter_modes(r25)
    results = [
        boolean_claim(
            "b2.modes",
            "z0 = 25 mm, zeta = 0.05: flutter in slip and yaw only (Fig. 11)",
            "flutter; unstable modes dominated by slip and/or yaw, heave, roll, pitch stable",
            text or r25.classification,
            ok,
        )
    ]
    m = motions(runs["fig11"], 1, r25.spectral_abscissa)
    flutter = {d for d, t in zip(DOF_5DOF, m.trends, strict=True) if t == "grows"}
    ok = flutter == {"slip", "yaw"}
    results.append(
        boolean_claim(
            "b2.rk4",
            "RK4, z0 = 25 mm, zeta = 0.05, slip perturbed: slip and yaw flutter, heave, roll, pitch do not (Fig. 11)",
            "slip and yaw grow; heave, roll and pitch do not (driven at second order, or below 1 % of the largest)",
            _describe_motions(m),
            ok,
        )
    )
    return results


def check_b3(model: ForceModel, runs: dict[str, Runs]) -> list[ClaimResult]:
    """b3: z_c = 0, zeta = 0.01: heave -> heave only, roll -> roll only, slip -> slip and yaw (Fig. 12)."""
    fig12 = runs["fig12"]
    excited = {"heave": ("heave",), "slip": ("slip", "yaw"), "roll": ("roll",)}
    results = []
    for index, name in enumerate(fig12.labels):
        peak = np.abs(fig12.q[:, index, :]).max(axis=0)
        own = [DOF_5DOF.index(d) for d in excited[name]]
        rest = [k for k in range(5) if k not in own]
        ratio = peak[rest].max() / peak[own].max()
        rates = growth_rates(fig12, index)
        grows = all(rates[k] > RUNAWAY_RATE for k in own)
        worst = DOF_5DOF[rest[int(np.argmax(peak[rest]))]]
        results.append(
            ClaimResult(
                f"b3.{name}",
                f"z_c = 0, zeta = 0.01, {name} perturbed: only {' and '.join(excited[name])} flutter (Fig. 12)",
                f"{' and '.join(excited[name])} grow; the others within {CROSS_MOTION_LIMIT:.0%} of them",
                f"growth {_describe(rates)}; largest other motion {worst} at {ratio:.1%} of the excited",
                grows and ratio <= CROSS_MOTION_LIMIT,
                CROSS_MOTION_LIMIT - ratio if grows else -1.0,
                "-",
                CROSS_MOTION_LIMIT,
            )
        )
    (r0,) = reports(model, [operating_point(zc=0.0)])
    separate = {"heave": False, "roll": False, "slip+yaw": False}
    for m in r0.modes:
        dom = set(m.dominant)
        if dom == {"heave"}:
            separate["heave"] = True
        elif dom == {"roll"}:
            separate["roll"] = True
        elif dom <= {"slip", "yaw"} and "slip" in dom:
            separate["slip+yaw"] = True
    results.append(
        boolean_claim(
            "b3.modes",
            "z_c = 0: separate heave, roll and slip-yaw modes",
            "heave-only, roll-only, slip(+yaw) modes",
            "; ".join(f"{m.frequency_hz:.2f} Hz {'+'.join(m.dominant)} {m.kind}" for m in r0.modes),
            all(separate.values()),
        )
    )
    return results


def check_growth(model: ForceModel, runs: dict[str, Runs], base: Vehicle5DOFParams | None = None) -> ClaimResult:
    """Nonlinear growth (Fig. 9 run, zeta = 0.01) matches the largest real part while the motion is small.

    Judged on the norm of the scaled motion, which the linearly excited modes dominate; a coordinate that
    only second-order terms drive (heave under slip and roll) grows at twice their rate from nothing.
    """
    (r01,) = reports(model, [operating_point(base, zeta=0.01)])
    norm = np.linalg.norm(runs["fig9"].q[:, 0, :], axis=1)
    rate = linear_growth_rate(runs["fig9"].t, norm, limit=LINEAR_LIMIT)
    error = abs(rate - r01.spectral_abscissa) / max(abs(r01.spectral_abscissa), 1e-12)
    return ClaimResult(
        "b.growth_rate",
        "RK4 growth at z0 = 10 mm, zeta = 0.01 matches the largest real part (small motion)",
        f"within {GROWTH_TOLERANCE:.0%}",
        f"envelope of the scaled motion {rate:+.3f} 1/s vs max Re(s) "
        f"{r01.spectral_abscissa:+.3f} 1/s ({error:.1%} apart)",
        r01.spectral_abscissa > 0 and error <= GROWTH_TOLERANCE,
        GROWTH_TOLERANCE - error,
        "-",
        GROWTH_TOLERANCE,
    )


def all_claims(model: ForceModel, runs: dict[str, Runs] | None = None) -> list[ClaimResult]:
    """Every 5-DOF claim (runs the figures if not given)."""
    runs = runs if runs is not None else figure_runs(model)
    return check_b1(model, runs) + check_b2(model, runs) + check_b3(model, runs) + [check_growth(model, runs)]
