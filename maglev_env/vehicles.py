"""The vehicle models, one table: what every front-end (envs, command line, maps, bench) needs to know of each.

Adding a vehicle is its physics module (parameters, batch class, builder, and the per-row ``rhs_row`` and
``state_gaps_row`` the compiled agent step calls, found through the module's
:class:`~maglev_env.physics.common.KernelVehicle` subclass) and one entry here. The table holds
names, not the builders themselves, so reading it imports no compiled physics (the command line's start).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from maglev_env.params import CommonParams, Vehicle3DOFParams, Vehicle5DOFParams


@dataclass(frozen=True)
class Drawing:
    """What the renderer needs to draw a vehicle: parameter names, read from the episode's parameters."""

    magnet_labels: tuple[str, ...]
    """One label per magnet, in the order of the force arrays."""
    depth: str
    """The height of the c.g. above the magnets' centre line (m)."""
    height: str
    """The body's height (m)."""
    length: str
    """The body's length, drawn in the side view (m)."""
    fore_aft_arm: str | None
    """The magnets' distance fore and aft of the c.g. (m); ``None``: one magnet station at the c.g."""
    heave_up: bool
    """Heave positive upward (``False``: aerospace axes, heave down and roll right side down)."""


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle model."""

    name: str
    """Its name in ``MaglevEnv(vehicle=...)`` and ``maglev --model``."""
    params: type[CommonParams]
    """Its parameter class."""
    builder: str
    """``"module:function"`` that resolves parameters into a vehicle batch."""
    default_preset: str
    """The force preset it is calibrated with."""
    geometry_flags: tuple[str, ...]
    """Design-geometry parameters the command line exposes (in mm)."""
    coordinate_gaps: tuple[str, ...]
    """Per coordinate, the design gap whose closing scales it (vertical for heave, roll, pitch; lateral for
    slip, yaw)."""
    coordinate_arms: tuple[str | None, ...]
    """Per coordinate, the parameter (a length) that turns it into motion at a magnet; ``None``: 1 (a
    translation)."""
    drawing: Drawing
    """How the renderer draws it."""

    def build(self, *args: Any, **kwargs: Any) -> Any:
        """The builder, called (imported at first use)."""
        module, function = self.builder.split(":")
        return getattr(importlib.import_module(module), function)(*args, **kwargs)

    def gaps(self, p: CommonParams) -> list[float]:
        """The design gap each coordinate closes (m)."""
        return [getattr(p, name) for name in self.coordinate_gaps]

    def arms(self, p: CommonParams) -> list[float]:
        """The length that turns each coordinate into motion at a magnet (1 for translations, m for
        rotations)."""
        return [1.0 if name is None else getattr(p, name) for name in self.coordinate_arms]


VEHICLES: dict[str, VehicleSpec] = {
    "3dof": VehicleSpec(
        name="3dof",
        params=Vehicle3DOFParams,
        builder="maglev_env.physics.vehicle_3dof:build_vehicle_3dof",
        default_preset="cai1995_3dof",
        geometry_flags=("h0", "g0"),
        coordinate_gaps=("h0", "g0", "h0"),
        coordinate_arms=(None, None, "magnet_half_span"),
        drawing=Drawing(("L", "R"), "magnet_depth", "height", "width", None, heave_up=True),
    ),
    "5dof": VehicleSpec(
        name="5dof",
        params=Vehicle5DOFParams,
        builder="maglev_env.physics.vehicle_5dof:build_vehicle_5dof",
        default_preset="cai1995_5dof",
        geometry_flags=("z0", "y0", "zc"),
        coordinate_gaps=("z0", "y0", "z0", "z0", "y0"),
        coordinate_arms=(None, None, "magnet_half_span", "fore_aft_arm", "fore_aft_arm"),
        drawing=Drawing(("FL", "FR", "RL", "RR"), "zc", "vehicle_height", "vehicle_length", "fore_aft_arm", False),
    ),
}
"""Vehicle name -> :class:`VehicleSpec`."""


def vehicle_spec(vehicle: str | CommonParams) -> VehicleSpec:
    """The spec of a vehicle name or of a parameter set; ``ValueError`` naming the valid ones."""
    if isinstance(vehicle, CommonParams):
        for spec in VEHICLES.values():
            if isinstance(vehicle, spec.params):
                return spec
        valid = [spec.params.__name__ for spec in VEHICLES.values()]
        raise ValueError(f"no vehicle model for parameters of type {type(vehicle).__name__}; valid: {valid}")
    if not isinstance(vehicle, str) or vehicle not in VEHICLES:
        raise ValueError(f"unknown vehicle {vehicle!r}; valid: {sorted(VEHICLES)}")
    return VEHICLES[vehicle]
