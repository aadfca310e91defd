"""One interface for every policy: stable-baselines3's ``predict``."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """``predict(observation, state, episode_start, deterministic) -> (action, state)`` as in SB3."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]: ...


class ZeroController:
    """No active force: the passive vehicle at its damping ratio."""

    def __init__(self, env: Any) -> None:
        self.action_shape = env.unwrapped.action_space.shape if hasattr(env, "unwrapped") else env.action_space.shape

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        observation = np.asarray(observation)
        batch = observation.shape[:-1]
        return np.zeros((*batch, *self.action_shape), dtype=np.float32), state
