"""The passive alternative: how much structural damping a designer would need instead of actuators."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from scipy.optimize import brentq

from maglev_env.diagnostics.stability import analyse
from maglev_env.vehicles import vehicle_spec

MAX_DAMPING_RATIO = 2.0
"""The largest damping ratio the parameters accept."""
DESIGN_DECAY_RATE = 0.2
"""Decay rate (1/s) the ``passive-damping`` baseline designs for: the least stable mode decays at least
this fast (over a 5 s episode, by e^-1), a margin a designer would keep over the bare stability boundary."""


def required_damping_ratio(params: Any, force_model: Any, *, decay_rate: float = 0.0, xtol: float = 1e-5) -> float:
    """Smallest zeta at which every mode decays at least at ``decay_rate`` (1/s; 0: the stability boundary),
    ``math.inf`` if none up to 2 does (a divergence, which no damping removes).

    Brent's method on the spectral abscissa as a function of zeta; it assumes the abscissa falls through
    ``-decay_rate`` once (true for the paper's operating points; a sweep would show otherwise).
    """
    build = vehicle_spec(params).build

    def margin(zeta: float) -> float:
        return analyse(build(dataclasses.replace(params, zeta=zeta), force_model))[0].spectral_abscissa + decay_rate

    low = params.zeta
    if margin(low) < 0.0:
        return float(low)
    if margin(MAX_DAMPING_RATIO) >= 0.0:
        return math.inf
    return float(brentq(margin, low, MAX_DAMPING_RATIO, xtol=xtol))


def required_damping_for_env(env: Any, decay_rate: float = 0.0) -> float:
    """:func:`required_damping_ratio` at an environment's (nominal) operating point and force model."""
    task = env.unwrapped.task
    return required_damping_ratio(task.params[0], task.vehicle.force_model, decay_rate=decay_rate)


RAMP_DESIGN_POINTS = 21
"""Speeds along a ramp at which the ``passive-damping`` design is checked (evenly spaced in time)."""


def operating_points_along(env: Any) -> list[Any]:
    """The parameters a passive design must hold at: the env's nominal ones, or on a speed ramp those at
    :data:`RAMP_DESIGN_POINTS` speeds along its profile (its start and end among them)."""
    schedule = env.episodes.schedule
    if schedule is None:
        return [env.base_params]
    steps = np.unique(np.linspace(0, schedule.last, RAMP_DESIGN_POINTS).round().astype(int))
    return [dataclasses.replace(env.base_params, speed=float(schedule.speeds[k])) for k in steps]


def passive_damping_kwargs(env: Any, decay_rate: float = DESIGN_DECAY_RATE) -> tuple[float, dict[str, Any]]:
    """The ``passive-damping`` baseline: ``(required zeta, env kwargs)`` of the same environment with its
    structural damping raised to that zeta and no active force (the policy is :class:`ZeroController`).

    On a speed ramp the zeta is the largest any speed of the profile needs (:func:`operating_points_along`).
    A randomised zeta range is shifted by the same amount (its top clipped at the largest accepted damping).
    Where no damping suffices (a divergence) the vehicle gets that largest damping, 2: it still diverges,
    though so slowly that it may stay inside the envelope for an episode (the comparison shows how far).
    """
    unwrapped = env.unwrapped
    nominal = unwrapped.base_params.zeta
    required, model = 0.0, unwrapped.task.vehicle.force_model
    for params in operating_points_along(unwrapped):
        required = max(required, required_damping_ratio(params, model, decay_rate=decay_rate))
        if math.isinf(required):
            break
    target = min(required, MAX_DAMPING_RATIO)
    kwargs: dict[str, Any] = {"zeta": target}
    if "zeta" in unwrapped.randomize:
        low, high = unwrapped.randomize["zeta"]
        shift = target - nominal
        kwargs["randomize"] = {**unwrapped.randomize, "zeta": (low + shift, min(high + shift, MAX_DAMPING_RATIO))}
    return required, kwargs
