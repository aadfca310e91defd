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
from maglev_env.physics.vehicle_5dof import (
    Vehicle5DOF,
    build_vehicle_5dof,
    direction_cosines,
    euler_rates,
    gaps_5dof,
    magnet_forces_5dof,
    rhs_5dof,
)

__all__ = [
    "INTEGRATORS",
    "BatchedSystem",
    "LinearSystem",
    "Trajectory",
    "Vehicle3DOF",
    "Vehicle5DOF",
    "build_vehicle_3dof",
    "build_vehicle_5dof",
    "direction_cosines",
    "euler_rates",
    "gaps_3dof",
    "gaps_5dof",
    "generalized_forces_3dof",
    "magnet_forces_3dof",
    "magnet_forces_5dof",
    "rhs_3dof",
    "rhs_5dof",
    "rk4_step",
    "simulate",
    "simulate_adaptive",
]
