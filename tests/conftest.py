"""Shared fixtures: force models built once per session."""

from __future__ import annotations

import pytest

from maglev_env.forces import MotionTerms, make_force_model


@pytest.fixture(scope="session")
def dipole_conservative():
    """Point-dipole L-corner, no motion-dependent terms: a potential field."""
    return make_force_model("dipole")


@pytest.fixture(scope="session")
def dipole_full():
    """Point-dipole L-corner with every motion-dependent term switched on."""
    terms = MotionTerms(
        edge_fraction=0.02,
        edge_gap=0.025,
        edge_length=0.004,
        circulation=1.0,
        lift_lag_factor=1.0,
        guidance_lag_factor=1.0,
    )
    return make_force_model("dipole", terms=terms)
