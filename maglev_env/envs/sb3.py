"""Let stable-baselines3 train on the native vector env (SB3 accepts only its own ``VecEnv``).

``SB3VecEnv(gymnasium.make_vec("Maglev5DOF-v0", num_envs=16))`` behaves as SB3's ``DummyVecEnv`` over 16
single envs: same-step autoreset, ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``,
seeds from :meth:`seed` used at the next reset. Requires the ``train`` extra.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from maglev_env.envs.vector import MaglevVectorEnv
from maglev_env.params import is_integer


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

    # The sub-environments of the native vector env are rows of one batch: they share its attributes and
    # methods. Reading them (get_attr, env_is_wrapped) serves any indices; setting an attribute or calling a
    # method acts on every row at once, so those take only all the envs (and call the method once).

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute ``attr_name`` (shared by its sub-envs) once per index, as ``DummyVecEnv``."""
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` of the vector env, which is every sub-env's: ``indices`` must be all the envs (or
        none, which sets nothing, as ``DummyVecEnv``)."""
        if self._all_envs(indices, f"set_attr({attr_name!r})"):
            setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call the vector env's method once (it acts on every sub-env) and return its result once per env (the
        same object); ``indices`` must be all the envs (or none: no call, ``[]``, as ``DummyVecEnv``)."""
        method = getattr(self.venv, method_name)
        count = self._all_envs(indices, f"env_method({method_name!r})")
        return [method(*method_args, **method_kwargs)] * count if count else []

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """False once per index: the sub-envs are rows of the native vector env, never wrapped."""
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> list[int]:
        """``indices`` as SB3's ``VecEnv`` reads them (None: every env; an int; an iterable of ints), each in
        ``-num_envs..num_envs - 1`` (a negative one counts from the end, as a list index); else
        :class:`IndicesError`."""
        n = self.num_envs
        if indices is None:
            return list(range(n))
        items = [indices] if is_integer(indices) else None
        if items is None and not isinstance(indices, (str, bytes)):
            try:
                items = list(indices)
            except TypeError:
                items = None
        if items is None or not all(is_integer(i) for i in items):
            raise IndicesError(f"indices must be None, an int or a sequence of ints (env numbers), got {indices!r}")
        outside = [int(i) for i in items if not -n <= i < n]
        if outside:
            raise IndicesError(f"indices {outside} are out of range for {n} envs; valid: 0..{n - 1} (or -{n}..-1)")
        return [int(i) % n for i in items]

    def _all_envs(self, indices: VecEnvIndices, call: str) -> int:
        """How many envs ``indices`` name, if it names each env once or none; else a ``ValueError``."""
        chosen = self._get_indices(indices)
        if chosen and sorted(chosen) != list(range(self.num_envs)):
            raise ValueError(
                f"{call} with indices {indices!r}: the native vector env's sub-environments share its attributes "
                f"and methods, so it acts on all {self.num_envs} envs at once; pass indices=None (every env)"
            )
        return len(chosen)


class IndicesError(IndexError, ValueError):
    """Bad ``indices`` for :class:`SB3VecEnv`: an ``IndexError`` as ``DummyVecEnv`` raises for one out of
    range, and a ``ValueError`` as every bad argument here."""
