"""PPO on the native vector env (stable-baselines3 through :class:`~maglev_env.envs.sb3.SB3VecEnv`).

A run lives in one folder, ``<out>/<name>/``::

    config.yaml        the resolved configuration (every default written out)
    meta.json          seed, package / library versions, git revision, command, timings
    checkpoints/       model_<timesteps>.zip every ``checkpoint_every`` steps, latest.json points at the newest
    tensorboard/       SB3's TensorBoard logs (rollout/ep_rew_mean, train/*, time/fps)
    model.zip          the final policy (for ``maglev evaluate --policy``)

Every file is written to a temporary name and renamed into place, so an interrupted run never leaves a
half-written checkpoint. ``resume`` reloads the newest checkpoint (policy, optimiser, timestep counter) and
trains on to ``total_timesteps``; the environments start fresh episodes, seeded with the run's seed plus the
timestep count, so a resumed run is reproducible but not bit-identical to an uninterrupted one. Checkpoints
are taken at rollout boundaries (right after a policy update). ``--overwrite`` clears the old run's model,
checkpoints and logs, but only once the new configuration has been checked.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import maglev_env
from maglev_env.io import git_revision, to_json, write_text_atomic
from maglev_env.training.config import ConfigError, TrainConfig, dump_config, load_config

CHECKPOINTS = "checkpoints"
LATEST = "latest.json"


def versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {
        "maglev_env": maglev_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": sys.version.split()[0],
    }


def save_model_atomic(model: Any, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


def make_training_env(config: TrainConfig, seed: int) -> Any:
    """SB3 ``VecEnv`` (with ``VecMonitor`` for episode statistics) over the native vector env."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecMonitor

    from maglev_env.envs.sb3 import SB3VecEnv

    venv = gym.make_vec(
        config.env.id,
        num_envs=config.num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
        **config.env.kwargs,
    )
    env = VecMonitor(SB3VecEnv(venv))
    env.seed(seed)
    return env


def build_model(config: TrainConfig, env: Any, run_dir: Path) -> Any:
    import torch
    from stable_baselines3 import PPO

    ppo = config.ppo
    if (ppo.n_steps * config.num_envs) % ppo.batch_size:
        raise ConfigError(
            f"ppo.batch_size ({ppo.batch_size}) must divide the rollout size ppo.n_steps * num_envs "
            f"({ppo.n_steps} * {config.num_envs} = {ppo.n_steps * config.num_envs})"
        )
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[ppo.policy.activation]
    return PPO(
        "MlpPolicy",
        env,
        **ppo.model_dump(exclude={"policy"}),
        policy_kwargs={
            "net_arch": list(ppo.policy.net_arch),
            "activation_fn": activation,
            "log_std_init": ppo.policy.log_std_init,
            "ortho_init": ppo.policy.ortho_init,
        },
        tensorboard_log=str(run_dir / "tensorboard") if config.tensorboard else None,
        seed=config.seed,
        device=config.device,
        verbose=0,
    )


def _checkpoint_callback(run_dir: Path, every: int) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class AtomicCheckpoint(BaseCallback):
        """Save ``model_<timesteps>.zip`` atomically once ``every`` timesteps have passed and point
        ``latest.json`` at it. Saved at the start of a rollout, right after a policy update, so the weights
        in a checkpoint are those trained on exactly its timesteps (mid-rollout, the counter runs ahead of
        the weights and a resume would lose that part of a rollout)."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = 0

        def _init_callback(self) -> None:
            self.next_at = (self.num_timesteps // every + 1) * every

        def _on_rollout_start(self) -> None:
            if self.num_timesteps >= self.next_at:
                save_checkpoint(self.model, run_dir)
                self.next_at = (self.num_timesteps // every + 1) * every

        def _on_step(self) -> bool:
            return True

    return AtomicCheckpoint()


def save_checkpoint(model: Any, run_dir: Path) -> Path:
    folder = run_dir / CHECKPOINTS
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"model_{model.num_timesteps}.zip"
    save_model_atomic(model, path)
    write_text_atomic(folder / LATEST, to_json({"timesteps": int(model.num_timesteps), "path": path.name}))
    return path


def latest_checkpoint(run_dir: Path) -> tuple[Path, int]:
    pointer = run_dir / CHECKPOINTS / LATEST
    if not pointer.is_file():
        raise ValueError(f"{run_dir} has no checkpoint to resume from ({pointer} is missing)")
    latest = json.loads(pointer.read_text())
    path = run_dir / CHECKPOINTS / latest["path"]
    if not path.is_file():
        raise ValueError(f"{pointer} points at {path.name}, which is missing")
    return path, int(latest["timesteps"])


def train(
    config: TrainConfig,
    out: str | Path = "runs",
    *,
    resume: str | Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
) -> Path:
    """Train (or resume) a run; returns its folder. See the module docstring for what is written.

    Everything that can be checked (the environment arguments, the batch size) is checked before the run
    folder is touched, so a bad configuration leaves nothing behind.
    """
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(config.torch_threads)
    if resume is not None:
        run_dir = Path(resume)
        checkpoint, done = latest_checkpoint(run_dir)
    else:
        run_dir = Path(out) / config.name
        if (run_dir / "config.yaml").exists() and not overwrite:
            raise ValueError(
                f"run folder {run_dir} already holds a run; pass --resume {run_dir} to continue it, --overwrite "
                "to start it again, or choose another name / --out"
            )
        checkpoint, done = None, 0
    # A fresh run is seeded with the run's seed, a resumed one with seed + timesteps done (envs and torch).
    seed = config.seed + done
    env = make_training_env(config, seed)
    try:
        if checkpoint is None:
            model = build_model(config, env, run_dir)
        else:
            model = PPO.load(checkpoint, env=env, device=config.device)
            model.set_random_seed(seed)
            if config.tensorboard:
                model.tensorboard_log = str(run_dir / "tensorboard")
    except BaseException:
        env.close()
        raise
    if checkpoint is None:
        for stale in ("checkpoints", "tensorboard"):
            shutil.rmtree(run_dir / stale, ignore_errors=True)
        for stale in ("model.zip", "meta.json", "config.yaml"):
            (run_dir / stale).unlink(missing_ok=True)
    write_text_atomic(run_dir / "config.yaml", dump_config(config))
    meta_path = run_dir / "meta.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    meta.update(
        {
            "seed": config.seed,
            "env": config.env.id,
            "versions": versions(),
            "git_revision": git_revision(),
            "command": command if command is not None else sys.argv,
        }
    )
    meta.setdefault("sessions", []).append(
        {"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "from_timesteps": done, "seed": seed}
    )
    write_text_atomic(meta_path, to_json(meta))

    remaining = config.total_timesteps - done
    started = time.perf_counter()
    if remaining > 0:
        model.learn(
            remaining,
            callback=_checkpoint_callback(run_dir, config.checkpoint_every),
            progress_bar=progress,
            reset_num_timesteps=checkpoint is None,
            tb_log_name="ppo",
        )
    wall = time.perf_counter() - started
    if model.num_timesteps != done or checkpoint is None:
        save_checkpoint(model, run_dir)
    save_model_atomic(model, run_dir / "model.zip")
    episodes = list(model.ep_info_buffer or [])
    meta["sessions"][-1].update(
        {
            "to_timesteps": int(model.num_timesteps),
            "wall_time_s": wall,
            "timesteps_per_s": (model.num_timesteps - done) / wall if wall > 0 else None,
            "recent_mean_episode_return": float(np.mean([e["r"] for e in episodes])) if episodes else None,
            "recent_mean_episode_length": float(np.mean([e["l"] for e in episodes])) if episodes else None,
        }
    )
    write_text_atomic(meta_path, to_json(meta))
    env.close()
    return run_dir


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The resolved configuration of an existing run."""
    return load_config(Path(run_dir) / "config.yaml", TrainConfig)
