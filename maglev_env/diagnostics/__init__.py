"""Eigen-analysis and stability maps (with the equilibrium and the linearisation of :mod:`maglev_env.physics`
re-exported: the diagnostics take them from there)."""

from maglev_env.diagnostics.stability import (
    KINDS,
    Mode,
    StabilityReport,
    analyse,
    classify,
    damp,
    mode_kinds,
    poles,
    reports_from_matrices,
    spectral_abscissa,
)
from maglev_env.physics.equilibrium import find_equilibrium
from maglev_env.physics.linearize import linearize, state_matrix, stiffness_matrix

__all__ = [
    "KINDS",
    "Mode",
    "StabilityReport",
    "analyse",
    "classify",
    "damp",
    "find_equilibrium",
    "linearize",
    "mode_kinds",
    "poles",
    "reports_from_matrices",
    "spectral_abscissa",
    "state_matrix",
    "stiffness_matrix",
]
