"""Classical baselines with stable-baselines3's ``predict`` interface."""

from maglev_env.baselines.base import Controller, ZeroController
from maglev_env.baselines.damping import passive_damping_kwargs, required_damping_for_env, required_damping_ratio
from maglev_env.baselines.lqr import LQRController, lqr_design
from maglev_env.baselines.registry import BASELINES, POLICIES, PPO, Baseline, PolicyStyle

__all__ = [
    "BASELINES",
    "POLICIES",
    "PPO",
    "Baseline",
    "Controller",
    "LQRController",
    "PolicyStyle",
    "ZeroController",
    "lqr_design",
    "passive_damping_kwargs",
    "required_damping_for_env",
    "required_damping_ratio",
]
