"""Seeded episodes in chunks, local or on Ray: ``maglev evaluate --backend`` and ``maglev robustness``.

Episode ``i`` is reset with seed ``seed + i`` whichever chunk runs it (a chunk of episodes ``[a, b)`` is an
evaluation of ``b - a`` episodes from seed ``seed + a``) and every sub-environment steps alone, so the merged
records are those of one evaluation of all the episodes.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env import ENV_IDS
from maglev_env.evaluation.rollout import Evaluation, PolicyHandle, check_episodes, evaluate, load_model, resolve_policy
from maglev_env.scale.backend import Scale, job_key, model_fingerprint
from maglev_env.vehicles import vehicle_spec

EPISODE_CHUNK = 64
"""Episodes per chunk on a backend: one vector env of this many sub-environments per task."""


def evaluate_chunked(
    policy: str | PolicyHandle,
    env_id: str,
    episodes: int = 20,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    *,
    scale: Scale | None = None,
    progress: bool = False,
) -> Evaluation:
    """:func:`~maglev_env.evaluation.rollout.evaluate` with the episodes cut into chunks on ``scale``'s backend
    (``None``: one evaluation in this process). The policy is resolved here once (a damper designed, a model
    checked); a trained model is loaded again by each worker from its path."""
    check_episodes(episodes, seed)
    handle = policy if isinstance(policy, PolicyHandle) else resolve_policy(policy, env_id, env_kwargs)
    if scale is None:
        return evaluate(handle, env_id, episodes, seed, progress=progress)
    small, weights = portable(handle)
    key = episodes_key("evaluate", small, weights, env_id, episodes, seed)
    parts = scale.run(
        _episode_chunk,
        (small, env_id, int(seed)),
        int(episodes),
        default_chunk=EPISODE_CHUNK,
        key=key,
        description={"job": "evaluate", "policy": handle.name, "env": env_id, "episodes": episodes, "seed": seed},
        what=f"evaluate {handle.name}",
        count=lambda part: part.episodes,
    )
    return merge(parts, seed)


def env_model_fingerprint(env_id: str, env_kwargs: dict[str, Any]) -> str | None:
    """The content fingerprint of the force model the env ``env_id`` built with ``env_kwargs`` steps with: its
    ``preset`` (a name or path, read as it is now), or its vehicle's default preset, as the env resolves it."""
    merged = {**ENV_IDS.get(env_id, {}), **env_kwargs}
    spec = vehicle_spec(merged.get("vehicle", "3dof"))  # (the env's default vehicle)
    return model_fingerprint(merged.get("preset") or None, spec.default_preset)


def episodes_key(job: str, handle: PolicyHandle, weights: str, env_id: str, *parts: Any) -> str | None:
    """The :func:`~maglev_env.scale.backend.job_key` of episodes of a :func:`portable` ``handle`` on ``env_id``:
    the policy, its env kwargs with the content of their force model, its design and weights, and ``parts``."""
    model = env_model_fingerprint(env_id, handle.env_kwargs)
    if model is None:
        return None
    return job_key(job, handle.name, handle.env_kwargs, model, handle.design, weights, env_id, *parts)


def _model_digest(handle: PolicyHandle) -> str:
    """The SHA-256 of a trained policy's ``model.zip`` (``""`` for a baseline): a job key over the weights."""
    path = handle.design.get("path") if handle.model is not None else None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else ""


def portable(handle: PolicyHandle) -> tuple[PolicyHandle, str]:
    """A handle that pickles small (a trained model travels as its path) and the digest of its weights."""
    return dataclasses.replace(handle, model=None), _model_digest(handle)


def episodes_of(handle: PolicyHandle, env_id: str, seed: int, bounds: tuple[int, int]) -> Evaluation:
    """Episodes ``bounds = [a, b)`` of an evaluation from ``seed`` (a :func:`portable` handle's model loaded)."""
    if handle.model is None and "path" in handle.design:
        handle = dataclasses.replace(handle, model=load_model(handle.design["path"]))
    start, stop = bounds
    return evaluate(handle, env_id, stop - start, seed + start)


def _episode_chunk(shared: tuple, bounds: tuple[int, int]) -> Evaluation:
    return episodes_of(*shared, bounds)


def merge(parts: list[Evaluation], seed: int) -> Evaluation:
    """The evaluations of consecutive chunks of episodes as one (from ``seed``): every per-episode record (an
    array or list with one entry per episode) joined, the rest (policy, design, dt) the first chunk's."""
    first = parts[0]
    joined: dict[str, Any] = {}
    for field in dataclasses.fields(Evaluation):
        values = [getattr(p, field.name) for p in parts]
        if all(isinstance(v, np.ndarray) and v.shape[:1] == (p.episodes,) for v, p in zip(values, parts, strict=True)):
            joined[field.name] = np.concatenate(values)
        elif all(isinstance(v, list) and len(v) == p.episodes for v, p in zip(values, parts, strict=True)):
            joined[field.name] = [item for v in values for item in v]
    return dataclasses.replace(first, seed=int(seed), **joined)
