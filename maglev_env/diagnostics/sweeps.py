"""Stability maps: sweep any parameter and eigen-analyse every operating point in one batched call."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env.diagnostics.stability import classify, eig, mode_kinds, participation, spectral_abscissa
from maglev_env.forces.base import Array
from maglev_env.forces.model import EDSForceModel
from maglev_env.params import CommonParams, grid_points
from maglev_env.physics.base import BatchedSystem
from maglev_env.physics.equilibrium import find_equilibrium
from maglev_env.physics.linearize import state_matrix
from maglev_env.scale.backend import Scale, job_key, model_fingerprint
from maglev_env.vehicles import vehicle_spec


def builder_for(params: CommonParams) -> Callable[..., BatchedSystem]:
    """The vehicle builder for a parameter type (:data:`maglev_env.vehicles.VEHICLES`)."""
    return vehicle_spec(params).build


NO_EQUILIBRIUM = "no_equilibrium"
"""The classification of a grid point at which the vehicle has no equilibrium inside the force map (at a
fixed mass a slow vehicle can sink to contact)."""


@dataclass(frozen=True)
class StabilityMap:
    """Eigenvalues of the linearised vehicle over a swept parameter (SI values).

    Points without an equilibrium (:data:`NO_EQUILIBRIUM`) have NaN eigenvalues, abscissa and gaps.
    """

    parameter: str
    values: Array
    eigenvalues: Array
    spectral_abscissa: Array
    classification: Array
    mode_kinds: Array
    participation: Array
    dof_names: tuple[str, ...]
    mass: Array
    """``(n_points,)`` vehicle mass (kg): fixed by the design gaps at the reference conditions unless given,
    so a sweep of speed or of the sheet keeps it and moves the equilibrium."""
    equilibrium_gaps: Array
    """``(n_points, 2, n_magnets)``: the vertical and lateral gap of every magnet at the equilibrium (m)."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "parameter": self.parameter,
            "values": self.values.tolist(),
            "spectral_abscissa": _json_floats(self.spectral_abscissa),
            "classification": [str(c) for c in self.classification],
            "eigenvalues": [[[_json_float(s.real), _json_float(s.imag)] for s in row] for row in self.eigenvalues],
            "mass_kg": self.mass.tolist(),
            "equilibrium_gap_vertical_m": _json_floats(self.equilibrium_gaps[:, 0]),
            "equilibrium_gap_lateral_m": _json_floats(self.equilibrium_gaps[:, 1]),
        }


def _json_float(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _json_floats(array: Array) -> list:
    """Nested lists with ``None`` for values that are not finite (strict JSON)."""
    return np.where(np.isfinite(array), array, None).tolist()  # type: ignore[call-overload]


def stability_map(
    base: CommonParams,
    parameter: str,
    values: Sequence[float] | Array,
    force_model: str | Path | EDSForceModel | None = None,
    *,
    scale: Scale | None = None,
) -> StabilityMap:
    """Eigen-analysis of ``base`` with ``parameter`` set to each of ``values`` (SI), batched.

    All operating points are resolved into one vehicle batch, linearised at their equilibria in a single
    ``rhs`` call and eigen-decomposed in one batch (:func:`~maglev_env.diagnostics.stability.eig`); ``scale``
    cuts them into chunks instead (:func:`analyse_grid`).
    """
    values = np.asarray(values, dtype=float).ravel()
    return analyse_grid(base, {parameter: values}, force_model, scale=scale)


def analyse_grid(
    base: CommonParams,
    axes: dict[str, Sequence[float] | Array],
    force_model: str | Path | EDSForceModel | None = None,
    *,
    scale: Scale | None = None,
) -> StabilityMap:
    """Eigen-analysis over the Cartesian grid of ``axes`` (``{parameter: values}``, SI; the first axis varies
    slowest), batched as :func:`stability_map`. ``values`` of the result holds the grid points
    ``(n_points, n_axes)`` (flattened to ``(n_points,)`` for one axis).

    Each point is a vehicle of its own mass (:class:`~maglev_env.params.CommonParams`: sweeping a design gap
    changes the vehicle, sweeping speed or the sheet runs the same vehicle under other conditions). A point
    where it has no equilibrium inside the force map is marked :data:`NO_EQUILIBRIUM`.

    ``scale`` runs the grid in chunks (:class:`~maglev_env.scale.Scale`: local or Ray, resumable); every
    point's numbers are the same either way (each point is solved alone in its batch).
    """
    names, grid = grid_of(base, axes)
    if scale is None:
        return analyse_points(base, names, grid, force_model)
    model = _model_key(force_model, base)
    key = None if model is None else job_key("stability_map", base, names, grid.tobytes(), model)
    parts = scale.run(
        _map_chunk,
        (base, names, grid, force_model),
        len(grid),
        default_chunk=MAP_CHUNK,
        key=key,
        description={"job": "stability map", "axes": names, "points": len(grid)},
        what="map",
        count=lambda part: len(part.values),
    )
    return concatenate(parts)


MAP_CHUNK = 2000
"""Operating points per chunk of a map run on a backend: several times the chunk that keeps Ray's per-task
overhead at a few per cent of a chunk's work (``maglev bench --scale`` measures both), so that the overhead
stays near one per cent while 10^5 points still make tens of tasks to spread over a cluster."""


def _model_key(force_model: str | Path | EDSForceModel | None, base: CommonParams) -> str | None:
    """What names a force model in a job key: the content fingerprint of the model the job resolves
    (``None``: the vehicle's default preset; a preset name or path: read as it is now), ``None`` for a model
    without one (:func:`~maglev_env.scale.backend.model_fingerprint`)."""
    return model_fingerprint(force_model, vehicle_spec(base).default_preset)


def grid_of(base: CommonParams, axes: dict[str, Sequence[float] | Array]) -> tuple[list[str], Array]:
    """The swept names and the Cartesian grid ``(n_points, n_axes)`` of ``axes`` (first axis slowest)."""
    names = [f.name for f in dataclasses.fields(base)]
    for parameter in axes:
        if parameter not in names:
            raise ValueError(f"cannot sweep {parameter!r}; sweepable parameters: {', '.join(names)}")
    columns = [np.asarray(v, dtype=float).ravel() for v in axes.values()]
    if not columns or any(c.size == 0 for c in columns):
        raise ValueError("a sweep needs at least one value on every axis")
    return list(axes), np.stack([g.ravel() for g in np.meshgrid(*columns, indexing="ij")], axis=1)


def _map_chunk(shared: tuple, bounds: tuple[int, int]) -> StabilityMap:
    base, names, grid, force_model = shared
    return analyse_points(base, names, grid[bounds[0] : bounds[1]], force_model)


def concatenate(parts: Sequence[StabilityMap]) -> StabilityMap:
    """The maps of consecutive chunks of one grid as one map."""
    first = parts[0]
    joined = {
        f.name: np.concatenate([getattr(p, f.name) for p in parts])
        for f in dataclasses.fields(StabilityMap)
        if isinstance(getattr(first, f.name), np.ndarray)
    }
    return dataclasses.replace(first, **joined)


def analyse_points(
    base: CommonParams, names: list[str], grid: Array, force_model: str | Path | EDSForceModel | None = None
) -> StabilityMap:
    """Eigen-analysis of ``base`` with the fields ``names`` set to each row of ``grid`` ``(n_points, n_axes)``,
    in one batch (:func:`analyse_grid`)."""
    rows = grid_points(base, list(names), grid)
    build = builder_for(base)
    options = {"missing_equilibrium": "nan"}
    vehicle = build(rows, **options) if force_model is None else build(rows, force_model, **options)
    n, nq, n_magnets = len(rows), vehicle.nq, vehicle.n_magnets
    # (A damped point without an equilibrium has NaN dampers already: it is not solved again.)
    damped = np.flatnonzero(np.isfinite(vehicle.damping).all(axis=1))
    x_eq = np.full((n, vehicle.nx), np.nan)
    if damped.size:
        x_eq[damped] = find_equilibrium(vehicle.select(damped) if damped.size < n else vehicle, missing="nan")
    found = np.flatnonzero(np.isfinite(x_eq).all(axis=1))
    solved = vehicle.select(found) if found.size < n else vehicle
    s_found, vectors = eig(state_matrix(solved, x_eq[found])) if found.size else (np.empty((0, 2 * nq)), None)

    def scatter(values: Array, fill: object) -> Array:
        """Per-point results of the points with an equilibrium, ``fill`` at the others."""
        out = np.full((n, *values.shape[1:]), fill, dtype=values.dtype if fill != NO_EQUILIBRIUM else object)
        out[found] = values
        return out

    gaps = np.full((n, 2, n_magnets), np.nan)
    if found.size:
        h, g, _, _ = solved.gaps(x_eq[found])
        gaps[found, 0], gaps[found, 1] = h, g
        shares = participation(vectors, nq, solved.dof_scales)
    else:
        shares = np.empty((0, 2 * nq, nq))
    s = scatter(s_found.astype(complex), complex(np.nan, np.nan))
    return StabilityMap(
        parameter=",".join(names),
        values=grid[:, 0] if grid.shape[1] == 1 else grid,
        eigenvalues=s,
        spectral_abscissa=scatter(spectral_abscissa(s_found), np.nan),
        classification=scatter(classify(s_found).astype(object), NO_EQUILIBRIUM),
        mode_kinds=scatter(mode_kinds(s_found), -1),
        participation=scatter(shares, np.nan),
        dof_names=vehicle.dof_names,
        mass=vehicle.mass[:, 0].copy(),
        equilibrium_gaps=gaps,
    )


LOOP_MODES = ("scheduled", "held", "fixed")
"""How a closed-loop map's controller meets each operating point: ``scheduled``, designed there (LQR);
``held``, designed at one point and kept in SI units (force per metre, per m/s) everywhere (LQR with a design
point; passive damping, a damper sized at one point); ``fixed``, the same policy in the environment's scaled
observation and action units everywhere (a trained network; the passive vehicle)."""


@dataclass(frozen=True)
class LoopDesign:
    """The controller of a closed-loop map, resolved once (before any chunk runs)."""

    policy: str
    """A baseline name (:data:`~maglev_env.baselines.BASELINES`), or ``ppo`` / ``sac`` for a trained model."""
    mode: str
    """One of :data:`LOOP_MODES`."""
    vehicle: str
    config: Any
    """The :class:`~maglev_env.envs.task.TaskConfig` of the sampled plant (control period, substeps, lag)."""
    gain: Array | None = None
    """``fixed``: ``J (nu, nx)`` in observation units; ``held``: ``F J T (nu, nx)`` in SI (N or N m per SI state)."""
    added_zeta: float = 0.0
    """Damping ratio added to every point (``passive-damping``), clipped at the largest accepted, 2."""
    design_point: CommonParams | None = None
    details: dict[str, Any] = dataclasses.field(default_factory=dict)
    """What the JSON reports of the design (the required damping, the model path, ...)."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"policy": self.policy, "mode": self.mode, **self.details}
        if self.added_zeta:
            out["added_zeta"] = self.added_zeta
        return out


@dataclass(frozen=True)
class ClosedLoopMap:
    """Open- and closed-loop stability over a grid of operating points under one controller.

    ``open_loop`` is the vehicle's map (:func:`analyse_grid`); the closed loop is the sampled plant of one
    agent step with the actuator lag under the policy's linearisation at each point
    (:func:`~maglev_env.evaluation.closed_loop.sampled_loop`, the code of ``maglev compare``'s closed loop).
    Points without an equilibrium have NaN closed-loop values.
    """

    open_loop: StabilityMap
    design: LoopDesign
    closed_loop_abscissa: Array
    """``(n_points,)`` largest Re(ln(mu) / dt) of the closed loop (1/s; actuator poles included)."""
    spectral_radius: Array
    """``(n_points,)`` largest |mu| of the closed loop's multipliers (stable below 1)."""

    @property
    def closed_loop_stable(self) -> Array:
        """``(n_points,)`` object array: True / False, None where the vehicle has no equilibrium."""
        stable = np.where(self.spectral_radius < 1.0, True, False).astype(object)
        stable[~np.isfinite(self.spectral_radius)] = None
        return stable

    @property
    def open_loop_stable(self) -> Array:
        """``(n_points,)`` object array: the vehicle's own stability (None where it has no equilibrium)."""
        kinds = np.asarray(self.open_loop.classification)
        stable = (kinds == "stable").astype(object)
        stable[kinds == NO_EQUILIBRIUM] = None
        return stable

    def to_dict(self) -> dict[str, Any]:
        return {
            "policy": self.design.policy,
            "design": self.design.to_dict(),
            "control_dt_s": self.design.config.control_dt,
            "open_loop_stable": self.open_loop_stable.tolist(),
            "closed_loop_spectral_abscissa": _json_floats(self.closed_loop_abscissa),
            "closed_loop_spectral_radius": _json_floats(self.spectral_radius),
            "closed_loop_stable": self.closed_loop_stable.tolist(),
        }


def default_env_id(vehicle: str) -> str:
    """The first registered env id of a vehicle model (its task settings serve a map's sampled plant)."""
    from maglev_env import ENV_IDS

    return next(env_id for env_id, kwargs in ENV_IDS.items() if kwargs["vehicle"] == vehicle)


def task_config_of(env_id: str, vehicle: str, kwargs: dict[str, Any] | None = None) -> Any:
    """The task settings of a registered env id with ``kwargs`` on top (its vehicle parameters, randomisation
    and sensor noise left out: a map sets the operating point and linearises without noise)."""
    from maglev_env import ENV_IDS
    from maglev_env.envs.core import split_kwargs

    if env_id not in ENV_IDS:
        raise ValueError(f"env id {env_id!r} is not one of {sorted(ENV_IDS)}")
    merged = {**ENV_IDS[env_id], **(kwargs or {})}
    if merged.pop("vehicle") != vehicle:
        raise ValueError(f"env {env_id!r} is a {ENV_IDS[env_id]['vehicle']} vehicle, this map is {vehicle}")
    merged.pop("randomize", None)
    merged.pop("preset", None)
    merged["observation_noise"] = 0.0
    config = split_kwargs(vehicle, merged)[1]
    if config.ramp:
        raise ValueError(
            f"env {env_id!r} is a speed ramp; every point of a map is at one constant speed: sweep the speed "
            "(--sweep v=START:STOP:STEP) with a constant-speed id of the same vehicle instead"
        )
    return config


def design_env(vehicle: str, params: CommonParams, config: Any, force_model: Any) -> Any:
    """A single environment at ``params`` with task settings ``config`` (what a baseline designs on)."""
    from maglev_env.envs.maglev import MaglevEnv

    fields = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    settings = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    return MaglevEnv(vehicle=vehicle, preset=force_model, **fields, **settings)


def loop_design(
    policy: str,
    base: CommonParams,
    force_model: str | Path | EDSForceModel | None = None,
    *,
    config: Any = None,
    design_at: dict[str, float] | None = None,
) -> LoopDesign:
    """Resolve the controller of a closed-loop map: a baseline of :data:`~maglev_env.baselines.BASELINES` or
    the path of a trained ``model.zip``.

    ``lqr`` is ``scheduled`` (designed at each point) unless ``design_at`` (``{parameter: SI value}`` over
    ``base``) gives a design point, where it is designed and then ``held``. ``passive-damping`` sizes its
    damper at ``design_at`` (default ``base``) for the baseline's decay rate and adds that damping ratio at
    every point. ``zero`` and a trained policy are ``fixed``. ``config`` (a TaskConfig) defaults to the model's
    first registered env (for a trained policy: its run's env, read from ``config.yaml`` beside the model).
    """
    from maglev_env.baselines import BASELINES
    from maglev_env.evaluation.closed_loop import policy_jacobian, refuse_delay

    vehicle = vehicle_spec(base).name
    if policy not in BASELINES:
        return _trained_design(policy, base, force_model, config, design_at)
    config = task_config_of(default_env_id(vehicle), vehicle) if config is None else config
    refuse_delay(config)
    baseline = BASELINES[policy]
    if policy == "zero" or (baseline.design is None and design_at is None):
        if design_at is not None:
            raise ValueError(f"policy {policy!r} has no design point (it is the same at every point)")
        mode = "fixed" if policy == "zero" else "scheduled"
        details = {"design": "at every point" if mode == "scheduled" else "none"}
        return LoopDesign(policy, mode, vehicle, config, details=details)
    point = base.replace(**(design_at or {}))
    env = design_env(vehicle, point, config, force_model)
    at = {name: getattr(point, name) for name in sorted(design_at or {})}
    try:
        if baseline.design is not None:
            required, kwargs = baseline.design(env)
            added = kwargs["zeta"] - point.zeta
            details = {"design_point": at, "required_zeta": required, "design_zeta": kwargs["zeta"]}
            return LoopDesign(policy, "held", vehicle, config, added_zeta=added, design_point=point, details=details)
        task = env.unwrapped.task
        _, jacobian = policy_jacobian(baseline.controller(env), task.vehicle.nx)
        scale_x = np.concatenate([task.scales.displacement[0], task.scales.velocity[0]])
        gain = task.force_scale[0][:, np.newaxis] * jacobian / scale_x[np.newaxis, :]
        return LoopDesign(policy, "held", vehicle, config, gain=gain, design_point=point, details={"design_point": at})
    finally:
        env.close()


def _trained_design(
    path: str, base: CommonParams, force_model: Any, config: Any, design_at: dict[str, float] | None
) -> LoopDesign:
    """A trained policy's design: its Jacobian at the zero observation (the same at every point)."""
    from maglev_env.evaluation.closed_loop import policy_jacobian, refuse_delay
    from maglev_env.evaluation.trained import load_model, trained_name

    if design_at is not None:
        raise ValueError("a trained policy has no design point (it is the same network at every point)")
    vehicle = vehicle_spec(base).name
    model = load_model(path)
    run_config = Path(path).parent / "config.yaml"
    env_id, kwargs = default_env_id(vehicle), {}
    if config is None and run_config.is_file():
        from maglev_env.training.ppo import load_run_config

        trained = load_run_config(run_config.parent)
        env_id, kwargs = trained.env.id, trained.env.kwargs
    config = task_config_of(env_id, vehicle, kwargs) if config is None else config
    refuse_delay(config)
    env = design_env(vehicle, base, config, force_model)
    want = (env.observation_space.shape, env.action_space.shape)
    env.close()
    got = (model.observation_space.shape, model.action_space.shape)
    if got != want:
        raise ValueError(
            f"policy {path!r} takes observations {got[0]} and gives actions {got[1]}; this {vehicle} vehicle in "
            f"action_mode {config.action_mode!r} has {want[0]} and {want[1]}"
        )
    _, jacobian = policy_jacobian(model, want[0][0])
    details = {"path": str(path), "env": env_id}
    return LoopDesign(trained_name(model), "fixed", vehicle, config, gain=jacobian, details=details)


def closed_loop_map(
    base: CommonParams,
    axes: dict[str, Sequence[float] | Array],
    design: LoopDesign,
    force_model: str | Path | EDSForceModel | None = None,
    *,
    scale: Scale | None = None,
) -> ClosedLoopMap:
    """Open- and closed-loop stability of ``design``'s controller over the grid of ``axes`` (as
    :func:`analyse_grid`; ``scale`` runs it in chunks, local or Ray, with the same numbers)."""
    names, grid = grid_of(base, axes)
    shared = (base, names, grid, force_model, design)
    if scale is None:
        return _loop_chunk(shared, (0, len(grid)))
    gain = b"" if design.gain is None else np.ascontiguousarray(design.gain).tobytes()
    identity = (design.policy, design.mode, design.config, design.added_zeta, design.design_point)
    model = _model_key(force_model, base)
    key = None if model is None else job_key("closed_loop_map", base, names, grid.tobytes(), model, identity, gain)
    parts = scale.run(
        _loop_chunk,
        shared,
        len(grid),
        default_chunk=LOOP_CHUNK,
        key=key,
        description={"job": "closed-loop map", "policy": design.policy, "axes": names, "points": len(grid)},
        what="closed-loop map",
        count=lambda part: len(part.closed_loop_abscissa),
    )
    return ClosedLoopMap(
        concatenate([p.open_loop for p in parts]),
        design,
        np.concatenate([p.closed_loop_abscissa for p in parts]),
        np.concatenate([p.spectral_radius for p in parts]),
    )


LOOP_CHUNK = 250
"""Operating points per chunk of a closed-loop map on a backend (each point costs a batched agent step of
``2 (nx + 2 nu)`` rows and, scheduled, a Riccati solution)."""


def _loop_chunk(shared: tuple, bounds: tuple[int, int]) -> ClosedLoopMap:
    """One chunk of :func:`closed_loop_map`."""
    from maglev_env.baselines import BASELINES
    from maglev_env.baselines.damping import MAX_DAMPING_RATIO
    from maglev_env.envs.core import TaskBatch
    from maglev_env.evaluation.closed_loop import TaskEnv, loop_spectrum, policy_jacobian, sampled_loop

    base, names, grid, force_model, design = shared
    points = grid[bounds[0] : bounds[1]]
    smap = analyse_points(base, names, points, force_model)
    found = np.flatnonzero(np.asarray(smap.classification) != NO_EQUILIBRIUM)
    abscissa, radius = np.full(len(points), np.nan), np.full(len(points), np.nan)
    if found.size:
        params = grid_points(base, list(names), points[found])
        if design.added_zeta:
            params = [p.replace(zeta=min(p.zeta + design.added_zeta, MAX_DAMPING_RATIO)) for p in params]
        task = TaskBatch(design.vehicle, params, design.config, force_model)
        rows = np.arange(task.n)
        if design.mode == "scheduled":
            controller = BASELINES[design.policy].controller(TaskEnv(task))
            jacobians = np.stack([policy_jacobian(controller, task.vehicle.nx, row=r)[1] for r in rows])
        elif design.gain is None:  # (the passive vehicle, or a damper: no active force)
            jacobians = np.zeros((task.n, task.nu, task.vehicle.nx))
        elif design.mode == "held":
            scale_x = np.concatenate([task.scales.displacement, task.scales.velocity], axis=1)
            jacobians = design.gain[np.newaxis] * scale_x[:, np.newaxis, :] / task.force_scale[:, :, np.newaxis]
        else:
            jacobians = np.broadcast_to(design.gain, (task.n, *design.gain.shape))
        phi, coupling = sampled_loop(task, jacobians, rows)
        abscissa[found], radius[found] = loop_spectrum(np.linalg.eigvals(phi + coupling), design.config.control_dt)
    return ClosedLoopMap(smap, design, abscissa, radius)
