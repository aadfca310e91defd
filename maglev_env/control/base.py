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
        env = getattr(env, "unwrapped", env)
        self.action_shape = getattr(env, "single_action_space", env.action_space).shape
        self.observation_size = getattr(env, "single_observation_space", env.observation_space).shape[-1]

    def linearization(self, row: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``(pi(0), J)``: zero."""
        return np.zeros(self.action_shape), np.zeros((*self.action_shape, self.observation_size))

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        observation = np.asarray(observation)
        batch = observation.shape[:-1]
        return np.zeros((*batch, *self.action_shape), dtype=np.float32), state
