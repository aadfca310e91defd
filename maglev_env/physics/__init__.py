"""Vehicle equations of motion and their integration (pure, batched, SI)."""

from maglev_env.physics.base import BatchedSystem, LinearSystem
from maglev_env.physics.integrators import INTEGRATORS, Trajectory, rk4_step, simulate, simulate_adaptive
from maglev_env.physics.vehicle_3dof import (
    Vehicle3DOF,
    build_vehicle_3dof,
    gaps_3dof,
    generalized_forces_3dof,
    magnet_forces_3dof,
    rhs_3dof,
)

__all__ = [
    "INTEGRATORS",
    "BatchedSystem",
    "LinearSystem",
    "Trajectory",
    "Vehicle3DOF",
    "build_vehicle_3dof",
    "gaps_3dof",
    "generalized_forces_3dof",
    "magnet_forces_3dof",
    "rhs_3dof",
    "rk4_step",
    "simulate",
    "simulate_adaptive",
]
