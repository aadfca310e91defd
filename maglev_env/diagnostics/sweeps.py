"""Stability maps: sweep any parameter and eigen-analyse every operating point in one batched call."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env.diagnostics.equilibrium import find_equilibrium
from maglev_env.diagnostics.linearize import state_matrix
from maglev_env.diagnostics.stability import classify, eig, mode_kinds, participation, spectral_abscissa
from maglev_env.forces.base import Array
from maglev_env.forces.model import EDSForceModel
from maglev_env.params import CommonParams, Vehicle3DOFParams, Vehicle5DOFParams, grid_points
from maglev_env.physics.base import BatchedSystem
from maglev_env.physics.vehicle_3dof import build_vehicle_3dof
from maglev_env.physics.vehicle_5dof import build_vehicle_5dof

Builder = Callable[..., BatchedSystem]
BUILDERS: dict[type, Builder] = {Vehicle3DOFParams: build_vehicle_3dof, Vehicle5DOFParams: build_vehicle_5dof}


def builder_for(params: CommonParams) -> Builder:
    """The vehicle builder for a parameter type."""
    for kind, build in BUILDERS.items():
        if isinstance(params, kind):
            return build
    raise ValueError(f"no vehicle model for parameters of type {type(params).__name__}; valid: {list(BUILDERS)}")


@dataclass(frozen=True)
class StabilityMap:
    """Eigenvalues of the linearised vehicle over a swept parameter (SI values)."""

    parameter: str
    values: Array
    eigenvalues: Array
    spectral_abscissa: Array
    classification: Array
    mode_kinds: Array
    participation: Array
    dof_names: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "parameter": self.parameter,
            "values": self.values.tolist(),
            "spectral_abscissa": self.spectral_abscissa.tolist(),
            "classification": [str(c) for c in self.classification],
            "eigenvalues": [[[float(s.real), float(s.imag)] for s in row] for row in self.eigenvalues],
        }


def stability_map(
    base: CommonParams,
    parameter: str,
    values: Sequence[float] | Array,
    force_model: str | Path | EDSForceModel | None = None,
) -> StabilityMap:
    """Eigen-analysis of ``base`` with ``parameter`` set to each of ``values`` (SI), batched.

    All operating points are resolved into one vehicle batch, linearised at their equilibria in a single
    ``rhs`` call and eigen-decomposed in one batch (:func:`~maglev_env.diagnostics.stability.eig`).
    """
    values = np.asarray(values, dtype=float).ravel()
    return analyse_grid(base, {parameter: values}, force_model)


def analyse_grid(
    base: CommonParams,
    axes: dict[str, Sequence[float] | Array],
    force_model: str | Path | EDSForceModel | None = None,
) -> StabilityMap:
    """Eigen-analysis over the Cartesian grid of ``axes`` (``{parameter: values}``, SI; the first axis varies
    slowest), batched as :func:`stability_map`. ``values`` of the result holds the grid points
    ``(n_points, n_axes)`` (flattened to ``(n_points,)`` for one axis)."""
    names = [f.name for f in dataclasses.fields(base)]
    for parameter in axes:
        if parameter not in names:
            raise ValueError(f"cannot sweep {parameter!r}; sweepable parameters: {names}")
    columns = [np.asarray(v, dtype=float).ravel() for v in axes.values()]
    if not columns or any(c.size == 0 for c in columns):
        raise ValueError("a sweep needs at least one value on every axis")
    grid = np.stack([g.ravel() for g in np.meshgrid(*columns, indexing="ij")], axis=1)
    rows = grid_points(base, list(axes), grid)
    build = builder_for(base)
    vehicle = build(rows) if force_model is None else build(rows, force_model)
    a = state_matrix(vehicle, find_equilibrium(vehicle))
    s, vectors = eig(a)
    return StabilityMap(
        parameter=",".join(axes),
        values=grid[:, 0] if grid.shape[1] == 1 else grid,
        eigenvalues=s,
        spectral_abscissa=spectral_abscissa(s),
        classification=classify(s),
        mode_kinds=mode_kinds(s),
        participation=participation(vectors, vehicle.nq, vehicle.dof_scales),
        dof_names=vehicle.dof_names,
    )
