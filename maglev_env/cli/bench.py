"""``maglev bench``: speed, throughput and the accuracy budget."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from maglev_env.cli.common import CliError, writable_file
from maglev_env.io import to_json, write_text_atomic


def cmd_bench(args: argparse.Namespace) -> int:
    from maglev_env.bench import accuracy_budget, accuracy_table, run, table

    writable_file(args.out, "--out")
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


def add_parser(sub: Any) -> None:
    """``maglev bench``'s arguments."""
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
