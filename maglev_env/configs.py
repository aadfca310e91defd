"""Typed YAML configurations for training and comparison.

YAML read by a bounded ``yaml.SafeLoader`` (nothing is eval'ed; file size, aliases, nesting and the document's
expanded size are limited: :func:`~maglev_env.safe_yaml.read_yaml`) then pydantic models with
``extra="forbid"``: an unknown or misspelt key, a wrong type or an out-of-range value is a
:class:`ConfigError` naming the key and the file.
Every name that becomes a file or folder name under ``--out`` (run, tune and scenario names) is checked by
:func:`check_run_name` before any path is built.
Environment keyword arguments (``env.kwargs``, ``scenarios.*.kwargs``) are checked by the environment
itself when it is built (``maglev train`` builds it before writing anything), whose validation names the bad
argument; the keys that the commands set themselves (:data:`RESERVED_ENV_KEYS`) are refused here.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from maglev_env import ENV_IDS
from maglev_env.control import POLICIES
from maglev_env.envs.core import RESERVED_ENV_KEYS
from maglev_env.safe_yaml import ConfigError, read_yaml


def _check_env_kwargs(value: dict[str, Any]) -> dict[str, Any]:
    reserved = sorted(RESERVED_ENV_KEYS & set(value))
    if reserved:
        raise ValueError(f"{reserved} cannot be environment arguments here (the commands set them)")
    return value


MAX_NAME_LENGTH = 100
"""Longest run, tune or scenario name (characters): it becomes part of a file name (at most 255 bytes)."""
NAME_RULE = f"1 to {MAX_NAME_LENGTH} letters, digits, '_', '.' or '-' (no path separators), not only dots"
"""What :func:`check_run_name` allows, for messages and docs."""
_NAME = re.compile(r"[A-Za-z0-9_.-]+")


def check_run_name(value: object) -> str:
    """``value`` if it can be one file or folder name under ``--out`` (:data:`NAME_RULE`), else ``ValueError``:
    a name with a separator or only dots would put the run's files outside ``--out``."""
    if not isinstance(value, str):
        raise ValueError(f"a name must be a string of {NAME_RULE}, got {value!r}")
    if "/" in value or "\\" in value or set(value) == {"."}:
        raise ValueError(f"{value!r} would leave the output folder (--out); allowed: {NAME_RULE}")
    if not (0 < len(value) <= MAX_NAME_LENGTH and _NAME.fullmatch(value)):
        raise ValueError(f"{value!r} cannot be a file or folder name under --out; allowed: {NAME_RULE}")
    return value


def require_run_name(key: str, value: object) -> str:
    """:func:`check_run_name` for a name of a configuration made in code (not validated): a
    :class:`ConfigError` naming ``key``, before any path is built from it."""
    try:
        return check_run_name(value)
    except ValueError as exc:
        raise ConfigError(f"{key}: {exc}") from None


RunName = Annotated[str, AfterValidator(check_run_name)]
"""A config string that names a file or folder under ``--out`` (checked by :func:`check_run_name`)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class EnvSpec(_Strict):
    """Which environment, and how it differs from the registered one."""

    id: str = "Maglev5DOF-v0"
    kwargs: dict[str, Any] = Field(default_factory=dict)
    """Constructor arguments on top of the registered ones (SI): e.g. ``observation_noise``, ``randomize``."""

    @field_validator("kwargs")
    @classmethod
    def _not_reserved(cls, value: dict[str, Any]) -> dict[str, Any]:
        return _check_env_kwargs(value)

    @field_validator("id")
    @classmethod
    def _registered(cls, value: str) -> str:
        if value not in ENV_IDS:
            raise ValueError(f"env id {value!r} is not one of {sorted(ENV_IDS)}")
        return value


class PolicySpec(_Strict):
    """The actor-critic network (SB3 ``MlpPolicy``)."""

    net_arch: list[int] = Field(default_factory=lambda: [64, 64])
    activation: Literal["tanh", "relu"] = "tanh"
    log_std_init: float = -1.0
    """Initial log standard deviation of the Gaussian actions (-1: about 0.37 of the actuator limit)."""
    ortho_init: bool = True


class PPOSpec(_Strict):
    """stable-baselines3 PPO hyperparameters (same names and meanings)."""

    learning_rate: float = Field(3e-4, gt=0)
    n_steps: int = Field(128, ge=1)
    """Rollout length per sub-environment: a rollout holds ``n_steps * num_envs`` transitions."""
    batch_size: int = Field(256, ge=2)
    n_epochs: int = Field(10, ge=1)
    gamma: float = Field(0.99, gt=0, le=1)
    gae_lambda: float = Field(0.95, ge=0, le=1)
    clip_range: float = Field(0.2, gt=0)
    ent_coef: float = Field(0.0, ge=0)
    vf_coef: float = Field(0.5, ge=0)
    max_grad_norm: float = Field(0.5, gt=0)
    target_kl: float | None = None
    normalize_advantage: bool = True
    policy: PolicySpec = Field(default_factory=PolicySpec)


class TrainConfig(_Strict):
    """``maglev train --config``: what to train, for how long, and what to keep."""

    name: RunName = "run"
    """Run folder name under ``--out`` (:data:`NAME_RULE`)."""

    env: EnvSpec = Field(default_factory=EnvSpec)
    num_envs: int = Field(16, ge=1, le=65536)
    total_timesteps: int = Field(200_000, ge=1)
    seed: int = Field(0, ge=0)
    ppo: PPOSpec = Field(default_factory=PPOSpec)
    checkpoint_every: int = Field(50_000, ge=1)
    """Save a checkpoint (model and counters) every this many timesteps."""
    torch_threads: int = Field(1, ge=1)
    """Torch intra-op threads: 1 is fastest for small MLPs on few cores."""
    tensorboard: bool = True
    device: Literal["cpu", "auto"] = "cpu"


class ScenarioSpec(_Strict):
    """One comparison condition: environment arguments on top of ``env`` (e.g. noise, randomisation)."""

    kwargs: dict[str, Any] = Field(default_factory=dict)
    description: str = ""

    @field_validator("kwargs")
    @classmethod
    def _not_reserved(cls, value: dict[str, Any]) -> dict[str, Any]:
        return _check_env_kwargs(value)


class CompareConfig(_Strict):
    """``maglev compare --config``: which controllers, on which seeded episodes, under which conditions."""

    env: EnvSpec = Field(default_factory=EnvSpec)
    episodes: int = Field(20, ge=1, le=10_000)
    seed: int = Field(10_000, ge=0)
    """Episode ``i`` is reset with seed ``seed + i`` for every controller."""
    policies: list[str] = Field(default_factory=lambda: ["zero", "passive-damping", "lqr", "ppo"])
    ppo_model: str | None = None
    """Path of a trained ``model.zip`` (relative paths from the working directory); needed if ``ppo`` is listed."""
    scenarios: dict[RunName, ScenarioSpec] = Field(default_factory=lambda: {"nominal": ScenarioSpec()}, min_length=1)
    """Conditions by name; a name is part of the plots' file names (:data:`NAME_RULE`; names that differ only in
    case are refused: on some file systems they are one file)."""
    history_episode: int = Field(0, ge=0)
    """Which episode's time histories to plot."""

    @field_validator("scenarios")
    @classmethod
    def _distinct_file_names(cls, value: dict[str, ScenarioSpec]) -> dict[str, ScenarioSpec]:
        folded: dict[str, str] = {}
        for name in value:
            if name.lower() in folded:
                raise ValueError(
                    f"{folded[name.lower()]!r} and {name!r} differ only in case (one file on some systems)"
                )
            folded[name.lower()] = name
        return value

    @field_validator("policies")
    @classmethod
    def _known_policies(cls, value: list[str]) -> list[str]:
        allowed = set(POLICIES)
        unknown = [p for p in value if p not in allowed]
        if unknown or not value:
            raise ValueError(f"policies must be a non-empty list from {sorted(allowed)}, got {value}")
        return value


class SearchDimension(_Strict):
    """One searched hyperparameter: ``uniform`` / ``loguniform`` over ``[low, high]``, ``int`` over the
    integers ``low..high``, or one of ``values`` (``choice``)."""

    kind: Literal["uniform", "loguniform", "int", "choice"]
    low: float | None = None
    high: float | None = None
    values: list[Any] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> SearchDimension:
        if self.kind == "choice":
            if not self.values or self.low is not None or self.high is not None:
                raise ValueError("a choice gives a non-empty 'values' list (and no low / high)")
            return self
        if self.low is None or self.high is None or self.values is not None or not self.low < self.high:
            raise ValueError(f"a {self.kind} range gives low < high (and no values)")
        if self.kind == "loguniform" and self.low <= 0:
            raise ValueError(f"a loguniform range needs low > 0, got {self.low}")
        if self.kind == "int" and (self.low != int(self.low) or self.high != int(self.high)):
            raise ValueError(f"an int range has integer bounds, got {self.low}, {self.high}")
        return self

    def extremes(self) -> list[Any]:
        """The values a trial can reach at the edges (each must make a valid training config)."""
        if self.kind == "choice":
            return list(self.values or [])
        low, high = float(self.low), float(self.high)  # type: ignore[arg-type]
        return [int(low), int(high)] if self.kind == "int" else [low, high]


class AshaSpec(_Strict):
    """ASHA early stopping (Ray Tune's ``ASHAScheduler``), in rounds of training."""

    grace_period: int = Field(1, ge=1)
    """Rounds every trial trains before it can be stopped."""
    reduction_factor: float = Field(2.0, gt=1)
    """Only the best 1 / reduction_factor of the trials at a rung go on to the next."""


BEST_SUFFIX = "-best"
"""A tune's best configuration trains as ``<name>-best``."""
TUNE_METRICS = {"mean_return": "max", "failure_rate": "min"}
"""What a tune optimises (of the seeded evaluation after each round, averaged over the seeds) and its sense."""


class TuneConfig(_Strict):
    """``maglev tune --config``: a Ray Tune search (Optuna) over the PPO config of ``maglev train``."""

    name: RunName = "tune"
    """Folder under ``--out`` (:data:`NAME_RULE`); the best configuration is trained as ``<name>-best``."""
    train: TrainConfig = Field(default_factory=TrainConfig)
    """The configuration every trial starts from (every key of ``maglev train --config``)."""
    search: dict[str, SearchDimension]
    """Searched keys of ``train``, dotted (``ppo.learning_rate``, ``ppo.policy.net_arch``)."""
    trials: int = Field(8, ge=1)
    seeds: list[int] = Field(default_factory=lambda: [0, 1], min_length=1)
    """Every trial trains one run per seed and is judged by their mean."""
    rounds: int = Field(3, ge=1)
    """Training is cut into this many rounds of ``train.total_timesteps / rounds``; after each, the runs are
    evaluated and the trial reports (ASHA's time unit)."""
    eval_episodes: int = Field(8, ge=1)
    eval_seed: int = Field(10_000, ge=0)
    metric: Literal["mean_return", "failure_rate"] = "mean_return"
    asha: AshaSpec = Field(default_factory=AshaSpec)
    max_concurrent: int = Field(2, ge=1)
    """Trials at once (each takes one CPU)."""
    search_seed: int = Field(0, ge=0)
    """Seed of Optuna's sampler."""

    @field_validator("name")
    @classmethod
    def _room_for_best(cls, value: str) -> str:
        if len(value) + len(BEST_SUFFIX) > MAX_NAME_LENGTH:
            raise ValueError(
                f"{value!r} is too long: at most {MAX_NAME_LENGTH - len(BEST_SUFFIX)} characters, as the best "
                f"configuration is trained as '<name>{BEST_SUFFIX}'"
            )
        return value

    @field_validator("seeds")
    @classmethod
    def _distinct(cls, value: list[int]) -> list[int]:
        if len(set(value)) != len(value) or min(value) < 0:
            raise ValueError(f"seeds must be distinct non-negative integers, got {value}")
        return value

    @model_validator(mode="after")
    def _searchable(self) -> TuneConfig:
        base = self.train.model_dump()
        for key, dimension in self.search.items():
            if key in ("seed", "name"):
                raise ValueError(f"search: {key!r} is set by the tune itself (seeds, the trial's folder)")
            for value in dimension.extremes():
                try:
                    TrainConfig.model_validate(set_dotted(base, key, value))
                except (KeyError, TypeError) as exc:
                    raise ValueError(f"search: {key!r} is not a key of the training config") from exc
                except ValidationError as exc:
                    raise ValueError(f"search: {key!r} = {value!r} is not a valid training setting: {exc}") from None
        return self


def set_dotted(document: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A copy of ``document`` with ``key`` (dotted: ``ppo.policy.net_arch``) set; ``KeyError`` if it is not one."""
    head, _, rest = key.partition(".")
    if head not in document:
        raise KeyError(key)
    out = dict(document)
    if rest:
        if not isinstance(document[head], dict):
            raise KeyError(key)
        out[head] = set_dotted(document[head], rest, value)
    else:
        out[head] = value
    return out


def _format_errors(error: ValidationError) -> str:
    lines = []
    for item in error.errors():
        loc = item["loc"]
        if loc[-1:] == ("[key]",):  # (a bad name as a mapping key: the mapping's key, the name in the message)
            loc = loc[:-2]
        key = ".".join(str(part) for part in loc) or "(top level)"
        if item["type"] == "extra_forbidden":
            lines.append(f"  {key}: unknown key")
        else:
            lines.append(f"  {key}: {item['msg']}")
    return "\n".join(lines)


def missing_keys(data: dict[str, Any], model: type[_Strict], prefix: str = "") -> list[str]:
    """The keys of ``model`` (dotted, through its nested sections) that ``data`` does not give."""
    missing = []
    for name, info in model.model_fields.items():
        section = info.annotation
        if name not in data:
            missing.append(prefix + name)
        elif isinstance(section, type) and issubclass(section, _Strict) and isinstance(data[name], dict):
            missing += missing_keys(data[name], section, f"{prefix}{name}.")
    return missing


def load_config(path: str | Path, model: type[_Strict], *, complete: bool = False) -> Any:
    """Read ``path`` (YAML) into ``model``; :class:`ConfigError` naming every bad key. ``complete``: every key
    must be written out (a resolved configuration, as :func:`dump_config` writes it); no defaults fill in."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {str(path)!r} does not exist")
    data = read_yaml(path)
    if data is None:
        if complete:
            raise ConfigError(f"{path}: empty; it must hold the resolved {model.__name__} (every key written out)")
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of keys, got {type(data).__name__}")
    try:
        config = model.model_validate(data)
    except ValidationError as exc:
        allowed = ", ".join(model.model_fields)
        raise ConfigError(
            f"{path}: invalid {model.__name__}:\n{_format_errors(exc)}\n(top-level keys: {allowed})"
        ) from None
    missing = missing_keys(data, model) if complete else []
    if missing:
        raise ConfigError(f"{path}: lacks the keys {missing}; it must hold every key of the resolved {model.__name__}")
    return config


def dump_config(config: _Strict) -> str:
    """The resolved configuration as YAML (every default written out)."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)
