"""Typed YAML configurations for training and comparison.

YAML read by a bounded ``yaml.SafeLoader`` (nothing is eval'ed; file size, aliases, nesting and the document's
expanded size are limited: :func:`read_yaml`) then pydantic models with ``extra="forbid"``: an unknown or
misspelt key, a wrong type or an out-of-range value is a :class:`ConfigError` naming the key and the file.
Every name that becomes a file or folder name under ``--out`` (run, tune and scenario names) is checked by
:func:`check_run_name` before any path is built.
Environment keyword arguments (``env.kwargs``, ``scenarios.*.kwargs``) are checked by the environment
itself when it is built (``maglev train`` builds it before writing anything), whose validation names the bad
argument; the keys that the commands set themselves (:data:`RESERVED_ENV_KEYS`) are refused here.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal, NoReturn

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from maglev_env.envs.core import RESERVED_ENV_KEYS


def _check_env_kwargs(value: dict[str, Any]) -> dict[str, Any]:
    reserved = sorted(RESERVED_ENV_KEYS & set(value))
    if reserved:
        raise ValueError(f"{reserved} cannot be environment arguments here (the commands set them)")
    return value


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message names the file and the key."""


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
        from maglev_env import ENV_IDS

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
        from maglev_env.baselines import POLICIES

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


MAX_CONFIG_BYTES = 256 * 1024
"""Largest configuration file read (bytes); the shipped ones are about 2 kB."""
MAX_YAML_ALIASES = 100
"""Most YAML aliases (``*name``) in a configuration; the shipped ones use none."""
MAX_YAML_VALUES = 10_000
"""Most values (scalars, lists and mappings) a configuration may hold with every alias expanded: a small file
of nested aliases (a "billion laughs") would otherwise expand to gigabytes when it is validated."""
SCALAR_CHARS = 64
"""A long string counts as one value per this many characters toward :data:`MAX_YAML_VALUES` (so aliases of
a long string are bounded too)."""
MAX_YAML_DEPTH = 50
"""Deepest nesting of lists and mappings in a configuration."""


class _YAMLTooLarge(yaml.MarkedYAMLError):
    """A YAML document beyond the limits of :class:`_BoundedLoader` (with the line it was found at)."""


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses, while it composes the document (before any value is built), more than
    :data:`MAX_YAML_ALIASES` aliases, nesting deeper than :data:`MAX_YAML_DEPTH`, an alias inside what it
    refers to, a key given twice in one mapping, and more than :data:`MAX_YAML_VALUES` values with the aliases
    expanded."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._expanded: dict[int, int] = {}  # id(node): its value count with every alias expanded
        self._aliases = 0
        self._depth = 0

    def _refuse(self, problem: str, mark: Any = None) -> NoReturn:
        raise _YAMLTooLarge(problem=problem, problem_mark=mark or self.peek_event().start_mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        alias = self.check_event(yaml.AliasEvent)
        if alias:
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                self._refuse(f"more than {MAX_YAML_ALIASES} aliases (*name); write the values out")
        elif self._depth >= MAX_YAML_DEPTH:
            self._refuse(f"lists or mappings nested more than {MAX_YAML_DEPTH} deep")
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if alias:  # (the node it refers to is complete, and counted, unless the alias is inside it)
            if id(node) not in self._expanded:
                self._refuse("an alias refers to a list or mapping that holds it (a recursive structure)")
            return node
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [item for pair in node.value for item in pair]
        else:
            children = []
        if isinstance(node, yaml.MappingNode):
            keys = [key.value for key, _ in node.value if isinstance(key, yaml.ScalarNode)]
            repeated = sorted({key for key in keys if keys.count(key) > 1})
            if repeated:  # (PyYAML keeps the last silently: a run would train on another value than it shows)
                self._refuse(f"the key {repeated[0]!r} is given twice in one mapping", node.start_mark)
        own = 1 + len(node.value) // SCALAR_CHARS if isinstance(node, yaml.ScalarNode) else 1
        size = own + sum(self._expanded[id(child)] for child in children)
        if size > MAX_YAML_VALUES:
            self._refuse(f"more than {MAX_YAML_VALUES} values with its aliases (*name) expanded", node.start_mark)
        self._expanded[id(node)] = size
        return node


def read_yaml(path: Path) -> Any:
    """The YAML document in ``path`` (:class:`_BoundedLoader`: safe and bounded), or :class:`ConfigError` for a
    file beyond :data:`MAX_CONFIG_BYTES`, not UTF-8, not YAML or beyond the loader's limits."""
    try:
        with path.open("rb") as stream:
            raw = stream.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES // 1024} KiB; a configuration is a few kB of YAML")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); save it as UTF-8") from None
    loader = _BoundedLoader(text)
    loader.name = str(path)  # (for the line marks of its messages)
    try:
        return loader.get_single_data()
    except _YAMLTooLarge as exc:
        raise ConfigError(f"{path}: refused: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    except ValueError as exc:  # (a scalar that cannot be converted, e.g. an integer of over 4300 digits)
        raise ConfigError(f"{path}: a value that cannot be read: {exc}") from None
    finally:
        loader.dispose()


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
