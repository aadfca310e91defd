"""``maglev compare``: every policy on every scenario: report, JSON and plots."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from maglev_env.cli.common import emit, writable_folder


def cmd_compare(args: argparse.Namespace) -> int:
    from maglev_env.configs import CompareConfig, load_config
    from maglev_env.evaluation.compare import compare

    config = load_config(args.config, CompareConfig)
    writable_folder(Path(args.out), "--out")
    if args.ppo_model is not None:
        config = CompareConfig.model_validate({**config.model_dump(), "ppo_model": str(args.ppo_model)})
    document = compare(config, args.out, progress=not args.json)
    if args.json:
        emit(document)
    else:
        print(Path(args.out, "report.md").read_text())
    return 0


def add_parser(sub: Any) -> None:
    """``maglev compare``'s arguments."""
    p = sub.add_parser("compare", help="passive vs passive-damping vs LQR vs PPO: report, JSON and plots")
    p.add_argument("--config", type=Path, required=True, help="e.g. configs/compare/maglev5dof.yaml")
    p.add_argument("--out", default="results/compare", help="output folder (default results/compare/)")
    p.add_argument("--ppo-model", type=Path, default=None, help="override the config's ppo_model")
    p.add_argument("--json", action="store_true", help="print results.json instead of the report")
    p.set_defaults(func=cmd_compare)
