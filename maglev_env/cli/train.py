"""``maglev train``: PPO from a YAML config, with checkpoints and resume."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from maglev_env.cli.common import CliError, non_negative_int, positive_int


def cmd_train(args: argparse.Namespace) -> int:
    from maglev_env.configs import TrainConfig, load_config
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


def add_parser(sub: Any) -> None:
    """``maglev train``'s arguments."""
    p = sub.add_parser("train", help="train PPO on a maglev env from a YAML config")
    p.add_argument("--config", type=Path, default=None, help="training config, e.g. configs/ppo/maglev5dof.yaml")
    p.add_argument("--total-timesteps", type=positive_int, default=None, help="override total_timesteps")
    p.add_argument("--seed", type=non_negative_int, default=None, help="override the seed")
    p.add_argument("--out", default="runs", help="parent folder of the run folder (default runs/)")
    p.add_argument("--resume", type=Path, default=None, help="continue runs/<run> from its last checkpoint")
    p.add_argument("--overwrite", action="store_true", help="start an existing run folder again")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)
