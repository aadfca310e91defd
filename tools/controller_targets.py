"""Measure the controllers' targets (a benchmark script, not a test).

1. The demo's PPO (``runs/maglev5dof-demo``): no contact in >= 95 % of the evaluation episodes where the
   passive vehicle fails, with RMS motion within 1.5x of LQR's, on the nominal operating point.
2. The longer run (``runs/maglev5dof``, trained under randomisation and noise): RMS at least as good as LQR's
   on the nominal point, better under domain randomisation and sensor noise.

    python tools/controller_targets.py [--episodes 50] [--out results/targets]

Both runs must exist (``make demo``; ``maglev train --config configs/ppo/maglev5dof.yaml``). Writes
``targets.json`` and each comparison's report under ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from maglev_env.configs import CompareConfig, load_config
from maglev_env.evaluation.compare import compare

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--episodes", type=int, default=50)
parser.add_argument("--demo-model", default="runs/maglev5dof-demo/model.zip")
parser.add_argument("--long-model", default="runs/maglev5dof/model.zip")
parser.add_argument("--out", default="results/targets")
args = parser.parse_args()

base = load_config("configs/compare/maglev5dof.yaml", CompareConfig)
verdicts = {}
for label, model in (("demo", args.demo_model), ("long", args.long_model)):
    if not Path(model).is_file():
        print(f"{label}: {model} is missing; skipped")
        continue
    config = CompareConfig.model_validate({**base.model_dump(), "ppo_model": model, "episodes": args.episodes})
    document = compare(config, Path(args.out) / label)
    verdicts[label] = {name: block["targets"] for name, block in document["scenarios"].items()}

for label, scenarios in verdicts.items():
    for scenario, t in scenarios.items():
        print(
            f"{label:<5} {scenario:<17} PPO survives {t['ppo_survival_where_passive_fails']:.0%} of "
            f"{t['passive_failed_episodes']} passive failures; PPO/LQR RMS {t['ppo_over_lqr_rms']:.3f}"
        )
Path(args.out).mkdir(parents=True, exist_ok=True)
(Path(args.out) / "targets.json").write_text(json.dumps(verdicts, indent=2) + "\n")
