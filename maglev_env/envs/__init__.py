"""Gymnasium environments over the batched physics."""

from maglev_env.envs.maglev import MaglevEnv
from maglev_env.envs.task import TaskConfig

__all__ = ["MaglevEnv", "TaskConfig"]
