"""The ``maglev`` command line: stability, simulate, map, reproduce, train, evaluate, compare, bench.

Gaps are in millimetres and angles in degrees here (the paper's units); everything is converted to SI at
this boundary (:mod:`maglev_env.units`). Bad arguments exit with status 2 and a one-line message naming
the argument. Contracts (names of flags and JSON fields) are relied on by other tools: keep them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env import __version__
from maglev_env.io import to_json, write_text_atomic
from maglev_env.params import ParameterError, Vehicle3DOFParams
from maglev_env.state import display_unit, is_rotation
from maglev_env.units import DEG, MM

MODELS = ("3dof", "5dof")
"""Vehicle models on the command line."""
GAP_FLAGS = {
    "3dof": {"h0": 25.0, "g0": 12.7},
    "5dof": {"z0": 10.0, "y0": 10.0, "zc": 3.175},
}
"""Geometry flags of each model (mm) and their defaults (the paper's operating points)."""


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
    from maglev_env.params import Vehicle5DOFParams

    kind = Vehicle3DOFParams if args.model == "3dof" else Vehicle5DOFParams
    values: dict[str, Any] = {name: value * MM for name, value in _gaps_mm(args).items()}
    values.update(zeta=args.zeta, speed=args.speed, mass=args.mass)
    try:
        return kind(**values)
    except ParameterError as exc:
        raise CliError(_flag_for(exc.field, args), str(exc)) from exc


def _flag_for(field: str, args: argparse.Namespace) -> str:
    """The command-line flag of a parameter (``--model`` for geometry fixed by the model)."""
    flags = {"speed": "--speed", "zeta": "--zeta", "mass": "--mass", **{k: f"--{k}" for k in GAP_FLAGS[args.model]}}
    return flags.get(field, "--model")


def _default_preset(model: str) -> str:
    from maglev_env.physics.vehicle_3dof import DEFAULT_PRESET_3DOF
    from maglev_env.physics.vehicle_5dof import DEFAULT_PRESET_5DOF

    return DEFAULT_PRESET_3DOF if model == "3dof" else DEFAULT_PRESET_5DOF


def _vehicle(args: argparse.Namespace, params: Any):
    from maglev_env.diagnostics.sweeps import builder_for

    try:
        return builder_for(params)(params, args.preset or _default_preset(args.model))
    except ParameterError as exc:
        raise CliError(_flag_for(exc.field, args), str(exc)) from exc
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
    return {
        "model": args.model,
        "preset": vehicle.force_model.name,
        "operating_point": {
            **{f"{k}_mm": v for k, v in _gaps_mm(args).items()},
            "zeta": args.zeta,
            "speed_m_s": args.speed,
        },
        "mass_kg": float(vehicle.mass[0, 0]),
        "version": __version__,
    }


def _context_line(args: argparse.Namespace, vehicle: Any) -> str:
    gaps = "  ".join(f"{k} = {v:g} mm" for k, v in _gaps_mm(args).items())
    return (
        f"{args.model}  {gaps}  zeta = {args.zeta:g}  v = {args.speed:g} m/s  preset = {vehicle.force_model.name}  "
        f"mass = {vehicle.mass[0, 0]:.4g} kg"
    )


def parse_perturbation(text: str, dof_names: Sequence[str]) -> dict[str, float]:
    """``"slip=1,roll=0.5"`` (mm, degrees) -> SI displacements by coordinate name."""
    out: dict[str, float] = {}
    if not text.strip():
        return out
    for item in text.split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in dof_names:
            raise CliError("--perturb", f"expected NAME=VALUE items with NAME in {list(dof_names)}, got {item!r}")
        try:
            number = float(value)
        except ValueError as exc:
            raise CliError("--perturb", f"{name}: expected a number, got {value!r}") from exc
        if not np.isfinite(number):
            raise CliError("--perturb", f"{name}: expected a finite number, got {value!r}")
        out[name] = number * (DEG if is_rotation(name) else MM)
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    from maglev_env.analysis.plots import plot_time_histories
    from maglev_env.analysis.response import dof_responses, overall_trend
    from maglev_env.diagnostics.equilibrium import find_equilibrium
    from maglev_env.diagnostics.stability import analyse
    from maglev_env.physics.integrators import simulate

    if not (args.t_end > 0):
        raise CliError("--t-end", f"must be a positive time in seconds, got {args.t_end!r}")
    if not (0 < args.dt <= args.t_end):
        raise CliError("--dt", f"must be in (0, t_end], got {args.dt!r}")
    vehicle = _vehicle(args, _params(args))
    perturbation = parse_perturbation(args.perturb, vehicle.dof_names)
    x_eq = find_equilibrium(vehicle)
    x0 = x_eq.copy()
    for name, value in perturbation.items():
        x0[0, vehicle.dof_names.index(name)] += value
    if np.any(vehicle.gap_events(x0) > 0):
        raise CliError("--perturb", f"{args.perturb!r} already closes a gap or leaves the force map at t = 0")
    try:
        trajectory = simulate(vehicle, x0, args.t_end, args.dt, progress=not args.json and sys.stderr.isatty())
    except ValueError as exc:
        message = str(exc)
        raise CliError(
            "--dt" if ("dt" in message.split(" ", 1)[0] or "divide" in message) else "--t-end", message
        ) from exc
    t, q = trajectory.t, trajectory.x[:, 0, : vehicle.nq] - x_eq[0, : vehicle.nq]
    event_time = float(trajectory.event_time[0])
    responses = dict(
        zip(vehicle.dof_names, dof_responses(t, q, vehicle.dof_scales[0], event_time=event_time), strict=True)
    )
    moving = [r.trend for r in responses.values() if max(r.peak_first_second, r.peak_last_second) > 1e-12]
    report = analyse(vehicle)[0]
    document = {
        "dofs": {dof: r.to_dict(dof) for dof, r in responses.items()},
        "trend": overall_trend(moving),
        "classification": report.classification,
        "spectral_abscissa": report.spectral_abscissa,
        "event": trajectory.event_names()[0],
        "event_time_s": None if np.isnan(trajectory.event_time[0]) else float(trajectory.event_time[0]),
        "perturb": args.perturb,
        "t_end_s": args.t_end,
        "dt_s": args.dt,
    }
    document.update(_context(args, vehicle))
    if args.plot:
        gaps = ", ".join(f"{k} = {v:g} mm" for k, v in _gaps_mm(args).items())
        title = f"{args.model}: {gaps}, zeta = {args.zeta:g}"
        plot_time_histories(t, [(args.perturb or "equilibrium", q)], vehicle.dof_names, args.plot, title)
        document["plot"] = str(args.plot)
    if args.json:
        _emit(document)
    else:
        print(_context_line(args, vehicle))
        print(f"perturbation: {args.perturb or 'none'}   t_end = {args.t_end:g} s   trend: {document['trend']}")
        print(f"{'dof':<6} {'peak 0-1 s':>12} {'peak last 1 s':>14} {'growth 1/s':>11}  trend")
        for dof, r in responses.items():
            d = r.to_dict(dof)
            _, unit = display_unit(dof)
            print(
                f"{dof:<6} {d['peak_first_second']:>9.4g} {unit:<3}{d['peak_last_second']:>11.4g} {unit:<3}"
                f"{d['growth_rate']:>+10.4f}  {d['trend']}"
            )
        if document["event"] != "none":
            print(f"run stopped at t = {document['event_time_s']:.3f} s: {document['event']}")
        print(f"linear: {report.classification}, spectral abscissa {report.spectral_abscissa:+.4f} 1/s")
    return 0


SWEEP_UNITS = {name: MM for name in ("h0", "g0", "z0", "y0", "zc", "leg_length", "sheet_thickness")}


def parse_sweep(text: str) -> tuple[str, np.ndarray]:
    """``"h0=5:40:0.5"`` -> ("h0", SI values); gaps in mm, speed ("v" or "speed") in m/s."""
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
    return name, (start + step * np.arange(count)) * SWEEP_UNITS.get(name, 1.0)


def cmd_map(args: argparse.Namespace) -> int:
    from maglev_env.analysis.plots import axis_label, plot_stability_map
    from maglev_env.diagnostics.sweeps import stability_map

    name, values = parse_sweep(args.sweep)
    base = _params(args)
    try:
        smap = stability_map(base, name, values, args.preset or _default_preset(args.model))
    except ValueError as exc:
        raise CliError("--sweep", str(exc)) from exc
    scale, _ = axis_label(name)
    document = {
        "model": args.model,
        "sweep": name,
        "values": (smap.values / scale).tolist(),
        "unit": "mm" if scale == MM else ("m/s" if name == "speed" else "-"),
        "classification": [str(c) for c in smap.classification],
        "spectral_abscissa": smap.spectral_abscissa.tolist(),
        "eigenvalues": smap.to_dict()["eigenvalues"],
        "version": __version__,
    }
    if args.out:
        plot_stability_map(smap, args.out, f"{args.model}: eigenvalues vs {name}")
        document["plot"] = str(args.out)
    if args.json:
        _emit(document)
    else:
        kinds = smap.classification
        print(
            f"{len(values)} operating points; " + ", ".join(f"{k}: {int((kinds == k).sum())}" for k in np.unique(kinds))
        )
        for kind in ("flutter", "divergence"):
            mask = kinds == kind
            if mask.any():
                v = smap.values[mask] / scale
                print(f"{kind}: {name} from {v.min():g} to {v.max():g}")
        if args.out:
            print(f"wrote {args.out}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from maglev_env.analysis.reproduce import reproduce

    vehicles = ("3dof", "5dof") if args.model == "all" else (args.model,)
    summary = reproduce(Path(args.out), vehicles=vehicles, quick=args.quick, progress=not args.json)
    if args.json:
        _emit(summary)
    failed = [c["id"] for c in summary["claims"] if c["required"] and not c["pass"]]
    return 1 if failed and args.strict else 0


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
    from maglev_env.training.ppo import load_run_config, train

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
    run_dir = train(
        config,
        args.out,
        resume=args.resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
        command=["maglev", *sys.argv[1:]],
    )
    print(f"run folder: {run_dir}  (model: {run_dir / 'model.zip'})")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from maglev_env.evaluation.rollout import evaluate

    evaluation = evaluate(args.policy, args.env, args.episodes, args.seed, progress=not args.json)
    summary = evaluation.summary()
    if args.json:
        _emit(summary)
        return 0
    last = args.seed + args.episodes - 1
    print(f"{summary['policy']} on {args.env}: {summary['episodes']} episodes (seeds {args.seed}..{last})")
    print(
        f"mean return {summary['mean_return']:.4g}   failure rate {summary['failure_rate']:.3g}   "
        f"control energy {summary['control_energy']:.4g} s   settling {summary['settling_time_s']} s"
    )
    for dof, rms in summary["rms"].items():
        print(f"  {dof:<6} rms {rms:9.4g} {summary['units'][dof]:<3}  peak {summary['peak'][dof]:9.4g}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from maglev_env.evaluation.compare import compare
    from maglev_env.training.config import CompareConfig, load_config

    config = load_config(args.config, CompareConfig)
    if args.ppo_model is not None:
        config = CompareConfig.model_validate({**config.model_dump(), "ppo_model": str(args.ppo_model)})
    document = compare(config, args.out, progress=not args.json)
    if args.json:
        _emit(document)
    else:
        print(Path(args.out, "report.md").read_text())
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from maglev_env.bench import run, table

    document = run(quick=args.quick, progress=True)
    if args.out is not None:
        write_text_atomic(args.out, to_json(document))
    print(to_json(document) if args.json else table(document))
    return 0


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
    p.add_argument("--t-end", type=_finite_float, default=5.0, help="duration, s (default 5)")
    p.add_argument("--dt", type=_finite_float, default=1e-3, help="RK4 step, s (default 0.001)")
    p.add_argument("--plot", type=Path, default=None, help="write the time histories to this PNG")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("map", help="eigenvalues against a swept parameter (paper Figs. 2-3)")
    _add_operating_point(p)
    p.add_argument("--sweep", required=True, help="NAME=START:STOP:STEP, e.g. h0=5:40:0.5 (gaps in mm)")
    p.add_argument("--out", type=Path, default=None, help="write the plot to this PNG")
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

    p = sub.add_parser("evaluate", help="seeded episodes of one policy, with motion and control metrics")
    p.add_argument("--policy", required=True, help="zero, passive-damping, lqr, or PATH/model.zip")
    p.add_argument("--env", default="Maglev5DOF-v0", help="registered env id (default Maglev5DOF-v0)")
    p.add_argument("--episodes", type=_positive_int, default=20, help="number of episodes (default 20)")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="episode i uses seed + i (default 0)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("compare", help="passive vs passive-damping vs LQR vs PPO: report, JSON and plots")
    p.add_argument("--config", type=Path, required=True, help="e.g. configs/compare/maglev5dof.yaml")
    p.add_argument("--out", default="results/compare", help="output folder (default results/compare/)")
    p.add_argument("--ppo-model", type=Path, default=None, help="override the config's ppo_model")
    p.add_argument("--json", action="store_true", help="print results.json instead of the report")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("bench", help="steps/s, vector throughput, map speed, start-up, PPO share, beside Gymnasium's")
    p.add_argument("--quick", action="store_true", help="a smoke run in seconds (small N, few steps)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON instead of the table")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON document to this file")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except CliError as exc:
        flag, message = exc.args
        parser.error(f"argument {flag}: {message}")
    except ValueError as exc:
        parser.error(str(exc))
    return 2


if __name__ == "__main__":
    sys.exit(main())
