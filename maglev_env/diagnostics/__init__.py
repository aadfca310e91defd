"""Equilibrium, linearisation, eigen-analysis and stability maps."""

from maglev_env.diagnostics.equilibrium import find_equilibrium
from maglev_env.diagnostics.linearize import linearize, state_matrix, stiffness_matrix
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
