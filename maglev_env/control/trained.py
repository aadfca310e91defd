"""Trained stable-baselines3 policies, loaded as data: no code from the file runs.

A ``model.zip`` holds the network weights (``.pth`` files, which SB3 reads with ``torch.load(...,
weights_only=True)``) and a JSON record of the algorithm's settings in which everything JSON cannot hold
(the policy class, the spaces, the schedules, the policy's ``activation_fn``, ...) is a cloudpickle:
``PPO.load`` unpickles those entries, and a pickle can run any code. :func:`load_model` reads the record
itself and hands SB3 a replacement for every such entry (``custom_objects``), rebuilt from the readable
fields SB3 writes beside each pickle, so none is unpickled; an entry it cannot rebuild is refused by name.

What is rebuilt: the MlpPolicy class of the algorithm, ``Box`` spaces, constant schedules (learning rate,
clip range), the policy's keyword arguments (network sizes, an activation from :data:`ACTIVATIONS`), the
default rollout or replay buffer class, an off-policy model's training frequency (read from the opcodes of
its pickle, which runs nothing). What is not restored, since a loaded model predicts (and a resumed PPO run
starts fresh episodes): the last observations and episode statistics of the run that saved it, and an
off-policy model's action noise. Needs stable-baselines3 >= 2.8 (:data:`MIN_SB3`).
"""

from __future__ import annotations

import base64
import json
import pickletools
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env.control.registry import BASELINES

TRAINED_ALGORITHMS = ("PPO", "SAC")
"""The stable-baselines3 algorithms whose saved models a policy path may hold."""
ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Softplus")
"""``torch.nn`` activations a saved policy may name (``policy_kwargs["activation_fn"]``)."""
RUN_STATE = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")
"""What a model records of the run that saved it; a load starts without it (SB3 then starts afresh)."""
SERIALIZED = ":serialized:"
MIN_SB3 = (2, 8)
"""The first stable-baselines3 that reads a model's weights as tensors only (``torch.load(weights_only=True)``)."""


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", text)[:2])


class UntrustedModelError(ValueError):
    """A ``model.zip`` entry that could only be loaded by unpickling it (running code from the file)."""


def read_record(path: str | Path) -> dict[str, Any]:
    """The JSON ``data`` record of a saved model (nothing unpickled); ``ValueError`` naming the file if it is
    not a stable-baselines3 ``model.zip``."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a stable-baselines3 model.zip ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a stable-baselines3 model.zip (its data record is not a JSON object)")
    return data


def model_algorithm(path: str | Path) -> str:
    """Which of :data:`TRAINED_ALGORITHMS` saved the ``model.zip`` at ``path`` (read from its record, loading
    nothing): a ``ValueError`` naming the file if it is not such a model."""
    data = read_record(path)
    policy = data.get("policy_class", {})
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    if module == "stable_baselines3.common.policies" and "clip_range" in data and "n_epochs" in data:
        return "PPO"
    if module.startswith("stable_baselines3.sac."):
        return "SAC"
    raise ValueError(
        f"{path}: a stable-baselines3 model of another algorithm (policy from {module or 'an unknown module'}); "
        f"policies trained with {' or '.join(TRAINED_ALGORITHMS)} are evaluated"
    )


def load_model(path: str | Path, *, device: str = "cpu", algorithm: str | None = None) -> Any:
    """The PPO or SAC model saved at ``path``, with nothing in the file unpickled (see the module docstring).

    ``algorithm``: the one the caller needs (``"PPO"`` to resume a PPO run); another is refused. A file that
    is missing, not a model, of another algorithm, or holds an entry that cannot be rebuilt is a
    ``ValueError`` naming it."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"policy {str(path)!r} is neither a baseline {list(BASELINES)} nor an existing model.zip")
    name = model_algorithm(path)
    if algorithm is not None and name != algorithm:
        raise ValueError(f"{path}: a {name} model, where a {algorithm} model is needed")
    import stable_baselines3

    if _version(stable_baselines3.__version__) < MIN_SB3:
        raise ValueError(
            f"{path}: loading a model as data needs stable-baselines3 >= {'.'.join(map(str, MIN_SB3))} (this is "
            f"{stable_baselines3.__version__}, which unpickles what it loads): pip install -U stable-baselines3"
        )
    cls = getattr(stable_baselines3, name)
    replacements = rebuilt_entries(cls, read_record(path), path)
    try:
        return cls.load(path, device=device, custom_objects=replacements)
    except Exception as exc:  # (a damaged zip raises anything from BadZipFile to torch errors)
        raise ValueError(f"{path}: not a loadable {name} model ({type(exc).__name__}: {exc})") from None


RUN_CONFIG = "config.yaml"
"""What ``maglev train`` writes beside a run's ``model.zip``: the configuration it trained with."""


def run_env(path: str | Path) -> tuple[str, dict[str, Any]] | None:
    """``(env id, env kwargs)`` a trained model was trained on, read from the ``config.yaml`` of its run folder
    (``None`` for a model outside one); ``ValueError`` naming the file if it holds no ``env`` of that form."""
    from maglev_env.safe_yaml import read_yaml  # (PyYAML: the train extra, which a trained model needs)

    config = Path(path).parent / RUN_CONFIG
    if not config.is_file():
        return None
    document = read_yaml(config)
    env = document.get("env") if isinstance(document, dict) else None
    if not (isinstance(env, dict) and isinstance(env.get("id"), str) and isinstance(env.get("kwargs", {}), dict)):
        raise ValueError(f"{config}: no 'env' with an 'id' and 'kwargs', the environment its model was trained on")
    return env["id"], dict(env.get("kwargs", {}))


def trained_name(model: Any) -> str:
    """The policy name a trained model goes by in reports: its algorithm's (``ppo``, ``sac``)."""
    return type(model).__name__.lower()


def rebuilt_entries(cls: type, data: dict[str, Any], path: Path) -> dict[str, Any]:
    """A replacement for every pickled entry of a model's record (``custom_objects`` for SB3's ``load``)."""
    out: dict[str, Any] = {}
    for key, entry in data.items():
        if isinstance(entry, dict) and SERIALIZED in entry:
            out[key] = _rebuilt(cls, key, entry, path)
    return out


def _rebuilt(cls: type, key: str, entry: dict[str, Any], path: Path) -> Any:
    from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer

    if key in RUN_STATE or key == "action_noise":
        return None
    if key == "policy_class":
        return _known_class(cls.policy_aliases["MlpPolicy"], entry, key, path)
    if key == "rollout_buffer_class":
        return _known_class(RolloutBuffer, entry, key, path)
    if key == "replay_buffer_class":
        return _known_class(ReplayBuffer, entry, key, path)
    if key in ("observation_space", "action_space"):
        return _box(entry, key, path)
    if key in ("lr_schedule", "clip_range", "clip_range_vf"):
        return _constant(entry, key, path)
    if key == "policy_kwargs":
        return _policy_kwargs(entry, path)
    if key == "train_freq" and entry.get(":type:") == "<class 'stable_baselines3.common.type_aliases.TrainFreq'>":
        return _train_freq(entry, path)
    raise UntrustedModelError(
        f"{path}: its record holds a pickled {key!r} ({entry.get(':type:', 'of unknown type')}), which only "
        "unpickling could restore, running code from the file; this package loads models without that. Load it "
        "with stable-baselines3 yourself if you trust its source"
    )


def _refused(path: Path, key: str, what: str) -> UntrustedModelError:
    return UntrustedModelError(f"{path}: its {key!r} is {what}; a model of this package's kind is expected")


def _known_class(expected: type, entry: dict[str, Any], key: str, path: Path) -> type:
    """``expected``, if the readable fields of the pickled class name it (its module and its ``__init__``)."""
    init = str(entry.get("__init__", ""))
    if entry.get("__module__") != expected.__module__ or not init.startswith(f"<function {expected.__name__}."):
        shown = f"{entry.get('__module__')}: {init[:80]}" if init else str(entry.get("__module__"))
        raise _refused(path, key, f"a class other than {expected.__module__}.{expected.__name__} ({shown})")
    return expected


def _train_freq(entry: dict[str, Any], path: Path) -> tuple[int, str]:
    """An off-policy model's ``(frequency, unit)``, read from the opcodes of its pickled ``TrainFreq`` (a
    frequency and ``"step"`` or ``"episode"``) without executing them."""
    try:
        ops = list(pickletools.genops(base64.b64decode(entry[SERIALIZED])))
    except (ValueError, TypeError):
        raise _refused(path, "train_freq", "not a readable pickle") from None
    numbers = [arg for op, arg, _ in ops if "INT" in op.name and isinstance(arg, int) and not isinstance(arg, bool)]
    units = [arg for op, arg, _ in ops if isinstance(arg, str) and arg in ("step", "episode")]
    if len(numbers) != 1 or len(units) != 1:
        raise _refused(path, "train_freq", f"a TrainFreq of {len(numbers)} integers and units {units}")
    return numbers[0], units[0]


FLOAT_DIGITS = 8
"""Significant digits numpy prints of a float32 array (SB3 writes a space's bounds so): a bound printed with
this many may have been rounded, and is refused rather than read back as another number."""


def _numbers(text: Any, key: str, path: Path) -> np.ndarray:
    if not isinstance(text, str) or "..." in text:
        raise _refused(path, key, f"not readable as numbers ({str(text)[:80]!r})")
    tokens = text.replace("[", " ").replace("]", " ").split()
    try:
        values = np.array([float(v) for v in tokens])
    except ValueError:
        raise _refused(path, key, f"not readable as numbers ({text[:80]!r})") from None
    rounded = [t for t in tokens if len(re.sub(r"^[-+]?0*|[.]|e.*$", "", t.lower()).rstrip("0")) >= FLOAT_DIGITS]
    if rounded:
        raise _refused(path, key, f"a Box whose bounds were written rounded ({rounded[0]}); rebuild it exactly")
    return values


def _box(entry: dict[str, Any], key: str, path: Path) -> Any:
    """The ``Box`` space of the readable fields (dtype, shape, bounds)."""
    from gymnasium.spaces import Box

    if entry.get(":type:") != "<class 'gymnasium.spaces.box.Box'>":
        raise _refused(path, key, f"a {entry.get(':type:')} (a Box is expected)")
    try:
        shape = tuple(int(n) for n in json.loads(str(entry.get("_shape"))))
        dtype = np.dtype(str(entry.get("dtype")))
    except (TypeError, ValueError, json.JSONDecodeError):
        raise _refused(path, key, "a Box without a readable shape and dtype") from None
    low, high = _numbers(entry.get("low"), key, path), _numbers(entry.get("high"), key, path)
    size = int(np.prod(shape))
    if low.size != size or high.size != size:
        raise _refused(path, key, f"a Box of shape {shape} with {low.size} and {high.size} bounds")
    return Box(low.reshape(shape).astype(dtype), high.reshape(shape).astype(dtype), shape=shape, dtype=dtype)


_CONSTANT = re.compile(r"^ConstantSchedule\(val=([-+0-9.eEinfa]+)\)$")


def _constant(entry: dict[str, Any], key: str, path: Path) -> float:
    """The value of a constant schedule (SB3 makes the schedule of it again when it sets the model up)."""
    match = _CONSTANT.match(str(entry.get("value_schedule", "")))
    if entry.get(":type:") != "<class 'stable_baselines3.common.utils.FloatSchedule'>" or match is None:
        raise _refused(path, key, f"a schedule other than a constant ({str(entry.get('value_schedule'))[:80]})")
    return float(match.group(1))


def _policy_kwargs(entry: dict[str, Any], path: Path) -> dict[str, Any]:
    """The policy's keyword arguments: readable values as they are, ``activation_fn`` from :data:`ACTIVATIONS`."""
    import torch

    if entry.get(":type:") != "<class 'dict'>":
        raise _refused(path, "policy_kwargs", f"a {entry.get(':type:')} (a dict is expected)")
    out: dict[str, Any] = {}
    for name, value in entry.items():
        if name.startswith(":"):
            continue
        if name == "activation_fn":
            match = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", str(value))
            if match is None or match.group(1) not in ACTIVATIONS:
                raise _refused(path, "policy_kwargs", f"an activation_fn {str(value)[:80]!r} (one of {ACTIVATIONS})")
            out[name] = getattr(torch.nn, match.group(1))
        elif isinstance(value, (bool, int, float)) or value is None or isinstance(value, (list, dict)):
            out[name] = value
        else:
            raise _refused(path, "policy_kwargs", f"holding {name} = {str(value)[:80]!r}, which is not data")
    return out
