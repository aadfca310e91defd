"""``maglev tune``: Ray Tune over the PPO configuration of ``maglev train`` (Optuna search, ASHA stopping).

An experiment lives in ``<out>/<name>/``::

    tune_config.yaml     the resolved tune configuration
    trials/<trial>/seed-<s>/   one normal ``maglev train`` run folder per trial and seed
    ray/                 Ray Tune's experiment state (what a resume restores)
    best.yaml            the best trial's training configuration: ``maglev train --config best.yaml`` takes it
    best.json            its searched values, its metric, every trial's, the seeds, versions

A trial trains one run per seed in ``rounds`` rounds of ``train.total_timesteps / rounds`` timesteps (each
round resumes the run from its checkpoint), evaluates every run's policy on the same seeded episodes after
each round and reports the seeds' mean; ASHA stops the trials that trail at a round. Run again, the same
command restores the experiment: finished trials are kept, unfinished ones continue (their runs resume).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

import maglev_env
from maglev_env.configs import (
    BEST_SUFFIX,
    TUNE_METRICS,
    SearchDimension,
    TrainConfig,
    TuneConfig,
    dump_config,
    require_run_name,
    set_dotted,
)
from maglev_env.evaluation.rollout import evaluate
from maglev_env.io import git_revision, to_json, write_text_atomic
from maglev_env.training.ppo import train

STATE = "ray"
"""Ray Tune's experiment folder inside the tune's folder."""


def _space(search: dict[str, SearchDimension]) -> dict[str, Any]:
    """The searched keys as Ray Tune distributions (Optuna samples them)."""
    from ray import tune

    space = {}
    for key, d in search.items():
        if d.kind == "choice":
            space[key] = tune.choice(d.values)
        elif d.kind == "int":
            space[key] = tune.randint(int(d.low), int(d.high) + 1)  # type: ignore[arg-type]
        elif d.kind == "loguniform":
            space[key] = tune.loguniform(d.low, d.high)
        else:
            space[key] = tune.uniform(d.low, d.high)
    return space


def trial_config(base: TrainConfig, values: dict[str, Any]) -> TrainConfig:
    """``base`` with the searched ``values`` (dotted keys) set."""
    document = base.model_dump(mode="json")
    for key, value in values.items():
        document = set_dotted(document, key, value.item() if isinstance(value, np.generic) else value)
    return TrainConfig.model_validate(document)


def round_timesteps(total: int, rounds: int, round_: int) -> int:
    """Timesteps a run has trained after round ``round_`` of ``rounds`` (the last: ``total``)."""
    return math.ceil(total * round_ / rounds)


def _trial(values: dict[str, Any], *, tune_config: dict[str, Any], root: str) -> None:
    """One trial: every seed's run trained round by round, evaluated after each, the mean reported."""
    from ray import tune

    config = TuneConfig.model_validate(tune_config)
    trained = trial_config(config.train, values)
    folder = Path(root) / "trials" / tune.get_context().get_trial_id()
    for round_ in range(1, config.rounds + 1):
        steps = round_timesteps(trained.total_timesteps, config.rounds, round_)
        returns, failures = [], []
        for seed in config.seeds:
            run_config = trained.model_copy(update={"seed": seed, "name": f"seed-{seed}", "total_timesteps": steps})
            run = folder / run_config.name
            resume = run if (run / "config.yaml").is_file() else None
            train(run_config, folder, resume=resume, progress=False, command=["maglev", "tune", config.name])
            summary = evaluate(
                str(run / "model.zip"), trained.env.id, config.eval_episodes, config.eval_seed, trained.env.kwargs
            ).summary()
            returns.append(summary["mean_return"])
            failures.append(summary["failure_rate"])
        tune.report(
            {
                "mean_return": float(np.mean(returns)),
                "failure_rate": float(np.mean(failures)),
                "round": round_,
                "timesteps": steps,
            }
        )


def tune_ppo(
    config: TuneConfig, out: str | Path = "runs/tune", *, address: str | None = None, verbose: int = 1
) -> dict[str, Any]:
    """Run (or resume) the tune ``config`` into ``<out>/<name>``; returns ``best.json``'s content."""
    require_run_name("name", config.name)  # (a folder under out: checked even for a config made in code)
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    from maglev_env.scale.backend import ensure_ray

    root = (Path(out) / config.name).resolve()
    saved = root / "tune_config.yaml"
    if saved.is_file() and saved.read_text() != dump_config(config):
        raise ValueError(
            f"{root} holds a tune of another configuration ({saved}); give another name or --out, or remove it"
        )
    write_text_atomic(saved, dump_config(config))
    ensure_ray(address)
    metric, mode = config.metric, TUNE_METRICS[config.metric]
    trainable = tune.with_resources(
        tune.with_parameters(_trial, tune_config=config.model_dump(mode="json"), root=str(root)), {"cpu": 1}
    )
    state = root / STATE
    if tune.Tuner.can_restore(str(state)):
        tuner = tune.Tuner.restore(str(state), trainable, resume_unfinished=True, resume_errored=True)
    else:
        shutil.rmtree(state, ignore_errors=True)  # (a start that stopped before Tune saved its state)
        search = OptunaSearch(metric=metric, mode=mode, seed=config.search_seed)
        scheduler = ASHAScheduler(
            time_attr="round",
            max_t=config.rounds,
            grace_period=min(config.asha.grace_period, config.rounds),
            reduction_factor=config.asha.reduction_factor,
        )
        tuner = tune.Tuner(
            trainable,
            param_space=_space(config.search),
            tune_config=tune.TuneConfig(
                metric=metric,
                mode=mode,
                search_alg=ConcurrencyLimiter(search, max_concurrent=config.max_concurrent),
                scheduler=scheduler,
                num_samples=config.trials,
            ),
            run_config=tune.RunConfig(name=STATE, storage_path=str(root), verbose=verbose),
        )
    results = tuner.fit()
    return _write_best(config, root, results, metric, mode)


def _write_best(config: TuneConfig, root: Path, results: Any, metric: str, mode: str) -> dict[str, Any]:
    """``best.yaml`` (a training config) and ``best.json`` from the finished trials."""
    finished = [r for r in results if r.metrics and metric in r.metrics]
    if not finished:
        errors = "; ".join(str(r.error) for r in results if r.error)
        raise RuntimeError(f"no trial of {config.name} reported {metric}: {errors or 'none finished'}")
    # Of the trials that trained longest (ASHA stopped the others earlier), the best at their last round.
    longest = max(r.metrics.get("round", 0) for r in finished)
    ranked = sorted(
        (r for r in finished if r.metrics.get("round", 0) == longest),
        key=lambda r: r.metrics[metric] * (-1.0 if mode == "max" else 1.0),
    )
    best = ranked[0]
    values = {key: best.config[key] for key in config.search}
    trained = trial_config(config.train, values).model_copy(
        update={"name": f"{config.name}{BEST_SUFFIX}", "seed": config.seeds[0]}
    )
    write_text_atomic(root / "best.yaml", dump_config(trained))
    trials = [
        {
            "trial": r.metrics.get("trial_id"),
            "runs": str(root / "trials" / str(r.metrics.get("trial_id"))),
            "values": {key: r.config[key] for key in config.search},
            metric: r.metrics.get(metric),
            "rounds": r.metrics.get("round"),
            "timesteps": r.metrics.get("timesteps"),
        }
        for r in finished
    ]
    document = {
        "name": config.name,
        "metric": metric,
        "mode": mode,
        "best": {
            "trial": best.metrics.get("trial_id"),
            "values": values,
            metric: best.metrics[metric],
            "rounds": best.metrics.get("round"),
        },
        "best_config": str(root / "best.yaml"),
        "seeds": config.seeds,
        "trials": trials,
        "errored": sum(1 for r in results if r.error),
        "version": maglev_env.__version__,
        "git_revision": git_revision(),
    }
    write_text_atomic(root / "best.json", to_json(document))
    return document
