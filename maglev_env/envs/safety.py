"""The constraint cost in Safety-Gymnasium's step signature: ``(obs, reward, cost, terminated, truncated, info)``.

Every maglev env already returns the cost in ``info["cost"]`` (:data:`~maglev_env.envs.task.COST_TERMS`);
these wrappers move it into the tuple, as safe-RL libraries written for Safety-Gymnasium expect::

    env = SafetyStep(gymnasium.make("Maglev5DOF-v0"))
    obs, info = env.reset(seed=0)
    obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorWrapper

from maglev_env.envs.maglev import MaglevEnv
from maglev_env.envs.vector import MaglevVectorEnv


def _cost_env(env: Any) -> None:
    """``ValueError`` unless ``env`` wraps a maglev environment (which puts the cost in ``info``)."""
    if not isinstance(env.unwrapped, (MaglevEnv, MaglevVectorEnv)):
        raise ValueError(
            "the safety step wraps a maglev environment (its info carries the cost), "
            f"got {type(env.unwrapped).__name__}"
        )


class SafetyStep(gym.Wrapper):
    """A maglev env whose ``step`` returns ``(obs, reward, cost, terminated, truncated, info)``."""

    def __init__(self, env: gym.Env) -> None:
        _cost_env(env)
        super().__init__(env)

    def step(self, action: Any) -> tuple[Any, float, float, bool, bool, dict[str, Any]]:  # type: ignore[override]
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, float(info["cost"]), terminated, truncated, info


class SafetyVectorStep(VectorWrapper):
    """A maglev vector env whose ``step`` returns ``(obs, rewards, costs, terminated, truncated, infos)``; a row
    that was reset in this step (``NEXT_STEP`` autoreset) costs 0, as it earns 0 reward. A row whose episode
    ended in this step under ``SAME_STEP`` autoreset costs its last step (from ``infos["final_info"]``: its
    ``infos`` are already the reset's), as its reward is the last step's."""

    def __init__(self, env: Any) -> None:
        _cost_env(env)
        super().__init__(env)

    def step(self, actions: Any) -> tuple[Any, Any, np.ndarray, Any, Any, dict[str, Any]]:  # type: ignore[override]
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        costs = np.where(infos["_cost"], infos["cost"], 0.0)
        if "final_info" in infos:
            final = infos["final_info"]
            costs = np.where(infos["_final_info"] & final["_cost"], final["cost"], costs)
        return obs, rewards, costs, terminated, truncated, infos
