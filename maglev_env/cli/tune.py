"""``maglev tune``: Ray Tune over the PPO config."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from maglev_env.cli.common import CliError, emit, writable_folder


def cmd_tune(args: argparse.Namespace) -> int:
    from maglev_env.configs import TuneConfig, load_config
    from maglev_env.scale import BackendError
    from maglev_env.scale.backend import ray_module

    config = load_config(args.config, TuneConfig)
    writable_folder(Path(args.out), "--out")
    try:
        ray_module()
        from maglev_env.training.tune import tune_ppo

        document = tune_ppo(config, args.out, address=args.address, verbose=0 if args.json else 1)
    except BackendError as exc:
        raise CliError("--address" if args.address else "--config", str(exc)) from exc
    if args.json:
        emit(document)
        return 0
    best = document["best"]
    values = ", ".join(f"{k} = {v}" for k, v in best["values"].items())
    print(
        f"{config.name}: {len(document['trials'])} trials finished; best {document['metric']} "
        f"{best[document['metric']]:.4g} after {best['rounds']} rounds ({values})"
    )
    print(f"best configuration: {document['best_config']}  (maglev train --config {document['best_config']})")
    return 0


def add_parser(sub: Any) -> None:
    """``maglev tune``'s arguments."""
    p = sub.add_parser("tune", help="Ray Tune over the PPO config (Optuna search, ASHA, seeds per trial)")
    p.add_argument("--config", type=Path, required=True, help="e.g. configs/tune/maglev5dof-smoke.yaml")
    p.add_argument("--out", default="runs/tune", help="parent folder of the tune's folder (default runs/tune/)")
    p.add_argument("--address", default=None, help="Ray cluster address (e.g. auto; default: a local Ray)")
    p.add_argument("--json", action="store_true", help="print best.json")
    p.set_defaults(func=cmd_tune)
