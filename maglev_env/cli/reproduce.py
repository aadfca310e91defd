"""``maglev reproduce``: the paper's figures and the claims table."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from maglev_env.cli.common import MODELS, CliError, emit, writable_folder


def cmd_reproduce(args: argparse.Namespace) -> int:
    from maglev_env.analysis.reproduce import reproduce

    vehicles = ("3dof", "5dof") if args.model == "all" else (args.model,)
    out = writable_folder(Path(args.out), "--out")
    try:
        summary = reproduce(out, vehicles=vehicles, quick=args.quick, progress=not args.json)
    except OSError as exc:
        raise CliError("--out", f"cannot write into {str(out)!r}: {exc.strerror or exc}") from exc
    if args.json:
        emit(summary)
    failed = [c["id"] for c in summary["claims"] if c["required"] and not c["pass"]]
    return 1 if failed and args.strict else 0


def add_parser(sub: Any) -> None:
    """``maglev reproduce``'s arguments."""
    p = sub.add_parser("reproduce", help="regenerate the paper's figures and the claims table")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--model", choices=(*MODELS, "all"), default="all", help="which vehicle's figures (default all)")
    p.add_argument("--quick", action="store_true", help="coarser sweeps (for smoke tests)")
    p.add_argument("--json", action="store_true", help="print the claims as JSON")
    p.add_argument("--strict", action="store_true", help="exit 1 if any required claim fails (known gaps included)")
    p.set_defaults(func=cmd_reproduce)
