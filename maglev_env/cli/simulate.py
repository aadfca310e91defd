"""``maglev simulate``: a nonlinear RK4 time history from a perturbation, judged on its linear range."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env.cli.common import (
    CliError,
    add_operating_point,
    context_line,
    context_of,
    emit,
    finite_float,
    params_of,
    plot_title,
    vehicle_of,
    writable_file,
)
from maglev_env.state import display_unit, is_rotation
from maglev_env.units import DEG, MM


def parse_perturbation(text: str, dof_names: Sequence[str]) -> dict[str, float]:
    """``"slip=1,roll=0.5"`` (mm, degrees) -> SI displacements by coordinate name; a name given twice is an
    error."""
    out: dict[str, float] = {}
    if not text.strip():
        return out
    for item in text.split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in dof_names:
            raise CliError("--perturb", f"expected NAME=VALUE items with NAME in {list(dof_names)}, got {item!r}")
        if name in out:
            raise CliError("--perturb", f"{name} is given twice in {text!r}; give each coordinate once")
        try:
            number = float(value)
        except ValueError as exc:
            raise CliError("--perturb", f"{name}: expected a number, got {value!r}") from exc
        if not np.isfinite(number):
            raise CliError("--perturb", f"{name}: expected a finite number, got {value!r}")
        out[name] = number * (DEG if is_rotation(name) else MM)
    return out


MIN_T_END = 2.0
"""Shortest ``simulate --t-end`` (s): the first and the last second's peaks need two seconds."""


def cmd_simulate(args: argparse.Namespace) -> int:
    from maglev_env.analysis.plots import plot_time_histories
    from maglev_env.analysis.response import envelope_amplitudes, linear_prediction, run_response
    from maglev_env.diagnostics.stability import reports_from_matrices
    from maglev_env.physics.equilibrium import find_equilibrium
    from maglev_env.physics.integrators import rk4_step_problem, simulate
    from maglev_env.physics.linearize import state_matrix

    if not (args.t_end >= MIN_T_END):
        raise CliError(
            "--t-end",
            f"must be at least {MIN_T_END:g} s (the first and the last second's peaks need two seconds), "
            f"got {args.t_end:g}",
        )
    if not (0 < args.dt <= args.t_end):
        raise CliError("--dt", f"must be in (0, t_end], got {args.dt!r}")
    writable_file(args.plot, "--plot")
    vehicle = vehicle_of(args, params_of(args))
    perturbation = parse_perturbation(args.perturb, vehicle.dof_names)
    x_eq = find_equilibrium(vehicle)
    x0 = x_eq.copy()
    for name, value in perturbation.items():
        x0[0, vehicle.dof_names.index(name)] += value
    if np.any(vehicle.gap_events(x0) > 0):
        raise CliError("--perturb", f"{args.perturb!r} already closes a gap or leaves the force map at t = 0")
    problem = rk4_step_problem(np.linalg.eigvals(state_matrix(vehicle, x_eq)[0]), args.dt)
    if problem is not None:
        raise CliError("--dt", f"{args.dt:g} s is too long for RK4 to follow this vehicle: {problem}")
    try:
        trajectory = simulate(vehicle, x0, args.t_end, args.dt, progress=not args.json and sys.stderr.isatty())
    except ValueError as exc:
        message = str(exc)
        raise CliError(
            "--dt" if ("dt" in message.split(" ", 1)[0] or "divide" in message) else "--t-end", message
        ) from exc
    nq = vehicle.nq
    t, q = trajectory.t, trajectory.x[:, 0, :nq] - x_eq[0, :nq]
    event_time = float(trajectory.event_time[0])
    a = state_matrix(vehicle, x_eq)
    report = reports_from_matrices(a, vehicle.dof_names, vehicle.dof_scales)[0]
    q_linear = linear_prediction(a[0], x0[0] - x_eq[0], t)[:, :nq]
    scales = vehicle.dof_scales[0]
    response = run_response(
        t, q, scales, event_time=event_time, q_linear=q_linear, spectral_abscissa=report.spectral_abscissa
    )
    responses = dict(zip(vehicle.dof_names, response.dofs, strict=True))
    document = {
        "dofs": {dof: r.to_dict(dof) for dof, r in responses.items()},
        **response.to_dict(),
        "classification": report.classification,
        "spectral_abscissa": report.spectral_abscissa,
        "event": trajectory.event_names()[0],
        "event_time_s": None if np.isnan(event_time) else event_time,
        "perturb": args.perturb,
        "t_end_s": args.t_end,
        "dt_s": args.dt,
    }
    document.update(context_of(args, vehicle))
    if args.plot:
        sigma = report.spectral_abscissa
        oscillating = report.classification != "divergence"
        roles = [r.role for r in response.dofs]
        amplitudes = envelope_amplitudes(t, q, sigma, response.fit_window_s, roles, signed=not oscillating)
        kick = f"kick {args.perturb} (mm, deg)" if args.perturb else "no kick"
        plot_time_histories(
            t,
            [(args.perturb or "equilibrium", q)],
            vehicle.dof_names,
            args.plot,
            plot_title(
                args, vehicle.force_model.name, f"{kick}; linear: {report.classification}, max Re(s) = {sigma:+.3g} 1/s"
            ),
            event_times=[event_time],
            event_names=[document["event"]],
            envelopes=[(sigma, response.linear_range_end_s, amplitudes, oscillating)],
        )
        document["plot"] = str(args.plot)
    if args.json:
        emit(document)
        return 0
    print(context_line(args, vehicle))
    print(f"perturbation: {args.perturb or 'none'}   t_end = {args.t_end:g} s   trend: {response.trend}")
    print(f"{'dof':<6} {'peak 0-1 s':>14} {'peak last 1 s':>14} {'growth 1/s':>11}  trend")
    for dof, r in responses.items():
        d = r.to_dict(dof)
        _, unit = display_unit(dof)
        rate = f"{r.growth_rate:+.3g}" if r.role in ("excited", "coupled") else f"({r.growth_rate:+.3g})"
        print(
            f"{dof:<6} {d['peak_first_second']:>10.4g} {unit:<3} {d['peak_last_second']:>10.4g} {unit:<3} "
            f"{rate:>11}  {_trend_text(r.trend, r.role)}"
        )
    if response.saturated:
        fitted = f"{response.fit_window_s[0]:.3g}-{response.fit_window_s[1]:.3g} s"
        if response.fit_window_s[1] > response.linear_range_end_s:
            fitted += " (the linear range is too short to fit: the rates are the nonlinear motion's)"
        print(
            f"the run left its linear range at t = {response.linear_range_end_s:.3g} s (saturated); rates fitted "
            f"over {fitted}"
        )
    if document["event"] != "none":
        print(f"run stopped at t = {event_time:.3g} s: {document['event'].replace('_', ' ')}")
    print(f"linear: {report.classification}, spectral abscissa {report.spectral_abscissa:+.4g} 1/s")
    if args.plot:
        print(f"wrote {args.plot}")
    return 0


def _trend_text(trend: str, role: str) -> str:
    """A coordinate's trend for people."""
    from maglev_env.analysis.response import MOTION_FLOOR

    if role == "driven":
        return "driven (started at rest; grows faster than any eigenvalue: pumped by the other motions)"
    if role == "negligible":
        return f"negligible (below {MOTION_FLOOR:.0%} of the largest motion)"
    return trend if role == "excited" else f"{trend} (set moving by the others)"


def add_parser(sub: Any) -> None:
    """``maglev simulate``'s arguments."""
    p = sub.add_parser("simulate", help="nonlinear RK4 time history from a perturbation")
    add_operating_point(p)
    p.add_argument("--perturb", default="slip=1,roll=0.5", help="initial offsets NAME=VALUE,... (mm, degrees)")
    p.add_argument("--t-end", type=finite_float, default=5.0, help="duration, s (default 5, at least 2)")
    p.add_argument("--dt", type=finite_float, default=1e-3, help="RK4 step, s (default 0.001)")
    p.add_argument("--plot", type=Path, default=None, help="write the time histories to this PNG")
    p.set_defaults(func=cmd_simulate)
