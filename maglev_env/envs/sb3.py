"""Let stable-baselines3 train on the native vector env (SB3 accepts only its own ``VecEnv``).

``SB3VecEnv(gymnasium.make_vec("Maglev5DOF-v0", num_envs=16))`` behaves as SB3's ``DummyVecEnv`` over 16
single envs: same-step autoreset, ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``,
seeds from :meth:`seed` used at the next reset. Requires the ``train`` extra.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

from maglev_env.envs.vector import MaglevVectorEnv


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over a :class:`MaglevVectorEnv` in ``SAME_STEP`` autoreset mode."""

    def __init__(self, venv: MaglevVectorEnv) -> None:
        venv = getattr(venv, "unwrapped", venv)
        if not isinstance(venv, MaglevVectorEnv):
            raise ValueError(f"SB3VecEnv wraps a MaglevVectorEnv, got {type(venv).__name__}")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnv needs autoreset_mode=SAME_STEP (SB3 resets in the step), got {venv.autoreset_mode}; "
                "make it with gymnasium.make_vec(..., autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.venv.action_space.shape)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            item = {key: value[i] for key, value in info.items() if not key.startswith("_") and key != "final_obs"}
            item["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            if done[i]:
                item["terminal_observation"] = info["final_obs"][i]
            infos.append(item)
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices
