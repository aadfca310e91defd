"""The passive alternative: how much structural damping a designer would need instead of actuators."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from scipy.optimize import brentq

from maglev_env.diagnostics.stability import analyse
from maglev_env.diagnostics.sweeps import builder_for

MAX_DAMPING_RATIO = 2.0
"""The largest damping ratio the parameters accept."""


def required_damping_ratio(params: Any, force_model: Any, *, xtol: float = 1e-5) -> float:
    """Smallest zeta that makes the operating point stable (``math.inf`` if none up to 2 does: a
    divergence, which no damping removes).

    Brent's method on the spectral abscissa as a function of zeta; it assumes the abscissa falls through 0
    once (true for the paper's operating points; a sweep would show otherwise).
    """
    build = builder_for(params)

    def abscissa(zeta: float) -> float:
        return analyse(build(dataclasses.replace(params, zeta=zeta), force_model))[0].spectral_abscissa

    low = params.zeta
    if abscissa(low) < 0.0:
        return float(low)
    if abscissa(MAX_DAMPING_RATIO) >= 0.0:
        return math.inf
    return float(brentq(abscissa, low, MAX_DAMPING_RATIO, xtol=xtol))


def required_damping_for_env(env: Any) -> float:
    """:func:`required_damping_ratio` at an environment's operating point and force model."""
    task = env.unwrapped.task
    return required_damping_ratio(task.params[0], task.vehicle.force_model)
