"""``maglev stability``: the eigen-analysis of one operating point."""

from __future__ import annotations

import argparse
from typing import Any

from maglev_env.cli.common import add_operating_point, context_line, context_of, emit, params_of, vehicle_of


def cmd_stability(args: argparse.Namespace) -> int:
    from maglev_env.diagnostics.stability import analyse

    vehicle = vehicle_of(args, params_of(args))
    report = analyse(vehicle)[0]
    if args.json:
        document = report.to_dict()
        document.update(context_of(args, vehicle))
        emit(document)
    else:
        print(context_line(args, vehicle))
        print(report.table())
    return 0


def add_parser(sub: Any) -> None:
    """``maglev stability``'s arguments."""
    p = sub.add_parser("stability", help="eigen-analysis of one operating point")
    add_operating_point(p)
    p.set_defaults(func=cmd_stability)
