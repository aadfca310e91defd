"""Parameters: derived geometry from the paper, validation errors that name the field."""

from __future__ import annotations

import math
import re

import pytest

from maglev_env.params import Vehicle3DOFParams
from maglev_env.units import MM


@pytest.mark.parametrize(
    ("g0_mm", "w", "h", "a", "b"),
    # the paper, 3-DOF section: W = 152.4 + S - 2 g0, H = 0.9 W, a = H / 2, b = (W - 25.4) / 2 (mm).
    [(10, 208.6, 187.74, 93.87, 91.6), (12.7, 203.2, 182.88, 91.44, 88.9), (25, 178.6, 160.74, 80.37, 76.6)],
)
def test_derived_geometry_matches_paper(g0_mm, w, h, a, b):
    p = Vehicle3DOFParams(g0=g0_mm * MM)
    assert p.width == pytest.approx(w * MM, abs=1e-12)
    assert p.height == pytest.approx(h * MM, abs=1e-12)
    assert p.magnet_depth == pytest.approx(a * MM, abs=1e-12)
    assert p.magnet_half_span == pytest.approx(b * MM, abs=1e-12)


def test_geometry_follows_overrides():
    p = Vehicle3DOFParams().replace(leg_length=100 * MM, g0=20 * MM)
    assert p.width == pytest.approx((152.4 + 100 - 40) * MM)


def test_inertia_is_box_of_cross_section():
    p = Vehicle3DOFParams(inertia_factor=1.1)
    assert p.roll_inertia_per_mass == pytest.approx(1.21 * (p.width**2 + p.height**2) / 12)


@pytest.mark.parametrize(
    ("field", "value", "fragment"),
    [
        ("h0", 0.0, "h0 = 0.0 m is out of range; allowed: (0, 0.2] m"),
        ("h0", -1e-3, "h0"),
        ("g0", math.nan, "g0 must be finite"),
        ("zeta", -0.01, "zeta = -0.01 is out of range; allowed: [0, 2]"),
        ("speed", 0.0, "speed"),
        ("mass", -1.0, "mass"),
        ("inertia_factor", 0.0, "inertia_factor"),
        ("sheet_conductivity", math.inf, "sheet_conductivity must be finite"),
        ("h0", "10", "h0 must be a real number"),
        ("g0", 0.15, "leaves no room for the magnets"),
    ],
)
def test_invalid_values_raise_naming_the_field(field, value, fragment):
    with pytest.raises(ValueError, match=fragment.replace("[", r"\[").replace("(", r"\(")):
        Vehicle3DOFParams(**{field: value})


def test_params_are_frozen():
    p = Vehicle3DOFParams()
    with pytest.raises(AttributeError):
        p.h0 = 0.01  # type: ignore[misc]


@pytest.mark.parametrize("gravity", [1e-300, 0.0, 0.05, -9.81, 100.5, 1e300])
def test_gravity_outside_its_physical_range_is_refused(gravity):
    message = f"gravity = {gravity!r} m/s^2 is out of range; allowed: [0.1, 100] m/s^2"
    with pytest.raises(ValueError, match=re.escape(message)):
        Vehicle3DOFParams(gravity=gravity)


@pytest.mark.parametrize("gravity", [0.1, 1.62, 9.80665, 100.0])
def test_gravity_inside_its_range_is_accepted(gravity):
    assert Vehicle3DOFParams(gravity=gravity).gravity == gravity
