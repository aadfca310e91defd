"""The control task, written once as batched pure functions: scaling, observation, reward, termination.

The single environment (:class:`maglev_env.envs.maglev.MaglevEnv`) is the ``N = 1`` case; the vector
environment runs the same functions on ``N`` rows. Nothing here integrates physics (that is
:mod:`maglev_env.physics.stepping`). The observation and the reward are compiled loops over the rows: a
handful of numpy calls on one row cost several times the arithmetic (issue 6).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from maglev_env._jit import kernel
from maglev_env.forces.base import Array
from maglev_env.params import ParameterError, _check
from maglev_env.physics.guideway import (  # noqa: F401 (moved to physics/guideway.py; importable from here too)
    IRREGULARITY_WAVELENGTHS,
    irregularity_amplitudes,
    irregularity_offsets,
)

ACTION_MODES = ("per_magnet", "generalized")
OBSERVATION_BOUND = 10.0
"""Observations are clipped to [-10, 10]; episodes end long before (``envelope`` <= 1)."""


@dataclass(frozen=True)
class TaskConfig:
    """What the agent controls and how it is judged (all SI)."""

    control_dt: float = 0.01
    """Agent period (s): 100 Hz."""
    substeps: int = 10
    """RK4 physics steps per agent step (1 kHz at the default; the registered ids set the fewest that keep
    their seeded episodes within 1e-4 observation units of a 100-substep reference)."""
    action_mode: str = "per_magnet"
    """``per_magnet``: an active lift and an active guidance force per magnet; ``generalized``: one force
    or moment per degree of freedom."""
    max_force_fraction: float = 0.2
    """Largest actuator force as a fraction of the weight each magnet carries, m g / n_magnets (-); a
    generalised moment's largest value is that force times the magnets' arm."""
    actuator_lag: float = 0.005
    """First-order time constant of the actuators (s); 0 for ideal actuators."""
    weight_displacement: float = 1.0
    """Reward weight on the scaled displacements (sum of squares)."""
    weight_velocity: float = 0.05
    """Reward weight on the scaled velocities."""
    weight_control: float = 0.01
    """Reward weight on the normalised actuator commands."""
    failure_penalty: float = 100.0
    """Subtracted from the reward at the step an episode terminates by failure (contact, envelope, ...).
    Without it the cost-only reward pays an agent to crash early: a short episode accrues less cost. 100
    is about twenty times what the passive vehicle accrues in a 5 s episode that it survives."""
    envelope: float = 0.5
    """An episode ends when any scaled displacement exceeds this: 0.5 = half the static gap at a magnet."""
    initial_perturbation: float = 0.05
    """Standard deviation of the random initial displacements, in scaled units (5 % of the static gap);
    draws are truncated at two standard deviations, which must stay inside ``envelope``."""
    observation_noise: float = 0.0
    """Standard deviation of Gaussian sensor noise on the observations (scaled units)."""
    observation_delay: int = 0
    """Sensor latency in agent steps."""
    irregularity: float = 0.0
    """RMS deviation (m) of the guideway surfaces (each floor and wall) from flat: a seeded random profile
    of sinusoids with wavelengths 1-30 m and amplitudes proportional to the wavelength (a 1/k^2 spectrum),
    passed over at the vehicle's speed. 0 turns the disturbance off."""

    def __post_init__(self) -> None:
        _check("control_dt", self.control_dt, 0.0, 1.0)
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise ParameterError("substeps", f"substeps must be a positive integer, got {self.substeps!r}")
        if self.action_mode not in ACTION_MODES:
            raise ParameterError("action_mode", f"action_mode {self.action_mode!r} is not one of {list(ACTION_MODES)}")
        _check("max_force_fraction", self.max_force_fraction, 0.0, 10.0)
        _check("actuator_lag", self.actuator_lag, 0.0, 1.0, low_open=False)
        for name in ("weight_displacement", "weight_velocity", "weight_control", "failure_penalty"):
            _check(name, getattr(self, name), 0.0, 1e6, low_open=False)
        _check("envelope", self.envelope, 0.0, 1.0)
        _check("initial_perturbation", self.initial_perturbation, 0.0, 1.0, low_open=False)
        if 2.0 * self.initial_perturbation >= self.envelope:
            raise ParameterError(
                "initial_perturbation",
                f"initial_perturbation = {self.initial_perturbation!r} "
                f"draws up to twice that, which must stay below envelope = {self.envelope!r}",
            )
        _check("observation_noise", self.observation_noise, 0.0, 10.0, low_open=False)
        _check("irregularity", self.irregularity, 0.0, 0.01, low_open=False)
        if (
            isinstance(self.observation_delay, bool)
            or not isinstance(self.observation_delay, (int, np.integer))
            or not 0 <= self.observation_delay <= 100
        ):
            raise ParameterError(
                "observation_delay", f"observation_delay must be an integer in [0, 100], got {self.observation_delay!r}"
            )

    @property
    def physics_dt(self) -> float:
        return self.control_dt / self.substeps

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]


class Scales(NamedTuple):
    """Physical scales that make observations O(1) without a running normaliser, ``(N, nq)`` each."""

    displacement: Array
    """Coordinate change that closes its static gap at a magnet (m, or rad: gap / arm): the vertical gap for
    heave, roll and pitch, the lateral gap for slip and yaw."""
    velocity: Array
    """displacement x the heave natural frequency (m/s or rad/s)."""


def task_scales(static_gap: Array, arms: Array, omega_ref: Array) -> Scales:
    """``static_gap (N, nq)``: the gap each coordinate closes (m); ``arms (N, nq)`` (1 for translations, m for
    rotations); ``omega_ref (N, 1)``."""
    displacement = static_gap / arms
    return Scales(displacement, displacement * omega_ref)


@kernel
def _observe_kernel(
    x: Array,
    x_eq: Array,
    displacement: Array,
    velocity: Array,
    bound: float,
    envelope: float,
    out: Array,
    outside: Array,
) -> None:
    """:func:`observe` into ``out (N, 2 nq)`` float32, and into ``outside (N,)`` whether a scaled displacement
    of the (float32) observation exceeds ``envelope``."""
    nq = displacement.shape[1]
    for n in range(x.shape[0]):
        peak = 0.0
        for i in range(2 * nq):
            scale = displacement[n, i] if i < nq else velocity[n, i - nq]
            value = (x[n, i] - x_eq[n, i]) / scale
            if value == value:  # NaN stays NaN, as numpy's clip leaves it
                value = min(max(value, -bound), bound)
            out[n, i] = value
            if i < nq:
                size = abs(np.float64(out[n, i]))  # the envelope judges the float32 observation
                if peak == peak:  # a NaN stays the peak, as numpy's max keeps it
                    peak = size if size != size else max(peak, size)
        outside[n] = peak > envelope  # (NaN: False)


def observe_and_judge(x: Array, x_eq: Array, scales: Scales, envelope: float) -> tuple[Array, Array]:
    """:func:`observe`, and ``(N,)`` True where a scaled displacement left the ``envelope`` (the episode's
    termination rule), in one pass over the rows."""
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty((len(x), x.shape[1]), dtype=np.float32)
    outside = np.empty(len(x), dtype=np.bool_)
    _observe_kernel(x, x_eq, scales.displacement, scales.velocity, OBSERVATION_BOUND, envelope, out, outside)
    return out, outside


def observe(x: Array, x_eq: Array, scales: Scales) -> Array:
    """``(N, 2 nq)`` float32: scaled displacements then scaled velocities about the equilibrium, clipped to
    :data:`OBSERVATION_BOUND`."""
    return observe_and_judge(x, x_eq, scales, np.inf)[0]


REWARD_TERMS = ("displacement", "velocity", "control", "failure")
"""The reward's terms, in the order of :func:`reward_array`'s rows (``info["reward/<term>"]``)."""


@kernel
def _reward_kernel(observation: Array, action: Array, failure: Array, weights: Array, out: Array) -> None:
    """:func:`reward_array` into ``out (4, N)``; ``weights`` = w_d, w_v, w_u, failure penalty."""
    nq = observation.shape[1] // 2
    for n in range(observation.shape[0]):
        displacement = velocity = effort = 0.0
        for i in range(nq):
            displacement += np.float64(observation[n, i]) ** 2
            velocity += np.float64(observation[n, nq + i]) ** 2
        for i in range(action.shape[1]):
            effort += action[n, i] ** 2
        out[0, n] = -weights[0] * displacement
        out[1, n] = -weights[1] * velocity
        out[2, n] = -weights[2] * effort
        out[3, n] = -weights[3] if failure[n] > 0 else 0.0


def reward_array(observation: Array, action: Array, failure: Array, config: TaskConfig) -> Array:
    """``(4, N)``: the terms of :data:`REWARD_TERMS` per row (negative: higher is better); their sum over the
    first axis is the reward. The quadratic regulation cost on the (float32) observation and the action,
    and the failure penalty where ``failure`` (``(N,)`` codes, 0 = none) is set."""
    observation = np.ascontiguousarray(observation, dtype=np.float32)
    action = np.ascontiguousarray(action, dtype=float)
    failure = np.ascontiguousarray(failure, dtype=np.int64)
    weights = np.array(
        [config.weight_displacement, config.weight_velocity, config.weight_control, config.failure_penalty]
    )
    out = np.empty((4, len(observation)))
    _reward_kernel(observation, action, failure, weights, out)
    return out


def reward_terms(observation: Array, action: Array, failure: Array, config: TaskConfig) -> dict[str, Array]:
    """:func:`reward_array` as ``{term: (N,)}``."""
    return dict(zip(REWARD_TERMS, reward_array(observation, action, failure, config), strict=True))


class DelayLine:
    """Sensor latency for N rows: ``push`` returns each row's observation from ``delay`` pushes ago."""

    def __init__(self, n: int, size: int, delay: int) -> None:
        self.delay = delay
        self.buffer = np.zeros((delay + 1, n, size), dtype=np.float32)

    def fill(self, observation: Array, rows: Array | slice = slice(None)) -> None:
        """At reset: the rows' whole history is their first observation."""
        self.buffer[:, rows] = observation

    def push(self, observation: Array, rows: Array | slice = slice(None)) -> Array:
        """Push the rows' newest observations; return their delayed ones."""
        if self.delay:  # (no latency: nothing to shift)
            self.buffer[:-1, rows] = self.buffer[1:, rows].copy()
        self.buffer[-1, rows] = observation
        return self.buffer[0, rows].copy()
