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
        if not isinstance(venv, MaglevVectorEnv):
            raise ValueError(
                f"SB3VecEnv wraps an unwrapped MaglevVectorEnv (use SB3's VecEnv wrappers on top), got "
                f"{type(venv).__name__}"
            )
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
        options = [o for o in self._options if o]
        if options and any(o != options[0] for o in self._options):
            raise ValueError("SB3VecEnv takes one options dict for all sub-environments (set_options(dict))")
        obs, info = self.venv.reset(seed=seeds, options=options[0] if options else None)
        self.reset_infos = self._unbatch(info, np.ones(self.num_envs, dtype=bool))
        self._reset_seeds()
        self._reset_options()
        return obs

    def _unbatch(self, info: dict[str, Any], rows: np.ndarray) -> list[dict[str, Any]]:
        """Per-env dicts of a vector info (keys present where their ``_key`` mask is set), with the single
        env's value types, as ``DummyVecEnv`` gives them: Python floats and strings (``tolist``) for one value
        per env, a numpy array of its row for more (the magnets' equilibrium gaps)."""
        keys = [k for k in info if not k.startswith("_") and k not in ("final_obs", "final_info")]
        arrays = [np.asarray(info[k]) for k in keys]
        columns = [list(a.copy()) if a.ndim > 1 else a.tolist() for a in arrays]
        masks = np.array([info.get(f"_{k}", rows) for k in keys], dtype=bool).reshape(len(keys), self.num_envs)
        if keys and masks.all():  # (the usual step: every key for every env)
            return [dict(zip(keys, values, strict=True)) for values in zip(*columns, strict=True)]
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for key, values, mask in zip(keys, columns, masks, strict=True):
            for i in np.flatnonzero(mask):
                out[i][key] = values[i]
        return out

    def step_async(self, actions: np.ndarray) -> None:
        """``actions``: one action per env, as ``DummyVecEnv`` takes them (it hands ``actions[i]`` to env i):
        a ``(num_envs, nu)`` array or a list of ``num_envs`` actions; any other shape is a ``ValueError``."""
        expected = self.venv.action_space.shape
        try:
            array = np.asarray(actions)
        except ValueError as error:  # (a ragged list)
            raise ValueError(
                f"actions must be an array of shape {expected} (one action of {expected[1]} per env) or a list of "
                f"{expected[0]} such actions; got a ragged sequence ({error})"
            ) from error
        if array.shape != expected:
            raise ValueError(
                f"actions have shape {array.shape}; expected {expected} (one action of {expected[1]} per env, "
                f"for {expected[0]} envs): SB3VecEnv does not reshape them"
            )
        self._actions = array

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        # SB3's convention: the info of a finished env is its last step's, the reset's goes to reset_infos.
        infos = self._unbatch(info, np.ones(self.num_envs, dtype=bool))
        if done.any():
            final = self._unbatch(info["final_info"], done)
            for i in np.flatnonzero(done):
                self.reset_infos[i] = infos[i]
                infos[i] = final[i]
                infos[i]["terminal_observation"] = info["final_obs"][i]
        for env_info, cut in zip(infos, (truncated & ~terminated).tolist(), strict=True):
            env_info["TimeLimit.truncated"] = cut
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
