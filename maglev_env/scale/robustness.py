"""Monte Carlo robustness of a controller over randomised vehicles: ``maglev robustness``.

Sample ``i`` is one episode of the environment with its domain randomisation on (``randomize``: each
parameter drawn uniformly per episode from the episode's seed ``seed + i``, the env's own draw), so a sample
is one vehicle under one initial perturbation. Reported: the failure rate with its Wilson score interval
(scipy's ``binomtest``), the per-episode RMS motion of the surviving vehicles with bootstrap intervals of
its mean (scipy's ``bootstrap``, resampled from the seed), the drawn parameters of every sample, and a
histogram. Chunks of samples run on the scale backend (local or Ray); each returns per-sample figures only.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import maglev_env
from maglev_env.evaluation.rollout import PolicyHandle, make_vector_env, resolve_policy
from maglev_env.io import git_revision
from maglev_env.scale.backend import Scale
from maglev_env.scale.episodes import EPISODE_CHUNK, episodes_key, episodes_of, portable
from maglev_env.state import display_unit

CONFIDENCE = 0.95
"""Level of the reported intervals."""
BOOTSTRAP_RESAMPLES = 2000


def robustness(
    policy: str | PolicyHandle,
    env_id: str,
    randomize: dict[str, tuple[float, float]],
    samples: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    *,
    scale: Scale | None = None,
) -> dict[str, Any]:
    """Run ``samples`` randomised episodes of ``policy`` (``randomize``: ``{parameter: (low, high)}``, SI) and
    return the document ``maglev robustness --json`` prints (see the module docstring)."""
    if not randomize:
        raise ValueError("robustness needs at least one randomised parameter (randomize={name: (low, high)})")
    if not isinstance(samples, (int, np.integer)) or samples < 2:
        raise ValueError(f"samples must be an integer of at least 2, got {samples!r}")
    kwargs = {**(env_kwargs or {}), "randomize": {k: tuple(map(float, v)) for k, v in randomize.items()}}
    handle = policy if isinstance(policy, PolicyHandle) else resolve_policy(policy, env_id, kwargs)
    small, weights = portable(handle)
    shared = (small, env_id, int(seed))
    if scale is None:
        scale = Scale(chunk_size=samples)
    key = episodes_key("robustness", small, weights, env_id, samples, seed)
    description = {"job": "robustness", "policy": handle.name, "env": env_id, "samples": samples, "seed": seed}
    parts = scale.run(
        _sample_chunk,
        shared,
        int(samples),
        default_chunk=EPISODE_CHUNK,
        key=key,
        description=description,
        what=f"robustness {handle.name}",
        count=lambda part: len(part["failure"]),
    )
    per = {name: np.concatenate([p[name] for p in parts]) for name in parts[0] if name != "dofs"}
    return _document(handle, env_id, kwargs, int(samples), int(seed), per, parts[0]["dofs"])


def _sample_chunk(shared: tuple, bounds: tuple[int, int]) -> dict[str, Any]:
    """Per-sample figures of samples ``bounds``: failure, scaled RMS, RMS per coordinate, drawn parameters."""
    handle, env_id, seed = shared
    evaluation = episodes_of(handle, env_id, seed, bounds)
    env = make_vector_env(env_id, bounds[1] - bounds[0], handle.env_kwargs)
    _, info = env.reset(seed=seed + bounds[0])  # (the draws of those episodes: the same seeds)
    env.close()
    drawn = {k.removeprefix("param/"): np.asarray(v, dtype=float) for k, v in info.items() if k.startswith("param/")}
    scaled_rms = np.sqrt(np.nanmean(evaluation.scaled**2, axis=(1, 2)))
    rms = np.sqrt(np.nanmean(evaluation.displacement**2, axis=1))  # (E, nq) SI
    units = np.array([display_unit(d)[0] for d in evaluation.dof_names])
    return {
        "failure": np.array([f or "" for f in evaluation.failures], dtype=object),
        "scaled_rms": scaled_rms,
        "rms": rms / units,
        "length_s": evaluation.lengths * evaluation.control_dt,
        **{f"param/{k}": v for k, v in drawn.items()},
        "dofs": evaluation.dof_names,
    }


def wilson_interval(failures: int, samples: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of a failure rate (scipy's ``binomtest``)."""
    from scipy.stats import binomtest

    interval = binomtest(failures, samples).proportion_ci(confidence_level=confidence, method="wilson")
    return float(interval.low), float(interval.high)


def mean_interval(values: np.ndarray, seed: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """A bootstrap (BCa) interval of the mean of ``values`` (``nan`` with fewer than two values or no spread)."""
    from scipy.stats import bootstrap

    values = np.asarray(values, dtype=float)
    if values.size < 2 or np.ptp(values) == 0.0:
        return (math.nan, math.nan)
    result = bootstrap(
        (values,),
        np.mean,
        confidence_level=confidence,
        n_resamples=BOOTSTRAP_RESAMPLES,
        rng=np.random.default_rng(seed),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def _document(
    handle: PolicyHandle,
    env_id: str,
    kwargs: dict[str, Any],
    samples: int,
    seed: int,
    per: dict[str, np.ndarray],
    dofs: tuple[str, ...],
) -> dict[str, Any]:
    failed = per["failure"] != ""
    survived = ~failed
    reasons: dict[str, int] = {}
    for reason in per["failure"][failed]:
        reasons[str(reason)] = reasons.get(str(reason), 0) + 1
    low, high = wilson_interval(int(failed.sum()), samples)
    rms = {}
    for k, dof in enumerate(dofs):
        values = per["rms"][survived, k]
        mean = float(values.mean()) if values.size else None
        rms[dof] = {"mean": mean, "ci": list(mean_interval(values, seed)), "unit": display_unit(dof)[1]}
    scaled = per["scaled_rms"][survived]
    return {
        "policy": handle.name,
        "env": env_id,
        "samples": samples,
        "seed": seed,
        "randomize": kwargs["randomize"],
        "env_kwargs": handle.env_kwargs,
        "design": handle.design,
        "confidence": CONFIDENCE,
        "failure_rate": float(failed.mean()),
        "failure_rate_ci": [low, high],
        "failures": reasons,
        "survivors": int(survived.sum()),
        "scaled_rms": {
            "mean": float(scaled.mean()) if scaled.size else None,
            "ci": list(mean_interval(scaled, seed)),
            "unit": "observation units (1 = the gap closed)",
        },
        "rms": rms,
        "per_sample": {
            "failure": [str(f) or None for f in per["failure"]],
            "scaled_rms": per["scaled_rms"].tolist(),
            "length_s": per["length_s"].tolist(),
            "parameters": {k.removeprefix("param/"): v.tolist() for k, v in per.items() if k.startswith("param/")},
        },
        "version": maglev_env.__version__,
        "git_revision": git_revision(),
    }


def plot_robustness(document: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """Histogram of the per-sample scaled RMS motion (survivors), the failures counted beside it."""
    from maglev_env.analysis.plots import _pyplot, save_atomic

    plt = _pyplot()
    per = document["per_sample"]
    values = np.array(per["scaled_rms"], dtype=float)
    failed = np.array([f is not None for f in per["failure"]])
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    if (~failed).any():
        ax.hist(values[~failed], bins=min(40, max(5, int(np.sqrt((~failed).sum())))), color="C0", alpha=0.8)
        mean = document["scaled_rms"]["mean"]
        ax.axvline(mean, color="k", lw=1.2, label=f"mean {mean:.3g}")
        low, high = document["scaled_rms"]["ci"]
        if math.isfinite(low if low is not None else math.nan):
            ax.axvspan(low, high, color="k", alpha=0.15, label=f"{document['confidence']:.0%} interval of the mean")
    low, high = document["failure_rate_ci"]
    ax.set_title(
        (f"{title}\n" if title else "")
        + f"{document['policy']} on {document['env']}, {document['samples']} randomised vehicles: failures "
        f"{document['failure_rate']:.1%} ({document['confidence']:.0%} interval {low:.1%} - {high:.1%})",
        fontsize=9,
    )
    ax.set_xlabel("RMS scaled displacement of a surviving episode (observation units; 1 = the gap closed)")
    ax.set_ylabel("samples")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = save_atomic(fig, path)
    plt.close(fig)
    return out
