"""Classical baselines with stable-baselines3's ``predict`` interface."""

from maglev_env.baselines.base import Controller, ZeroController
from maglev_env.baselines.damping import passive_damping_kwargs, required_damping_for_env, required_damping_ratio
from maglev_env.baselines.lqr import LQRController, lqr_design

BASELINES = {"zero": ZeroController, "lqr": LQRController}
"""Baselines by name (each built from an environment: ``BASELINES[name](env)``)."""

__all__ = [
    "BASELINES",
    "Controller",
    "LQRController",
    "ZeroController",
    "lqr_design",
    "passive_damping_kwargs",
    "required_damping_for_env",
    "required_damping_ratio",
]
