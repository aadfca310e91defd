"""``maglev robustness``: Monte Carlo over randomised vehicles."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from maglev_env.cli.common import (
    POLICY_HELP,
    CliError,
    add_scale_flags,
    emit,
    int_at_least,
    non_negative_int,
    parameter_message,
    scale_of,
    writable_folder,
)
from maglev_env.io import to_json, write_text_atomic
from maglev_env.params import ParameterError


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
    out = None if args.out is None else writable_folder(Path(args.out), "--out")
    scale = scale_of(args)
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
        emit(document)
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


def add_parser(sub: Any) -> None:
    """``maglev robustness``'s arguments."""
    p = sub.add_parser("robustness", help="Monte Carlo over randomised vehicles: failure rate and RMS, with intervals")
    p.add_argument("--policy", required=True, help=POLICY_HELP)
    p.add_argument("--env", default="Maglev5DOF-v0", help="registered env id (default Maglev5DOF-v0)")
    p.add_argument(
        "--randomize",
        action="append",
        required=True,
        help="NAME=LOW:HIGH drawn uniformly per vehicle, in the command line's units (mm for gaps, m/s); repeat",
    )
    p.add_argument("--samples", type=int_at_least(2, "at least 2"), default=200, help="vehicles (default 200)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="vehicle i uses seed + i (default 0)")
    p.add_argument("--out", default=None, help="write robustness.json and robustness.png into this folder")
    p.add_argument("--json", action="store_true", help="print the document as JSON")
    add_scale_flags(p, "sample")
    p.set_defaults(func=cmd_robustness)
