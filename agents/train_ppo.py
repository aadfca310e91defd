"""Train PPO on a maglev env and look at what it learned, top to bottom (the library pieces behind
``maglev train`` / ``maglev evaluate``, without the run-folder bookkeeping).

    python agents/train_ppo.py [configs/ppo/maglev5dof-demo.yaml] [--total-timesteps N]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import torch

from maglev_env.configs import TrainConfig, load_config
from maglev_env.control.closed_loop import closed_loop
from maglev_env.evaluation.rollout import PolicyHandle, evaluate, resolve_policy
from maglev_env.training.ppo import build_model, make_training_env

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("config", nargs="?", default="configs/ppo/maglev5dof-demo.yaml")
parser.add_argument("--total-timesteps", type=int, default=None)
parser.add_argument("--save", default="/tmp/maglev_ppo.zip")
args = parser.parse_args()

# 1. The typed config: an unknown key or a bad value stops here with a message naming it.
config = load_config(args.config, TrainConfig)
steps = args.total_timesteps or config.total_timesteps
torch.set_num_threads(config.torch_threads)

# 2. The native vector env (all sub-envs in one batched physics call) behind SB3's VecEnv interface.
env = make_training_env(config, config.seed)

# 3. PPO with the config's hyperparameters; learn with a progress bar.
model = build_model(config, env, run_dir=Path("/tmp/maglev_ppo"))
model.learn(steps, progress_bar=True)
model.save(args.save)

# 4. Evaluate on fixed seeds, side by side with LQR, in the same loop.
for name, handle in [
    ("lqr", resolve_policy("lqr", config.env.id, config.env.kwargs)),
    ("ppo", PolicyHandle("ppo", dict(config.env.kwargs), model=model)),
]:
    summary = evaluate(handle, config.env.id, episodes=20, seed=10_000).summary()
    print(name, json.dumps({k: summary[k] for k in ("mean_return", "failure_rate", "rms", "settling_time_s")}))

# 5. Is the learned controller locally stable, and how robust? Linearise the sampled closed loop.
single = gym.make(config.env.id)
loop = closed_loop(single.unwrapped.task, model).to_dict()
print(
    "closed loop:",
    {k: loop[k] for k in ("stable", "open_loop_spectral_abscissa", "closed_loop_spectral_abscissa", "gain_margin")},
)
