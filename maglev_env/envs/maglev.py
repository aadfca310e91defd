"""Gymnasium front-end over the batched physics: no equation lives here (issue 4)."""

from __future__ import annotations

import dataclasses
from collections import deque
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from maglev_env.diagnostics.equilibrium import find_equilibrium
from maglev_env.diagnostics.linearize import stiffness_matrix
from maglev_env.diagnostics.stability import analyse
from maglev_env.envs.task import (
    OBSERVATION_BOUND,
    TaskConfig,
    actuator_response,
    observe,
    outside_envelope,
    reward_terms,
    task_scales,
)
from maglev_env.params import Vehicle3DOFParams, Vehicle5DOFParams
from maglev_env.physics.common import ActuatedVehicle
from maglev_env.physics.integrators import EVENTS, rk4_step
from maglev_env.physics.vehicle_3dof import DEFAULT_PRESET_3DOF, build_vehicle_3dof
from maglev_env.physics.vehicle_5dof import DEFAULT_PRESET_5DOF, build_vehicle_5dof

VEHICLES = {
    "3dof": (Vehicle3DOFParams, build_vehicle_3dof, DEFAULT_PRESET_3DOF, "h0"),
    "5dof": (Vehicle5DOFParams, build_vehicle_5dof, DEFAULT_PRESET_5DOF, "z0"),
}
"""Vehicle name -> (parameter class, builder, default force preset, static vertical gap field)."""


class MaglevEnv(gym.Env):
    """Active suppression of EDS maglev flutter and divergence (Zhu, Cai, Chen et al. 1995).

    ## Description
    A permanent-magnet vehicle levitates over a double L-shaped aluminium guideway at 36 m/s; its motion-
    dependent magnetic forces can make it flutter or diverge (the paper's Figs. 2-12). Control coils beside
    the magnets add active lift and guidance forces; the agent keeps the vehicle at its equilibrium.
    ``vehicle="3dof"``: heave, slip, roll, two magnets (Fig. 1). ``vehicle="5dof"``: heave, slip, roll,
    pitch, yaw, four magnets (Fig. 8; aerospace axes, heave positive down).

    ## Action Space
    ``Box(-1, 1, (2 n_magnets,), float32)`` in ``action_mode="per_magnet"``: the active lift of each magnet,
    then the active guidance of each magnet (3-DOF: left, right; 5-DOF: front-left, front-right, rear-left,
    rear-right), each times ``max_force_fraction * m g / n_magnets`` (N). ``action_mode="generalized"``:
    ``Box(-1, 1, (n_dof,), float32)``, one force (``max_force_fraction * m g``, N) or moment (that force
    times the magnets' arm, N m) per degree of freedom. Actions outside [-1, 1] are clipped. Actuators
    follow their command with a first-order lag ``actuator_lag`` (s).

    ## Observation Space
    ``Box(-10, 10, (2 n_dof,), float32)``: the displacement of each degree of freedom from the equilibrium,
    divided by the motion that closes the static vertical gap at a magnet (translations / h0; roll / (h0 /
    b); pitch and yaw / (h0 / a)), then the velocities divided by that scale times the heave natural
    frequency. Index order: heave, slip, roll (, pitch, yaw), then their rates. Optional Gaussian noise
    (``observation_noise``) and latency (``observation_delay`` agent steps), drawn from the env's seed.

    ## Rewards
    ``-(w_d |obs_q|^2 + w_v |obs_v|^2 + w_u |action|^2)`` per step, each term in ``info["reward/<term>"]``
    (``displacement``, ``velocity``, ``control``); weights are constructor arguments.

    ## Starting State
    The equilibrium plus Gaussian displacements of standard deviation ``initial_perturbation`` (scaled
    units) in every degree of freedom, velocities zero; ``options={"state": dx}`` sets the offset from the
    equilibrium exactly (SI, shape ``(n_state,)``).

    ## Episode End
    Termination when any scaled displacement leaves ``envelope`` (default 0.5: half the static gap), a gap
    closes below the force map (contact) or leaves it, or the state stops being finite; ``info["failure"]``
    says which. Truncation only by ``max_episode_steps`` (default 500: 5 s at 100 Hz, physics at 1 kHz).

    ## Arguments
    ``vehicle`` (``"3dof"`` or ``"5dof"``), ``preset`` (force preset name or path), any field of
    :class:`~maglev_env.params.Vehicle3DOFParams` / :class:`~maglev_env.params.Vehicle5DOFParams` (SI, e.g.
    ``h0=0.025``, ``zeta=0.01``) and of :class:`~maglev_env.envs.task.TaskConfig`. ``info`` carries the
    open-loop diagnostics of the operating point: ``classification`` and ``spectral_abscissa`` (1/s).

    ## Version History
    * v0: initial release.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": 100}

    def __init__(
        self, vehicle: str = "3dof", preset: str | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        if vehicle not in VEHICLES:
            raise ValueError(f"unknown vehicle {vehicle!r}; valid: {sorted(VEHICLES)}")
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported yet; valid: None")
        params_cls, build, default_preset, gap_field = VEHICLES[vehicle]
        param_names = [f.name for f in dataclasses.fields(params_cls)]
        task_names = TaskConfig.field_names()
        unknown = sorted(set(kwargs) - set(param_names) - set(task_names))
        if unknown:
            raise ValueError(
                f"unknown arguments {unknown}; valid: vehicle, preset, render_mode, {sorted(param_names + task_names)}"
            )
        self.vehicle_name = vehicle
        self.params = params_cls(**{k: v for k, v in kwargs.items() if k in param_names})
        self.config = TaskConfig(**{k: v for k, v in kwargs.items() if k in task_names})
        self.vehicle = build(self.params, preset or default_preset)
        self.x_eq = find_equilibrium(self.vehicle)
        report = analyse(self.vehicle, self.x_eq)[0]
        self.open_loop = {"classification": report.classification, "spectral_abscissa": report.spectral_abscissa}

        nq, n_mag = self.vehicle.nq, self.vehicle.n_magnets
        weight = float(self.vehicle.mass[0, 0] * self.vehicle.gravity[0, 0])
        arms = self._arms()
        k_heave = stiffness_matrix(self.vehicle, self.x_eq)[0, 0, 0]
        omega_ref = np.sqrt(abs(k_heave) / self.vehicle.mass[0, 0])
        self.scales = task_scales(
            np.array([[getattr(self.params, gap_field)]]), arms[np.newaxis], np.array([[omega_ref]])
        )
        if self.config.action_mode == "per_magnet":
            self.system = ActuatedVehicle(self.vehicle)
            self.force_scale = np.full(2 * n_mag, self.config.max_force_fraction * weight / n_mag)
        else:
            self.system = self.vehicle
            self.force_scale = self.config.max_force_fraction * weight * arms
        self.action_space = spaces.Box(-1.0, 1.0, (self.system.nu,), np.float32)
        self.observation_space = spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (2 * nq,), np.float32)
        self.render_mode = render_mode
        self._x = self.x_eq.copy()
        self._force = np.zeros((1, self.system.nu))
        self._history: deque[np.ndarray] = deque(maxlen=self.config.observation_delay + 1)
        self._time = 0.0
        self._substeps_done = 0

    def _arms(self) -> np.ndarray:
        """Length that turns each coordinate into motion at a magnet (1 for translations)."""
        p = self.params
        if self.vehicle_name == "3dof":
            return np.array([1.0, 1.0, p.magnet_half_span])
        return np.array([1.0, 1.0, p.magnet_half_span, p.fore_aft_arm, p.fore_aft_arm])

    def _observation(self) -> np.ndarray:
        clean = observe(self._x, self.x_eq, self.scales)
        if self.config.observation_noise > 0.0:
            noise = self.np_random.normal(0.0, self.config.observation_noise, clean.shape)
            clean = np.clip(clean + noise, -OBSERVATION_BOUND, OBSERVATION_BOUND).astype(np.float32)
        self._history.append(clean)
        return self._history[0][0].copy()

    def _info(self, failure: str | None = None, terms: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
        info: dict[str, Any] = {"time": self._time, "failure": failure, **self.open_loop}
        for name, value in (terms or {}).items():
            info[f"reward/{name}"] = float(value[0])
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        nx, nq = self.vehicle.nx, self.vehicle.nq
        options = options or {}
        unknown = sorted(set(options) - {"state"})
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; valid: ['state']")
        if "state" in options:
            offset = np.asarray(options["state"], dtype=float)
            if offset.shape != (nx,) or not np.all(np.isfinite(offset)):
                raise ValueError(
                    f"options['state'] must be {nx} finite offsets from the equilibrium (SI), got shape {offset.shape}"
                )
        else:
            offset = np.zeros(nx)
            draw = self.np_random.normal(0.0, self.config.initial_perturbation, nq)
            offset[:nq] = draw * self.scales.displacement[0]
        self._x = self.x_eq + offset[np.newaxis]
        if self.vehicle.gap_events(self._x)[0] > 0:
            raise ValueError("the initial state closes a gap or leaves the force map; use a smaller offset")
        self._force = np.zeros((1, self.system.nu))
        self._time = 0.0
        self._substeps_done = 0
        self._history.clear()
        for _ in range(self.config.observation_delay):
            self._history.append(observe(self._x, self.x_eq, self.scales))
        return self._observation(), self._info()

    def _validated(self, action: Any) -> np.ndarray:
        array = np.asarray(action)
        if array.dtype.kind not in "fiu":
            raise ValueError(
                f"action must be numeric, got dtype {array.dtype}; expected float32 of shape "
                f"{self.action_space.shape} in [-1, 1]"
            )
        if array.shape != self.action_space.shape:
            raise ValueError(f"action has shape {array.shape}; expected {self.action_space.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"action holds NaN or infinite values: {array!r}; expected finite values in [-1, 1]")
        return np.clip(array.astype(np.float64), -1.0, 1.0)

    def step(self, action: Any):
        a = self._validated(action)
        command = (a * self.force_scale)[np.newaxis]
        dt, failure = self.config.physics_dt, None
        for _ in range(self.config.substeps):
            self._force = actuator_response(self._force, command, dt, self.config.actuator_lag)
            x_next = rk4_step(self.system.rhs, self._x, self._force, dt)
            if not np.all(np.isfinite(x_next)):
                failure = "non-finite state"
                break
            event = int(self.vehicle.gap_events(x_next)[0])
            self._x = x_next
            self._substeps_done += 1
            self._time = self._substeps_done * dt
            if event:
                failure = EVENTS[event]
                break
        truth = observe(self._x, self.x_eq, self.scales)
        if failure is None and outside_envelope(truth, self.config)[0]:
            failure = "envelope"
        terms = reward_terms(truth, a[np.newaxis], self.config)
        reward = float(sum(v[0] for v in terms.values()))
        return self._observation(), reward, failure is not None, False, self._info(failure, terms)
