"""The ``maglev`` command line: stability, simulate, map, reproduce, train, tune, evaluate, robustness, compare,
bench.

Gaps are in millimetres and angles in degrees here (the paper's units); everything is converted to SI at
this boundary (:mod:`maglev_env.units`). Bad arguments exit with status 2 and a one-line message naming
the argument. Contracts (names of flags and JSON fields) are relied on by other tools: keep them.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env import __version__
from maglev_env.io import to_json, write_text_atomic
from maglev_env.params import ParameterError
from maglev_env.state import display_unit, is_rotation
from maglev_env.units import DEG, MM
from maglev_env.vehicles import VEHICLES

BASELINE_NAMES = ("zero", "passive-damping", "lqr", "lqr-held")
"""The baselines ``--policy`` takes by name (:data:`maglev_env.control.BASELINES`; a test keeps them equal:
importing the baselines here would load scipy for ``maglev --help``)."""

MODELS = tuple(VEHICLES)
"""Vehicle models on the command line."""
GAP_FLAGS = {
    name: {flag: round(getattr(spec.params(), flag) / MM, 9) for flag in spec.geometry_flags}
    for name, spec in VEHICLES.items()
}
"""Geometry flags of each model (mm) and their defaults (the parameter classes' defaults: the paper's
operating points)."""


class CliError(Exception):
    """A bad argument: ``(argument, message)``; reported by argparse with exit status 2."""


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from exc
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _add_operating_point(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", choices=MODELS, default="3dof", help="vehicle model (default 3dof)")
    parser.add_argument("--h0", type=_finite_float, default=None, help="3dof: levitation gap h0, mm (default 25)")
    parser.add_argument("--g0", type=_finite_float, default=None, help="3dof: guidance gap g0, mm (default 12.7)")
    parser.add_argument("--z0", type=_finite_float, default=None, help="5dof: vertical gap z0, mm (default 10)")
    parser.add_argument("--y0", type=_finite_float, default=None, help="5dof: lateral gap y0, mm (default 10)")
    parser.add_argument("--zc", type=_finite_float, default=None, help="5dof: c.g. above magnets, mm (default 3.175)")
    parser.add_argument("--zeta", type=_finite_float, default=0.0, help="structural damping ratio (default 0)")
    parser.add_argument("--speed", type=_finite_float, default=36.0, help="speed v, m/s (default 36)")
    parser.add_argument("--mass", type=_finite_float, default=None, help="vehicle mass, kg (default: lift = weight)")
    parser.add_argument("--preset", default=None, help="force preset name or .json path (default: the model's)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _gaps_mm(args: argparse.Namespace) -> dict[str, float]:
    """The model's geometry flags (mm), defaults filled in; another model's flag is an error."""
    for model, flags in GAP_FLAGS.items():
        if model != args.model:
            for flag in flags:
                if getattr(args, flag) is not None:
                    raise CliError(f"--{flag}", f"applies to --model {model} only (this is --model {args.model})")
    return {
        flag: default if getattr(args, flag) is None else getattr(args, flag)
        for flag, default in GAP_FLAGS[args.model].items()
    }


def _params(args: argparse.Namespace) -> Any:
    kind = VEHICLES[args.model].params
    values: dict[str, Any] = {name: value * MM for name, value in _gaps_mm(args).items()}
    values.update(zeta=args.zeta, speed=args.speed, mass=args.mass)
    try:
        return kind(**values)
    except ParameterError as exc:
        raise _parameter_error(exc, args) from exc


def _flag_for(field: str, args: argparse.Namespace) -> str:
    """The command-line flag of a parameter (``--model`` for geometry fixed by the model)."""
    flags = {"speed": "--speed", "zeta": "--zeta", "mass": "--mass", **{k: f"--{k}" for k in GAP_FLAGS[args.model]}}
    return flags.get(field, "--model")


_LENGTH = re.compile(r"(?P<low>\[)?(?P<a>-?[0-9][0-9.e+-]*)(?:, (?P<b>-?[0-9][0-9.e+-]*)\])? m(?![/\w^])")
"""A length in metres in a message (``0.1 m``, ``[0.001, 0.08] m``; not ``36 m/s`` or ``m^2``)."""


def _number(value: float) -> str:
    """A number as a person reads it: up to 6 significant digits, no float noise (``3.065``, not
    ``3.0650000000000004``)."""
    return f"{value:.6g}" if math.isfinite(value) else ("inf" if value > 0 else "-inf")


def _lengths_in_mm(text: str) -> str:
    """Lengths written ``0.1 m`` or ``[0.001, 0.06] m`` in a message, re-stated in mm."""

    def convert(match: re.Match[str]) -> str:
        a = _number(float(match["a"]) / MM)
        if match["b"] is None:
            return f"{a} mm" if match["low"] is None else match[0]
        return f"[{a}, {_number(float(match['b']) / MM)}] mm"

    return _LENGTH.sub(convert, text)


def parameter_message(exc: ParameterError, name: str) -> str:
    """A bad parameter's message in the command line's units (mm for lengths), led by ``name`` (a flag such as
    ``--h0``, or ``h0 =`` for a swept value): ``--h0 -5 mm is out of range; allowed (0, 200] mm``."""
    from maglev_env.analysis.plots import parameter_unit

    stated = getattr(exc, "unit", None)  # the SI unit the parameter states, if it does
    if stated == "m":
        scale, unit = MM, "mm"
    elif stated:
        scale, unit = 1.0, stated
    else:
        scale, unit = parameter_unit(exc.field)
    value, low, high = (getattr(exc, key, None) for key in ("value", "low", "high"))
    low_open = getattr(exc, "low_open", True)
    if value is None or low is None or high is None:  # (not a range error: its message, lengths in mm)
        return _lengths_in_mm(str(exc)) if unit == "mm" else str(exc)
    suffix = f" {unit}" if unit and unit != "SI" else ""
    left = "(" if low_open else "["
    shown = _number(float(value) / scale) if isinstance(value, (int, float)) else repr(value)
    lowest = _number(float(low) / scale)
    if math.isinf(float(high)):
        allowed = f"{'>' if low_open else '>='} {lowest}{suffix}"
    else:
        allowed = f"{left}{lowest}, {_number(float(high) / scale)}]{suffix}"
    return f"{name} {shown}{suffix} is out of range; allowed {allowed}"


def _parameter_error(exc: ParameterError, args: argparse.Namespace) -> CliError:
    """A :class:`CliError` for a bad parameter, on its flag, in the command line's units."""
    flag = _flag_for(exc.field, args)
    if flag == "--model":
        return CliError(flag, parameter_message(exc, f"{exc.field} ="))
    return CliError(flag, parameter_message(exc, flag))


def _default_preset(model: str) -> str:
    return VEHICLES[model].default_preset


def _vehicle(args: argparse.Namespace, params: Any):
    from maglev_env.diagnostics.sweeps import builder_for

    model = _force_model(args)
    try:
        return builder_for(params)(params, model)
    except ParameterError as exc:
        raise _parameter_error(exc, args) from exc
    except ValueError as exc:
        raise CliError("--preset", str(exc)) from exc


def _force_model(args: argparse.Namespace) -> Any:
    """The force model of ``--preset`` (default: the model's preset)."""
    from maglev_env.forces.registry import resolve_force_model

    try:
        return resolve_force_model(args.preset or _default_preset(args.model))
    except ValueError as exc:
        raise CliError("--preset", str(exc)) from exc


def _emit(document: dict[str, Any]) -> None:
    print(to_json(document), end="")


def cmd_stability(args: argparse.Namespace) -> int:
    from maglev_env.diagnostics.stability import analyse

    vehicle = _vehicle(args, _params(args))
    report = analyse(vehicle)[0]
    if args.json:
        document = report.to_dict()
        document.update(_context(args, vehicle))
        _emit(document)
    else:
        print(_context_line(args, vehicle))
        print(report.table())
    return 0


def _context(args: argparse.Namespace, vehicle: Any) -> dict[str, Any]:
    from maglev_env.physics.equilibrium import find_equilibrium

    h, g, _, _ = vehicle.gaps(find_equilibrium(vehicle))
    return {
        "model": args.model,
        "preset": vehicle.force_model.name,
        "operating_point": _operating_point(args),
        "mass_kg": float(vehicle.mass[0, 0]),
        "equilibrium_gap_vertical_mm": (h[0] / MM).tolist(),
        "equilibrium_gap_lateral_mm": (g[0] / MM).tolist(),
        "version": __version__,
    }


def _context_line(args: argparse.Namespace, vehicle: Any) -> str:
    gaps = "  ".join(f"{k} = {v:g} mm" for k, v in _gaps_mm(args).items())
    return (
        f"{args.model}  {gaps}  zeta = {args.zeta:g}  v = {args.speed:g} m/s  preset = {vehicle.force_model.name}  "
        f"mass = {vehicle.mass[0, 0]:.4g} kg"
    )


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


def _title(args: argparse.Namespace, preset: str, extra: str = "", swept: str | Sequence[str] | None = None) -> str:
    """A figure title with the operating point: model, gaps, speed, zeta, preset (and ``extra``); a ``swept``
    parameter (or several) is named as swept instead of its fixed value."""
    held = _operating_point(args, swept)
    gaps = [f"{k[:-3]} = {v:g} mm" for k, v in held.items() if k.endswith("_mm")]
    others = [
        f"v = {args.speed:g} m/s" if "speed_m_s" in held else "",
        f"zeta = {args.zeta:g}" if "zeta" in held else "",
    ]
    mass = [] if args.mass is None else [f"m = {args.mass:g} kg"]
    parts = [*gaps, *(p for p in others if p), *mass, f"preset {preset}"]
    named = swept if isinstance(swept, str) or swept is None else ", ".join(swept)
    text = f"{args.model}: " + ", ".join(parts) + (f"; {named} swept" if named else "")
    return f"{text}\n{extra}" if extra else text


def _operating_point(args: argparse.Namespace, swept: str | Sequence[str] | None = None) -> dict[str, float]:
    """The operating point as the JSON documents give it (gaps in mm), without the ``swept`` parameters."""
    omitted = {swept} if isinstance(swept, str) else set(swept or ())
    point = {f"{k}_mm": v for k, v in _gaps_mm(args).items() if k not in omitted}
    if "zeta" not in omitted:
        point["zeta"] = args.zeta
    if "speed" not in omitted:
        point["speed_m_s"] = args.speed
    return point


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
    _writable_file(args.plot, "--plot")
    vehicle = _vehicle(args, _params(args))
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
    document.update(_context(args, vehicle))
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
            _title(
                args, vehicle.force_model.name, f"{kick}; linear: {report.classification}, max Re(s) = {sigma:+.3g} 1/s"
            ),
            event_times=[event_time],
            event_names=[document["event"]],
            envelopes=[(sigma, response.linear_range_end_s, amplitudes, oscillating)],
        )
        document["plot"] = str(args.plot)
    if args.json:
        _emit(document)
        return 0
    print(_context_line(args, vehicle))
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


def sweep_help() -> str:
    """The ``--sweep`` help: the unit each sweepable parameter takes on the command line."""
    import dataclasses

    from maglev_env.analysis.plots import parameter_unit

    names: dict[str, None] = {}
    for kind in (spec.params for spec in VEHICLES.values()):
        names.update({f.name: None for f in dataclasses.fields(kind) if f.name != "inertia_factors"})
    by_unit: dict[str, list[str]] = {}
    for name in names:
        by_unit.setdefault(parameter_unit(name)[1] or "-", []).append(name)
    order = ["mm", "m/s", "kg", "S/m", "m/s^2", "-"]
    groups = sorted(by_unit.items(), key=lambda item: order.index(item[0]) if item[0] in order else len(order))
    units = "; ".join(f"{unit}: {', '.join(group)}" for unit, group in groups)
    return f"NAME=START:STOP:STEP in the command line's units, e.g. h0=5:40:0.5 (v = speed). Units: {units}"


def parse_sweep(text: str) -> tuple[str, np.ndarray]:
    """``"h0=5:40:0.5"`` -> ("h0", SI values); lengths in mm as every other flag, speed ("v" or "speed") in
    m/s, the rest in SI (:func:`maglev_env.analysis.plots.parameter_unit`)."""
    from maglev_env.analysis.plots import parameter_unit

    name, sep, spec = text.partition("=")
    name = {"v": "speed"}.get(name.strip(), name.strip())
    parts = spec.split(":")
    if not sep or len(parts) != 3:
        raise CliError("--sweep", f"expected NAME=START:STOP:STEP (e.g. h0=5:40:0.5), got {text!r}")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError as exc:
        raise CliError("--sweep", f"START, STOP and STEP must be numbers, got {spec!r}") from exc
    if not (np.isfinite([start, stop, step]).all() and step > 0 and stop >= start):
        raise CliError("--sweep", f"need finite START <= STOP and STEP > 0, got {spec!r}")
    count = int(np.floor((stop - start) / step + 1e-9)) + 1
    if count > 100_000:
        raise CliError("--sweep", f"{count} points is too many (at most 100000)")
    return name, (start + step * np.arange(count)) * parameter_unit(name)[0]


def cmd_map(args: argparse.Namespace) -> int:
    from maglev_env.analysis.plots import parameter_unit, plot_stability_map
    from maglev_env.diagnostics.sweeps import analyse_grid

    axes = _map_axes(args)
    scale = _scale(args)
    _writable_file(args.out, "--out")
    if args.out is not None and len(axes) > 2:
        raise CliError("--out", f"a plot shows one or two swept parameters, this map sweeps {len(axes)}")
    base = _params(args)
    model = _force_model(args)
    if args.policy is not None:
        return _closed_loop_map(args, axes, base, model, scale)
    if args.design_at is not None or args.env is not None:
        raise CliError("--design-at" if args.design_at is not None else "--env", "needs --policy (a closed-loop map)")
    smap = _swept(lambda: analyse_grid(base, axes, model, scale=scale), axes, args)
    if len(axes) > 1:
        return _grid_map_report(args, axes, smap, model, None)
    (name,) = axes
    values = axes[name]
    scale_unit, unit = parameter_unit(name)
    document = _map_document(args, axes, smap, model)
    if args.out:
        plot_stability_map(smap, args.out, _title(args, model.name, swept=name))
        document["plot"] = str(args.out)
    if args.json:
        _emit(document)
        return 0
    kinds = np.asarray(smap.classification)
    shown = f" {unit}" if unit else ""
    print(_title(args, model.name, swept=name))
    print(f"{len(values)} operating points; " + ", ".join(f"{k}: {int((kinds == k).sum())}" for k in np.unique(kinds)))
    for kind in ("flutter", "divergence", "no_equilibrium"):
        mask = kinds == kind
        if mask.any():
            v = smap.values[mask] / scale_unit
            print(f"{kind.replace('_', ' ')}: {name} from {v.min():.6g} to {v.max():.6g}{shown}")
    finite = np.isfinite(smap.spectral_abscissa)
    if finite.any():
        from maglev_env.diagnostics.stability import ABS_TOL

        worst = int(np.nanargmax(smap.spectral_abscissa))
        largest = smap.spectral_abscissa[worst]
        text = f"0 (neutral: |Re(s)| <= {ABS_TOL:g})" if abs(largest) <= ABS_TOL else f"{largest:+.4g} 1/s"
        print(f"largest Re(s): {text} at {name} = {smap.values[worst] / scale_unit:.6g}{shown}")
    if args.out:
        print(f"wrote {args.out}")
    return 0


MAX_MAP_POINTS = 10_000_000
"""Most operating points of one ``maglev map`` (the product of its sweeps)."""


def _map_axes(args: argparse.Namespace) -> dict[str, np.ndarray]:
    """The swept parameters (``--sweep``, once per parameter) and their SI values."""
    axes: dict[str, np.ndarray] = {}
    for text in args.sweep:
        name, values = parse_sweep(text)
        if name in axes:
            raise CliError("--sweep", f"{name} is swept twice; give each parameter one --sweep")
        axes[name] = values
    total = int(np.prod([v.size for v in axes.values()]))
    if total > MAX_MAP_POINTS:
        raise CliError("--sweep", f"the grid has {total} points, too many (at most {MAX_MAP_POINTS})")
    return axes


def _swept(run: Any, axes: dict[str, np.ndarray], args: argparse.Namespace) -> Any:
    """``run()`` (a map), its parameter errors reported on ``--sweep`` or on the flag they concern."""
    from maglev_env.scale import BackendError

    try:
        return run()
    except BackendError as exc:
        raise CliError("--backend", str(exc)) from exc
    except ParameterError as exc:
        if exc.field in axes:
            raise CliError("--sweep", parameter_message(exc, f"{exc.field} =")) from exc
        raise _parameter_error(exc, args) from exc
    except ValueError as exc:
        raise CliError("--sweep", str(exc)) from exc


def _scale(args: argparse.Namespace) -> Any:
    """The :class:`~maglev_env.scale.Scale` of ``--backend``, ``--address``, ``--chunk-size`` and ``--chunks``
    (``None``: the local backend in one batch, as without these flags)."""
    from maglev_env.scale import Backend, BackendError, Scale

    if args.backend == "local" and args.address is None and args.chunk_size is None and args.chunks is None:
        return None
    try:
        backend = Backend(args.backend, args.address)
    except BackendError as exc:
        raise CliError("--address", str(exc)) from exc
    if args.chunks is not None:
        _writable_folder(args.chunks, "--chunks")
    return Scale(backend, args.chunk_size, args.chunks, progress=not args.json and sys.stderr.isatty())


def _add_scale(parser: argparse.ArgumentParser, unit: str) -> None:
    """``--backend``, ``--address``, ``--chunk-size`` and ``--chunks``."""
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help=f"where the {unit}s run: this process (default) or Ray tasks (the ray extra: pip install -e '.[ray]')",
    )
    parser.add_argument(
        "--address", default=None, help="Ray cluster address (e.g. auto or ray://head:10001; default: a local Ray)"
    )
    parser.add_argument("--chunk-size", type=_positive_int, default=None, help=f"{unit}s per task (default: tuned)")
    parser.add_argument(
        "--chunks",
        type=Path,
        default=None,
        help="keep finished chunks in this folder; the same command run again resumes from them",
    )


def parse_design_at(text: str) -> dict[str, float]:
    """``"h0=25,speed=36"`` (the command line's units) -> ``{"h0": 0.025, "speed": 36.0}`` (SI)."""
    from maglev_env.analysis.plots import parameter_unit

    out: dict[str, float] = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        name = {"v": "speed"}.get(name.strip(), name.strip())
        try:
            number = float(value) if sep else math.nan
        except ValueError:
            number = math.nan
        if not math.isfinite(number):
            raise CliError("--design-at", f"expected NAME=VALUE,... (e.g. h0=25,speed=36), got {item!r}")
        if name in out:
            raise CliError("--design-at", f"{name} is given twice in {text!r}")
        out[name] = number * parameter_unit(name)[0]
    return out


def _closed_loop_map(args: argparse.Namespace, axes: dict[str, np.ndarray], base: Any, model: Any, scale: Any) -> int:
    """``maglev map --policy``: the open- and closed-loop stability of a controller over the sweep."""
    import dataclasses

    from maglev_env.control.loop_map import closed_loop_map, loop_design, task_config_of

    design_at = None if args.design_at is None else parse_design_at(args.design_at)
    if design_at is not None:
        fields = {f.name for f in dataclasses.fields(base)}
        unknown = sorted(set(design_at) - fields)
        if unknown:
            raise CliError("--design-at", f"unknown parameters {unknown}; valid: {', '.join(sorted(fields))}")
    try:
        config = None if args.env is None else task_config_of(args.env, args.model)
    except ValueError as exc:
        raise CliError("--env", str(exc)) from exc
    try:
        design = loop_design(args.policy, base, model, config=config, design_at=design_at)
    except ParameterError as exc:
        flag = "--design-at" if design_at and exc.field in design_at else None
        raise (CliError(flag, parameter_message(exc, flag)) if flag else _parameter_error(exc, args)) from exc
    except ValueError as exc:
        raise CliError("--policy", str(exc)) from exc
    loop = _swept(lambda: closed_loop_map(base, axes, design, model, scale=scale), axes, args)
    return _grid_map_report(args, axes, loop.open_loop, model, loop)


def _map_document(
    args: argparse.Namespace, axes: dict[str, np.ndarray], smap: Any, model: Any, *, with_axes: bool = False
) -> dict[str, Any]:
    """``maglev map --json``'s document of an open-loop map over ``axes``: the swept values in the command
    line's units (one list per point for several axes; ``with_axes``: each axis's own values too), the map's
    own fields, and what was held."""
    from maglev_env.analysis.plots import parameter_unit

    names = list(axes)
    units = [parameter_unit(name) for name in names]
    points = np.atleast_2d(smap.values.T).T / np.array([scale for scale, _ in units])
    fields = smap.to_dict()
    document: dict[str, Any] = {"model": args.model, "sweep": ",".join(names)}
    if with_axes:
        document["axes"] = [
            {"name": n, "unit": unit or "-", "values": (axes[n] / scale).tolist()}
            for n, (scale, unit) in zip(names, units, strict=True)
        ]
    document |= {
        "values": points.tolist() if len(names) > 1 else points[:, 0].tolist(),
        "unit": ",".join(unit or "-" for _, unit in units),
        "classification": fields["classification"],
        "spectral_abscissa": fields["spectral_abscissa"],
        "eigenvalues": fields["eigenvalues"],
        "preset": model.name,
        "operating_point": _operating_point(args, names),
        "version": __version__,
    }
    for key, value in fields.items():
        document.setdefault(key, value)
    return document


def _grid_map_report(args: argparse.Namespace, axes: dict[str, np.ndarray], smap: Any, model: Any, loop: Any) -> int:
    """The JSON and text of a map over several swept parameters, or of a closed-loop map (``loop``)."""
    from maglev_env.analysis.plots import parameter_unit, plot_stability_regions

    names = list(axes)
    units = {name: parameter_unit(name) for name in names}
    points = np.atleast_2d(smap.values.T).T / np.array([units[n][0] for n in names])
    document = _map_document(args, axes, smap, model, with_axes=True)
    title = _title(args, model.name, swept=names)
    if loop is not None:
        document.update(loop.to_dict())
        design = document["design"]
        if "design_point" in design:
            design["design_point"] = _in_cli_units(design["design_point"])
        title += f"\nclosed loop: {_design_text(design)}"
    if args.out:
        closed = None if loop is None else loop.closed_loop_abscissa
        label = "closed loop" if loop is None else f"closed loop ({loop.design.policy})"
        plot_stability_regions(axes, smap.spectral_abscissa, closed, args.out, title, closed_label=label)
        document["plot"] = str(args.out)
    if args.json:
        _emit(document)
        return 0
    kinds = np.asarray(smap.classification)
    print(title)
    counts = ", ".join(f"{k}: {int((kinds == k).sum())}" for k in np.unique(kinds))
    print(f"{len(kinds)} operating points; open loop: {counts}")
    if loop is not None:
        stable = loop.closed_loop_stable
        counted = int(sum(v is not None for v in stable))
        closed = stable == True  # noqa: E712 (an object array: True, False or None)
        both = int(np.sum(closed & (kinds != "stable")))
        print(
            f"closed loop ({loop.design.policy}): stable at {int(closed.sum())} of {counted} points with an "
            f"equilibrium; stabilised where the vehicle is not: {both}"
        )
        finite = np.isfinite(loop.closed_loop_abscissa)
        if finite.any():
            worst = int(np.nanargmax(loop.closed_loop_abscissa))
            at = zip(names, points[worst], strict=True)
            where = ", ".join(f"{n} = {v:.6g} {units[n][1]}".rstrip() for n, v in at)
            print(f"largest closed-loop Re(s): {loop.closed_loop_abscissa[worst]:+.4g} 1/s at {where}")
    if args.out:
        print(f"wrote {args.out}")
    return 0


def _design_text(design: dict[str, Any]) -> str:
    """How a closed-loop map's controller meets the points (its JSON ``design``), for titles and tables."""
    if design["mode"] == "scheduled":
        return f"{design['policy']}, designed at every point (scheduled)"
    if design["mode"] == "held":
        at = ", ".join(f"{k} = {v:g}" for k, v in design.get("design_point", {}).items()) or "the operating point"
        added = design.get("added_zeta")
        extra = f" (zeta + {added:.3g})" if added else ""
        return f"{design['policy']}{extra}, designed at {at} and held (SI gains)"
    return f"{design['policy']}, the same policy at every point"


def _in_cli_units(point: dict[str, float]) -> dict[str, float]:
    """SI parameter values keyed as the JSON documents key them: ``h0_mm``, ``speed_m_s``, ``zeta``."""
    from maglev_env.analysis.plots import parameter_unit

    out = {}
    for name, value in point.items():
        scale, unit = parameter_unit(name)
        suffix = "" if unit in ("", "SI") else "_" + unit.replace("/", "_").replace("^", "")
        out[name + suffix] = value / scale
    return out


def cmd_reproduce(args: argparse.Namespace) -> int:
    from maglev_env.analysis.reproduce import reproduce

    vehicles = ("3dof", "5dof") if args.model == "all" else (args.model,)
    out = _writable_folder(Path(args.out), "--out")
    try:
        summary = reproduce(out, vehicles=vehicles, quick=args.quick, progress=not args.json)
    except OSError as exc:
        raise CliError("--out", f"cannot write into {str(out)!r}: {exc.strerror or exc}") from exc
    if args.json:
        _emit(summary)
    failed = [c["id"] for c in summary["claims"] if c["required"] and not c["pass"]]
    return 1 if failed and args.strict else 0


def _writable_folder(path: Path, flag: str) -> Path:
    """``path`` as a folder that exists (made if needed) and takes a file (a probe is written and removed),
    else a :class:`CliError`: checked before the work, not found out after it."""
    import tempfile

    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise CliError(flag, f"cannot write into the folder {str(path)!r}: {exc.strerror or exc}") from exc
    return path


def _writable_file(path: Path | None, flag: str) -> Path | None:
    """``path`` (if given) as a file whose folder exists (made if needed) and can be written into."""
    if path is None:
        return None
    if path.is_dir():
        raise CliError(flag, f"{str(path)!r} is a folder; give a file name such as {str(path / 'out.png')!r}")
    _writable_folder(path.parent if str(path.parent) else Path("."), flag)
    return path


def _int_at_least(minimum: int, what: str):
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"expected a {what} integer, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1, "positive")
_non_negative_int = _int_at_least(0, "non-negative")


def cmd_train(args: argparse.Namespace) -> int:
    from maglev_env.training.config import TrainConfig, load_config
    from maglev_env.training.ppo import load_run_config, read_meta, summary_line, train

    if args.resume is not None:
        if args.config is not None:
            raise CliError("--config", "a resumed run keeps its own config.yaml; give --resume alone")
        config = load_run_config(args.resume)
    elif args.config is None:
        raise CliError("--config", "required (or --resume RUN_DIR to continue a run)")
    else:
        config = load_config(args.config, TrainConfig)
    overrides = {}
    if args.total_timesteps is not None:
        overrides["total_timesteps"] = args.total_timesteps
    if args.seed is not None:
        if args.resume is not None:
            raise CliError("--seed", "a resumed run keeps its seed")
        overrides["seed"] = args.seed
    if overrides:
        config = TrainConfig.model_validate({**config.model_dump(), **overrides})
    sessions_before = len(read_meta(args.resume).get("sessions", [])) if args.resume is not None else 0
    run_dir = train(
        config,
        args.out,
        resume=args.resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
        command=["maglev", *sys.argv[1:]],
    )
    sessions = read_meta(run_dir).get("sessions", [])
    if len(sessions) > sessions_before:  # (a resume with nothing left to train adds no session)
        print(summary_line(sessions[-1]))
    print(f"run folder: {run_dir}  (model: {run_dir / 'model.zip'})")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from maglev_env.scale import BackendError
    from maglev_env.scale.backend import ray_module
    from maglev_env.training.config import TuneConfig, load_config

    config = load_config(args.config, TuneConfig)
    _writable_folder(Path(args.out), "--out")
    try:
        ray_module()
        from maglev_env.training.tune import tune_ppo

        document = tune_ppo(config, args.out, address=args.address, verbose=0 if args.json else 1)
    except BackendError as exc:
        raise CliError("--address" if args.address else "--config", str(exc)) from exc
    if args.json:
        _emit(document)
        return 0
    best = document["best"]
    values = ", ".join(f"{k} = {v}" for k, v in best["values"].items())
    print(
        f"{config.name}: {len(document['trials'])} trials finished; best {document['metric']} "
        f"{best[document['metric']]:.4g} after {best['rounds']} rounds ({values})"
    )
    print(f"best configuration: {document['best_config']}  (maglev train --config {document['best_config']})")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    if args.video is not None:
        from maglev_env.evaluation.video import check_video_path

        try:
            check_video_path(args.video)
        except ValueError as exc:
            raise CliError("--video", str(exc)) from exc
    from maglev_env.evaluation.rollout import resolve_policy

    handle = resolve_policy(args.policy, args.env)  # (once: the episodes and the video share the design or model)
    evaluation = _run_episodes(args, handle)
    summary = evaluation.summary()
    if args.video is not None:
        from maglev_env.evaluation.video import record_episode

        summary["video"] = record_episode(handle, args.env, args.video, args.seed)
        if not args.json:
            video = summary["video"]
            print(f"video: {video['video']} ({video['frames']} frames at {video['fps']} frames/s, seed {args.seed})")
    if args.json:
        _emit(summary)
        return 0
    print(evaluation_text(summary))
    return 0


def _run_episodes(args: argparse.Namespace, handle: Any) -> Any:
    """The policy's (a resolved handle) seeded episodes on ``args.env``, in this process or in chunks on
    ``--backend``."""
    from maglev_env.scale import BackendError
    from maglev_env.scale.episodes import evaluate_chunked

    scale = _scale(args)
    try:
        return evaluate_chunked(handle, args.env, args.episodes, args.seed, scale=scale, progress=not args.json)
    except BackendError as exc:
        raise CliError("--backend", str(exc)) from exc


def parse_randomize(texts: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``["h0=20:30", "speed=30:40"]`` (the command line's units) -> ``{"h0": (0.02, 0.03), ...}`` (SI)."""
    from maglev_env.analysis.plots import parameter_unit

    out: dict[str, tuple[float, float]] = {}
    for text in texts:
        name, sep, spec = text.partition("=")
        name = {"v": "speed"}.get(name.strip(), name.strip())
        parts = spec.split(":")
        try:
            low, high = (float(p) for p in parts) if sep and len(parts) == 2 else (math.nan, math.nan)
        except ValueError:
            low, high = math.nan, math.nan
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise CliError("--randomize", f"expected NAME=LOW:HIGH with LOW <= HIGH (e.g. h0=20:30), got {text!r}")
        if name in out:
            raise CliError("--randomize", f"{name} is given twice; give each parameter one --randomize")
        unit = parameter_unit(name)[0]
        out[name] = (low * unit, high * unit)
    return out


def cmd_robustness(args: argparse.Namespace) -> int:
    from maglev_env.scale import BackendError
    from maglev_env.scale.robustness import plot_robustness, robustness

    randomize = parse_randomize(args.randomize)
    out = None if args.out is None else _writable_folder(Path(args.out), "--out")
    scale = _scale(args)
    try:
        document = robustness(args.policy, args.env, randomize, args.samples, args.seed, scale=scale)
    except BackendError as exc:
        raise CliError("--backend", str(exc)) from exc
    except ParameterError as exc:
        if exc.field in randomize:
            raise CliError("--randomize", parameter_message(exc, f"{exc.field} =")) from exc
        raise CliError("--env", str(exc)) from exc
    except ValueError as exc:
        text = str(exc)
        raise CliError("--randomize" if "randomi" in text else "--policy", text) from exc
    document["randomize_cli"] = {k: [v / _unit(k) for v in bounds] for k, bounds in randomize.items()}
    if out is not None:
        plot_robustness(document, out / "robustness.png", f"randomised: {_ranges_text(document)}")
        document["plot"] = str(out / "robustness.png")
        write_text_atomic(out / "robustness.json", to_json(document))
    if args.json:
        _emit(document)
        return 0
    print(robustness_text(document))
    if out is not None:
        print(f"wrote {out / 'robustness.json'} and {out / 'robustness.png'}")
    return 0


def _unit(name: str) -> float:
    from maglev_env.analysis.plots import parameter_unit

    return parameter_unit(name)[0]


def _ranges_text(document: dict[str, Any]) -> str:
    """``h0 20..32 mm, zeta 0..0.02``: the randomised ranges in the command line's units."""
    from maglev_env.analysis.plots import parameter_unit

    def unit(name: str) -> str:
        shown = parameter_unit(name)[1]
        return f" {shown}" if shown and shown != "SI" else ""

    return ", ".join(f"{k} {lo:g}..{hi:g}{unit(k)}" for k, (lo, hi) in document["randomize_cli"].items())


def robustness_text(document: dict[str, Any]) -> str:
    """``maglev robustness``'s summary for people."""
    from maglev_env.evaluation.text import format_number, format_percent

    low, high = document["failure_rate_ci"]
    level = f"{document['confidence']:.0%}"
    reasons = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sorted(document["failures"].items()))
    ranges = _ranges_text(document)
    lines = [
        f"{document['policy']} on {document['env']}: {document['samples']} randomised vehicles ({ranges}; "
        f"seeds {document['seed']}..{document['seed'] + document['samples'] - 1})",
        f"failures: {format_percent(document['failure_rate'])} ({level} interval {format_percent(low)} - "
        f"{format_percent(high)}){': ' + reasons if reasons else ''}",
    ]
    scaled = document["scaled_rms"]
    if scaled["mean"] is not None:
        ci = scaled["ci"]
        interval = "" if ci[0] is None else f" ({level} interval {format_number(ci[0], 4)} - {format_number(ci[1], 4)})"
        lines.append(
            f"survivors ({document['survivors']}): RMS scaled motion {format_number(scaled['mean'], 4)}{interval}"
        )
        for dof, row in document["rms"].items():
            ci = row["ci"]
            interval = "" if ci[0] is None else f"  [{format_number(ci[0], 4)}, {format_number(ci[1], 4)}]"
            lines.append(f"  {dof:<6} rms {format_number(row['mean'], 4):>9} {row['unit']:<3}{interval}")
    return "\n".join(lines)


def evaluation_text(summary: dict[str, Any]) -> str:
    """``maglev evaluate``'s summary for people: percentages, ``never settled``, sensible digits."""
    from maglev_env.evaluation.text import format_number, format_percent, format_settling

    episodes, seed = summary["episodes"], summary["seed"]
    failed = round(summary["failure_rate"] * episodes)
    reasons = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sorted(summary.get("failures", {}).items()))
    lines = [
        f"{summary['policy']} on {summary['env']}: {episodes} episodes (seeds {seed}..{seed + episodes - 1})",
        f"failures: {format_percent(summary['failure_rate'])} ({failed} of {episodes}"
        f"{': ' + reasons if reasons else ''})"
        f"   mean return {format_number(summary['mean_return'], 4)} (std {format_number(summary['std_return'], 3)})"
        f"   mean length {format_number(summary['mean_length_s'])} s",
        f"settling: {format_settling(summary['settling_time_s'], summary['settled_fraction'], episodes)}"
        f"   control energy {format_number(summary['control_energy'])} s per episode",
    ]
    if summary.get("mean_episode_cost") is not None:
        lines.append(
            f"constraint cost: {format_number(summary['mean_episode_cost'], 4)} per episode"
            f"   steps in violation {format_percent(summary['violation_fraction'])}"
        )
    for dof, rms in summary["rms"].items():
        unit = summary["units"][dof]
        peak = format_number(summary["peak"][dof], 4)
        lines.append(f"  {dof:<6} rms {format_number(rms, 4):>9} {unit:<3}  peak {peak:>9} {unit}")
    return "\n".join(lines)


def cmd_compare(args: argparse.Namespace) -> int:
    from maglev_env.evaluation.compare import compare
    from maglev_env.training.config import CompareConfig, load_config

    config = load_config(args.config, CompareConfig)
    _writable_folder(Path(args.out), "--out")
    if args.ppo_model is not None:
        config = CompareConfig.model_validate({**config.model_dump(), "ppo_model": str(args.ppo_model)})
    document = compare(config, args.out, progress=not args.json)
    if args.json:
        _emit(document)
    else:
        print(Path(args.out, "report.md").read_text())
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from maglev_env.bench import accuracy_budget, accuracy_table, run, table

    _writable_file(args.out, "--out")
    if args.scale:
        return _bench_scale(args)
    if args.accuracy:
        log = (lambda text: None) if args.json else (lambda text: print(text, file=sys.stderr, flush=True))
        document = accuracy_budget(log=log)
        if args.out is not None:
            write_text_atomic(args.out, to_json(document))
        print(to_json(document) if args.json else accuracy_table(document))
        return 0
    document = run(quick=args.quick, progress=True)
    if args.out is not None:
        write_text_atomic(args.out, to_json(document))
    print(to_json(document) if args.json else table(document))
    return 0


def _bench_scale(args: argparse.Namespace) -> int:
    """``maglev bench --scale``: map throughput local vs Ray, the per-task overhead and the chunk size."""
    from maglev_env.bench import scale_benchmark, scale_table
    from maglev_env.scale import BackendError

    log = (lambda text: None) if args.json else (lambda text: print(text, file=sys.stderr, flush=True))
    try:
        document = scale_benchmark(quick=args.quick, address=args.address, log=log)
    except BackendError as exc:
        raise CliError("--scale", str(exc)) from exc
    if args.out is not None:
        write_text_atomic(args.out, to_json(document))
    print(to_json(document) if args.json else scale_table(document))
    return 0


POLICY_HELP = f"{', '.join(BASELINE_NAMES)}, or PATH/model.zip (a trained PPO or SAC model)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="maglev", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"maglev_env {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("stability", help="eigen-analysis of one operating point")
    _add_operating_point(p)
    p.set_defaults(func=cmd_stability)

    p = sub.add_parser("simulate", help="nonlinear RK4 time history from a perturbation")
    _add_operating_point(p)
    p.add_argument("--perturb", default="slip=1,roll=0.5", help="initial offsets NAME=VALUE,... (mm, degrees)")
    p.add_argument("--t-end", type=_finite_float, default=5.0, help="duration, s (default 5, at least 2)")
    p.add_argument("--dt", type=_finite_float, default=1e-3, help="RK4 step, s (default 0.001)")
    p.add_argument("--plot", type=Path, default=None, help="write the time histories to this PNG")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("map", help="eigenvalues against a swept parameter (paper Figs. 2-3)")
    _add_operating_point(p)
    p.add_argument(
        "--sweep", required=True, action="append", help=sweep_help() + ". Repeat for a grid over several parameters"
    )
    p.add_argument("--out", type=Path, default=None, help="write the plot to this PNG")
    p.add_argument(
        "--policy",
        default=None,
        help=f"also the closed loop of this controller: {', '.join(BASELINE_NAMES)}, or PATH/model.zip (PPO or SAC)",
    )
    p.add_argument(
        "--design-at",
        default=None,
        help="lqr, passive-damping: design at NAME=VALUE,... (command-line units) and hold it; lqr's default: "
        "designed at every point; passive-damping's: at the operating point",
    )
    p.add_argument("--env", default=None, help="env id whose control period, substeps and lag the loop has")
    _add_scale(p, "point")
    p.set_defaults(func=cmd_map)

    p = sub.add_parser("reproduce", help="regenerate the paper's figures and the claims table")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--model", choices=(*MODELS, "all"), default="all", help="which vehicle's figures (default all)")
    p.add_argument("--quick", action="store_true", help="coarser sweeps (for smoke tests)")
    p.add_argument("--json", action="store_true", help="print the claims as JSON")
    p.add_argument("--strict", action="store_true", help="exit 1 if any required claim fails (known gaps included)")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("train", help="train PPO on a maglev env from a YAML config")
    p.add_argument("--config", type=Path, default=None, help="training config, e.g. configs/ppo/maglev5dof.yaml")
    p.add_argument("--total-timesteps", type=_positive_int, default=None, help="override total_timesteps")
    p.add_argument("--seed", type=_non_negative_int, default=None, help="override the seed")
    p.add_argument("--out", default="runs", help="parent folder of the run folder (default runs/)")
    p.add_argument("--resume", type=Path, default=None, help="continue runs/<run> from its last checkpoint")
    p.add_argument("--overwrite", action="store_true", help="start an existing run folder again")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("tune", help="Ray Tune over the PPO config (Optuna search, ASHA, seeds per trial)")
    p.add_argument("--config", type=Path, required=True, help="e.g. configs/tune/maglev5dof-smoke.yaml")
    p.add_argument("--out", default="runs/tune", help="parent folder of the tune's folder (default runs/tune/)")
    p.add_argument("--address", default=None, help="Ray cluster address (e.g. auto; default: a local Ray)")
    p.add_argument("--json", action="store_true", help="print best.json")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("evaluate", help="seeded episodes of one policy, with motion and control metrics")
    p.add_argument("--policy", required=True, help=POLICY_HELP)
    p.add_argument("--env", default="Maglev5DOF-v0", help="registered env id (default Maglev5DOF-v0)")
    p.add_argument("--episodes", type=_positive_int, default=20, help="number of episodes (default 20)")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="episode i uses seed + i (default 0)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("--video", default=None, help="also record the first episode to this .mp4 or .gif")
    _add_scale(p, "episode")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("robustness", help="Monte Carlo over randomised vehicles: failure rate and RMS, with intervals")
    p.add_argument("--policy", required=True, help=POLICY_HELP)
    p.add_argument("--env", default="Maglev5DOF-v0", help="registered env id (default Maglev5DOF-v0)")
    p.add_argument(
        "--randomize",
        action="append",
        required=True,
        help="NAME=LOW:HIGH drawn uniformly per vehicle, in the command line's units (mm for gaps, m/s); repeat",
    )
    p.add_argument("--samples", type=_int_at_least(2, "at least 2"), default=200, help="vehicles (default 200)")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="vehicle i uses seed + i (default 0)")
    p.add_argument("--out", default=None, help="write robustness.json and robustness.png into this folder")
    p.add_argument("--json", action="store_true", help="print the document as JSON")
    _add_scale(p, "sample")
    p.set_defaults(func=cmd_robustness)

    p = sub.add_parser("compare", help="passive vs passive-damping vs LQR vs PPO: report, JSON and plots")
    p.add_argument("--config", type=Path, required=True, help="e.g. configs/compare/maglev5dof.yaml")
    p.add_argument("--out", default="results/compare", help="output folder (default results/compare/)")
    p.add_argument("--ppo-model", type=Path, default=None, help="override the config's ppo_model")
    p.add_argument("--json", action="store_true", help="print results.json instead of the report")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("bench", help="steps/s, vector throughput, map speed, start-up, PPO share, beside Gymnasium's")
    p.add_argument("--quick", action="store_true", help="a smoke run in seconds (small N, few steps)")
    p.add_argument(
        "--accuracy",
        action="store_true",
        help="instead: the accuracy budget, each id's seeded episodes at 1-12 substeps against 100 (a few minutes)",
    )
    p.add_argument(
        "--scale",
        action="store_true",
        help="instead: map throughput here and on Ray at 10^5 points, Ray's per-task overhead, the chunk size",
    )
    p.add_argument("--address", default=None, help="--scale: a Ray cluster's address (default: a local Ray)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON instead of the table")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON document to this file")
    p.set_defaults(func=cmd_bench)
    return parser


OPTIONAL_MODULES = {
    "matplotlib": "plot",
    "tqdm": "plot",
    "PIL": "plot",
    "imageio": "plot",
    "yaml": "train",
    "pydantic": "train",
    "stable_baselines3": "train",
    "torch": "train",
    "ray": "ray",
    "optuna": "ray",
}
"""The optional dependencies, each with the extra that installs it (a command missing one exits 2 naming it)."""


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except CliError as exc:
        flag, message = exc.args
        # A message that already leads with its flag ("--h0 -5 mm is out of range ...") is not prefixed again.
        parser.error(message if message.startswith(f"{flag} ") else f"argument {flag}: {message}")
    except ValueError as exc:
        parser.error(str(exc))
    except ModuleNotFoundError as exc:
        extra = OPTIONAL_MODULES.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        parser.error(f'{args.command} needs {exc.name}, which is not installed: pip install -e ".[{extra}]"')
    return 2


if __name__ == "__main__":
    sys.exit(main())
