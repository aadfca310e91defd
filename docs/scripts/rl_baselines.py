"""Train PPO on every registered id (3 seeds), evaluate it beside LQR and write docs/baselines.md + .json.

Each run is `maglev train` with the demo's hyperparameters (32 envs, 300k steps, torch on one thread), two
runs at a time; each trained policy is evaluated on the seeded episodes of the id pages (seeds 10000-10019).
The `reward_threshold` rule is applied to the results and printed (the ids register it). Run from the
repository root (about 15 minutes on 2 cores):

    python docs/scripts/rl_baselines.py [--seeds 0 1 2] [--timesteps 300000] [--out runs/baselines]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import yaml

import maglev_env
from maglev_env.evaluation.rollout import evaluate
from maglev_env.io import to_json, write_text_atomic

ROOT = Path(__file__).resolve().parents[2]
EPISODES, SEED = 20, 10_000
THRESHOLD_FACTOR = 1.5
"""``reward_threshold`` = 1.5 x the better of LQR's mean return and the median PPO seed's (returns are negative
costs): a policy solves an id when its regulation cost is at most half again that of the better reference
controller measured here."""


def threshold(reference_return: float) -> float:
    """The rule on the reference return, rounded down to two significant figures (the bar is not raised by it)."""
    value = THRESHOLD_FACTOR * reference_return
    digits = 1 - int(np.floor(np.log10(abs(value))))
    return float(np.floor(value * 10**digits) / 10**digits)


def config_for(env_id: str, seed: int, timesteps: int) -> dict:
    demo = yaml.safe_load((ROOT / "configs" / "ppo" / "maglev5dof-demo.yaml").read_text())
    return {
        **demo,
        "name": f"{env_id}-seed{seed}",
        "env": {"id": env_id, "kwargs": {}},
        "seed": seed,
        "total_timesteps": timesteps,
        "tensorboard": False,
        "checkpoint_every": timesteps,
    }


def train(env_id: str, seed: int, timesteps: int, out: Path) -> dict:
    path = out / f"{env_id}-seed{seed}.yaml"
    write_text_atomic(path, yaml.safe_dump(config_for(env_id, seed, timesteps), sort_keys=False))
    started = time.perf_counter()
    command = [sys.executable, "-m", "maglev_env.cli", "train", "--config", str(path), "--out", str(out)]
    subprocess.run([*command, "--overwrite", "--no-progress"], check=True, capture_output=True, text=True)
    wall = time.perf_counter() - started
    model = out / f"{env_id}-seed{seed}" / "model.zip"
    summary = evaluate(str(model), env_id, episodes=EPISODES, seed=SEED).summary()
    print(f"{env_id} seed {seed}: {wall:.0f} s, return {summary['mean_return']:.4g}", file=sys.stderr, flush=True)
    return {
        "seed": seed,
        "wall_time_s": wall,
        "mean_return": summary["mean_return"],
        "failure_rate": summary["failure_rate"],
        "mean_episode_cost": summary["mean_episode_cost"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=300_000)
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "baselines")
    parser.add_argument("--render-only", action="store_true", help="rewrite the page from docs/baselines.json")
    args = parser.parse_args()
    if args.render_only:
        document = json.loads((ROOT / "docs" / "baselines.json").read_text())
        render(document, sorted({r["seed"] for entry in document["ids"].values() for r in entry["ppo"]}))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    ids = sorted(maglev_env.ENV_IDS)
    jobs = [(env_id, seed) for env_id in ids for seed in args.seeds]
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(lambda job: train(*job, args.timesteps, args.out), jobs))
    document: dict = {
        "version": maglev_env.__version__,
        "episodes": EPISODES,
        "seed": SEED,
        "timesteps": args.timesteps,
        "ids": {},
    }
    for env_id in ids:
        lqr = evaluate("lqr", env_id, episodes=EPISODES, seed=SEED).summary()
        rows = [r for (job_id, _), r in zip(jobs, runs, strict=True) if job_id == env_id]
        document["ids"][env_id] = {"lqr_mean_return": lqr["mean_return"], "ppo": rows}
    render(document, args.seeds)


def render(document: dict, seeds: list[int]) -> None:
    """Apply the threshold rule and write docs/baselines.md and docs/baselines.json."""
    document["threshold_rule"] = (
        f"{THRESHOLD_FACTOR} x the better of LQR's and the median PPO seed's mean return, two significant figures, "
        "rounded down"
    )
    timesteps = document["timesteps"]
    lines = [
        "# Baselines and reward thresholds",
        "",
        f"PPO (stable-baselines3, the demo's hyperparameters: 32 envs, {timesteps:,} steps, seeds "
        f"{', '.join(map(str, seeds))}) against LQR on every id; each policy evaluated on {EPISODES} seeded "
        f"episodes (seeds {SEED}-{SEED + EPISODES - 1}). Made by `docs/scripts/rl_baselines.py` on a 2-core "
        "machine (two runs at a time; wall times are per run).",
        "",
        f"**`reward_threshold`** (registered with each id) = {THRESHOLD_FACTOR} x the better of LQR's mean return "
        "and the median PPO seed's (returns are negative regulation costs, so a policy reaching it costs at most half "
        "again what the better reference controller costs), rounded down to two significant figures. LQR is "
        "designed with the env's own reward weights but leaves the actuator lag out, which on the 3-DOF ids costs it "
        "dearly; PPO learns with the lag in.",
        "",
        "| id | LQR return | reward_threshold | PPO return per seed | PPO failures per seed | PPO seeds solving | "
        "PPO wall time (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_id, entry in document["ids"].items():
        rows, lqr_return = entry["ppo"], entry["lqr_mean_return"]
        bar = threshold(max(lqr_return, float(np.median([r["mean_return"] for r in rows]))))
        entry["reward_threshold"] = bar
        lines.append(
            f"| `{env_id}` | {lqr_return:.4g} | {bar:.2g} | "
            + ", ".join(f"{r['mean_return']:.4g}" for r in rows)
            + " | "
            + ", ".join(f"{100 * r['failure_rate']:.3g} %" for r in rows)
            + f" | {sum(r['mean_return'] >= bar for r in rows)} of {len(rows)} | "
            + ", ".join(f"{r['wall_time_s']:.0f}" for r in rows)
            + " |"
        )
        print(f"{env_id}: reward_threshold {bar}", flush=True)
    lines += [
        "",
        "## With the RL Baselines3 Zoo",
        "",
        "`hyperparams/ppo.yml` holds the same PPO settings for every id, for rl_zoo3:",
        "",
        "```bash",
        "python -m rl_zoo3.train --algo ppo --env Maglev5DOF-v0 --gym-packages maglev_env "
        "--conf-file hyperparams/ppo.yml",
        "```",
        "",
        "Trained that way (seed 0, 300k steps in the zoo's own vector env of single envs; 2 min 41 s for "
        "Maglev5DOF-v0 here, beside another job) and evaluated on the same seeds, `Maglev5DOF-v0` returns -0.0712 "
        "(threshold -0.11) and `Maglev3DOF-v0` -0.205 (threshold -0.31), both without failures. The other ids were "
        "not run through the zoo; SAC hyperparameters are not given.",
        "",
    ]
    document["ids"] = {k: document["ids"][k] for k in sorted(document["ids"])}
    write_text_atomic(ROOT / "docs" / "baselines.json", to_json(document))
    write_text_atomic(ROOT / "docs" / "baselines.md", "\n".join(lines))
    print(json.dumps({k: v["reward_threshold"] for k, v in document["ids"].items()}))


if __name__ == "__main__":
    main()
