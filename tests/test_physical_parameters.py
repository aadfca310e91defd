"""A vehicle has a mass: the design gaps fix it at the reference conditions, and every other condition
(speed, sheet) runs that same vehicle, so its equilibrium and its stability move. Also: parameters that
cannot change the physics are refused, equilibria are never NaN, and a step too long to follow is refused."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

import maglev_env  # noqa: F401  (registers the ids)
from maglev_env.diagnostics import analyse, find_equilibrium
from maglev_env.diagnostics.sweeps import NO_EQUILIBRIUM, stability_map
from maglev_env.forces import make_force_model
from maglev_env.forces.base import MagnetForces
from maglev_env.params import ParameterError, Vehicle3DOFParams, Vehicle5DOFParams
from maglev_env.physics import build_vehicle_3dof
from maglev_env.units import MM, STANDARD_GRAVITY

G = STANDARD_GRAVITY


def _rest_lift(vehicle, x):
    """Total lift (N) of the magnets at state ``x`` at rest, from the force model directly."""
    h, g, _, _ = vehicle.gaps(x)
    zero = np.zeros_like(h)
    return vehicle.force_model.forces(h, g, zero, zero, vehicle.conditions).lift.sum(axis=1)


@pytest.mark.parametrize("speed", [15.0, 25.0, 50.0])
def test_the_mass_is_fixed_at_the_reference_speed_and_the_equilibrium_moves(speed):
    reference = build_vehicle_3dof(Vehicle3DOFParams())
    moved = build_vehicle_3dof(Vehicle3DOFParams(speed=speed))
    # The same vehicle: 2 F_L(h0, g0) / g at 36 m/s, the lift evaluated here from the force model alone.
    h0, g0 = np.full((1, 2), 25 * MM), np.full((1, 2), 12.7 * MM)
    lift_at_reference = reference.force_model.forces(h0, g0, 0 * h0, 0 * h0, reference.conditions).lift.sum()
    assert moved.mass[0, 0] == reference.mass[0, 0] == lift_at_reference / G
    x_eq = find_equilibrium(moved)
    # Force balance at the new equilibrium (lift = weight), and the gap moved the way the lift moved:
    # slower -> less lift per gap -> the vehicle sinks; faster -> it rises.
    assert _rest_lift(moved, x_eq)[0] == pytest.approx(moved.mass[0, 0] * G, rel=1e-9)
    h_eq = moved.gaps(x_eq)[0][0, 0]
    assert (h_eq < 25 * MM) if speed < 36.0 else (h_eq > 25 * MM)


def test_a_speed_sweep_shows_the_speed_dependence_of_eds_stability():
    speeds = [15.0, 20.0, 25.0, 36.0, 50.0]
    smap = stability_map(Vehicle3DOFParams(zeta=0.01), "speed", speeds)
    # At 36 m/s the paper's flutter (+2.20 1/s, the Maglev3DOF-v0 point) exactly as a single analysis gives it.
    single = analyse(build_vehicle_3dof(Vehicle3DOFParams(zeta=0.01)))[0]
    assert smap.spectral_abscissa[3] == single.spectral_abscissa
    # Slower, the vehicle sinks out of the model's flutter band (23.5-30.5 mm at 36 m/s) and is stable.
    assert list(smap.classification) == ["stable", "stable", "flutter", "flutter", "flutter"]
    assert np.all(np.diff(smap.spectral_abscissa[2:]) > 0.1)  # faster: higher and more unstable
    np.testing.assert_array_equal(smap.mass, np.full(5, smap.mass[3]))
    assert np.all(np.diff(smap.equilibrium_gaps[:, 0, 0]) > 0)
    assert smap.equilibrium_gaps[1, 0, 0] < 23.5 * MM < smap.equilibrium_gaps[2, 0, 0]
    # Every point is a vehicle of its own; the map's rows are the single analyses.
    low = analyse(build_vehicle_3dof(Vehicle3DOFParams(zeta=0.01, speed=20.0)))[0]
    assert smap.spectral_abscissa[1] == pytest.approx(low.spectral_abscissa, rel=1e-9)


def test_the_sheet_changes_the_physics_and_the_reference_sheet_sets_the_mass():
    smap = stability_map(Vehicle3DOFParams(), "sheet_conductivity", [2.0e7, 3.5e7, 5.0e7])
    assert len(set(smap.spectral_abscissa.round(6))) == 3
    assert smap.mass[0] == smap.mass[1] == smap.mass[2]
    # A vehicle that rests at h0 over a better sheet is heavier (more lift there per gap).
    copper_rig = build_vehicle_3dof(Vehicle3DOFParams(sheet_conductivity=5.8e7, reference_sheet_conductivity=5.8e7))
    assert copper_rig.mass[0, 0] > smap.mass[1]
    np.testing.assert_array_equal(find_equilibrium(copper_rig), 0.0)  # at its own reference: the design gaps


def test_the_5dof_vehicle_keeps_its_mass_too():
    smap = stability_map(Vehicle5DOFParams(zeta=0.05), "speed", [10.0, 36.0, 80.0])
    assert smap.mass[0] == smap.mass[1] == smap.mass[2]
    vertical = smap.equilibrium_gaps[:, 0].mean(axis=1)
    assert vertical[0] < vertical[1] < vertical[2]
    assert len(set(smap.spectral_abscissa.round(6))) == 3


def test_a_map_marks_points_without_an_equilibrium_and_stays_strict_json():
    # 3 kg on two magnets: held at 36 m/s (near the floor), not at 3 m/s, where it sinks through the map.
    smap = stability_map(Vehicle3DOFParams(mass=3.0, zeta=0.01), "speed", [3.0, 36.0])
    assert smap.classification[0] == NO_EQUILIBRIUM and smap.classification[1] != NO_EQUILIBRIUM
    assert np.isnan(smap.spectral_abscissa[0]) and np.isfinite(smap.spectral_abscissa[1])
    assert np.isnan(smap.equilibrium_gaps[0]).all() and np.isfinite(smap.equilibrium_gaps[1]).all()
    document = json.loads(json.dumps(smap.to_dict(), allow_nan=False))
    assert document["spectral_abscissa"][0] is None
    assert document["mass_kg"] == [3.0, 3.0]
    with pytest.raises(
        ParameterError, match=r"no equilibrium found for batch row 0 \(mass 3 kg, given; running at 3 m/s; force model"
    ):
        find_equilibrium(build_vehicle_3dof(Vehicle3DOFParams(mass=3.0, speed=3.0)))


def test_reset_info_carries_the_drawn_parameters_mass_and_equilibrium_gaps():
    env = gym.make("Maglev3DOF-v0", randomize={"speed": (10.0, 60.0)})
    abscissas, masses = set(), set()
    for seed in range(4):
        _, info = env.reset(seed=seed)
        unwrapped = env.unwrapped
        assert info["param/speed"] == unwrapped.params.speed
        h, g, _, _ = unwrapped.vehicle.gaps(unwrapped.x_eq)
        np.testing.assert_array_equal(info["equilibrium_gap_vertical"], h[0])
        np.testing.assert_array_equal(info["equilibrium_gap_lateral"], g[0])
        abscissas.add(info["spectral_abscissa"])
        masses.add(info["mass"])
    assert len(abscissas) == 4  # the drawn speed changes the physics
    assert masses == {build_vehicle_3dof(Vehicle3DOFParams()).mass[0, 0]}  # but not the vehicle
    _, info = gym.make("Maglev3DOF-v0").reset(seed=0)
    assert not any(key.startswith("param/") for key in info)
    np.testing.assert_array_equal(info["equilibrium_gap_vertical"], [0.025, 0.025])


@pytest.mark.parametrize(("name", "value"), [("magnet_length", 40 * MM), ("magnet_thickness", 10 * MM)])
def test_a_magnet_the_force_table_was_not_made_for_is_refused(name, value):
    with pytest.raises(ParameterError, match=f"{name} = .* tabulated for a 50.8 x 25.4 x 6.35 mm magnet"):
        build_vehicle_3dof(Vehicle3DOFParams(**{name: value}))
    with pytest.raises(ParameterError, match=name):
        gym.make("Maglev5DOF-v0", **{name: value})
    with pytest.raises(ParameterError, match=r"magnet_length = 40 m is out of range; allowed: \(0, 0.5\] m"):
        Vehicle3DOFParams(magnet_length=40)


def test_a_table_that_declares_no_magnet_takes_the_given_one(tmp_path):
    h, g = np.arange(1.0, 41.0, 1.0) * MM, np.arange(1.0, 31.0, 1.0) * MM
    hh, gg = np.meshgrid(h, g, indexing="ij")
    rows = np.column_stack([hh.ravel(), gg.ravel(), (1.0 / hh).ravel() * 0.1, (1.0 / gg).ravel() * 0.05])
    path = tmp_path / "measured.csv"
    np.savetxt(path, rows, delimiter=",", header="h_m,g_m,lift_N,guidance_N", comments="")
    model = make_force_model("tabulated", table=str(path))
    wide = build_vehicle_3dof(Vehicle3DOFParams(magnet_width=30 * MM), model)
    narrow = build_vehicle_3dof(Vehicle3DOFParams(), model)
    assert wide.arm_lateral[0, 0] == pytest.approx(narrow.arm_lateral[0, 0] - 2.3 * MM, abs=1e-15)


class NaNAboveFloor:
    """The shipped model, with NaN forces where a vertical gap exceeds 20 mm (a table with a hole)."""

    def __init__(self) -> None:
        self.inner = make_force_model("image")
        self.name = "holey"

    def conditions(self, **kwargs):
        return self.inner.conditions(**kwargs)

    def valid_gaps(self):
        return self.inner.valid_gaps()

    def forces(self, h, g, h_rate, g_rate, cond):
        f = self.inner.forces(h, g, h_rate, g_rate, cond)
        hole = h > 20 * MM
        return MagnetForces(np.where(hole, np.nan, f.lift), np.where(hole, np.nan, f.guidance), f.drag)


def test_an_unheld_vehicle_is_named_with_its_mass_and_where_it_comes_from():
    with pytest.raises(
        ParameterError, match=r"mass 5.9\d* kg, fixed by its design gaps at 36 m/s; running at 2 m/s"
    ) as caught:
        find_equilibrium(build_vehicle_3dof(Vehicle3DOFParams(h0=5 * MM, speed=2.0)))
    assert caught.value.field == "speed"


def test_nan_forces_are_named_not_taken_for_an_equilibrium():
    with pytest.raises(ValueError, match=r"force model 'holey' gives non-finite accelerations .*h = \[25.0, 25.0\] mm"):
        find_equilibrium(build_vehicle_3dof(Vehicle3DOFParams(mass=0.3), NaNAboveFloor()))
    # Met on the way: from 15 mm the light vehicle rises into the hole (the solver's fallback path).
    with pytest.raises(ValueError, match=r"force model 'holey' gives non-finite accelerations .*h = \[2\d\.\d+"):
        find_equilibrium(build_vehicle_3dof(Vehicle3DOFParams(h0=15 * MM, mass=0.3), NaNAboveFloor()))
    with pytest.raises(ParameterError, match="force model 'holey' gives a lift of nan N"):
        build_vehicle_3dof(Vehicle3DOFParams(), NaNAboveFloor())


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"control_dt": 0.5, "substeps": 1}, r"physics step control_dt / substeps = 0.5 s cannot follow"),
        ({"mass": 1e-6}, r"\|s\| = 6\.\d+e\+06 1/s.*\(mass = 1e-06 kg\)"),
    ],
)
def test_a_physics_step_the_integrator_cannot_follow_is_refused_at_construction(kwargs, fragment):
    with pytest.raises(ParameterError, match=fragment):
        gym.make("Maglev5DOF-v0", **kwargs)


def test_parameter_errors_carry_the_value_and_range_in_si():
    with pytest.raises(ParameterError) as caught:
        Vehicle3DOFParams(h0=-0.005)
    error = caught.value
    assert (error.field, error.value, error.low, error.high, error.low_open, error.unit) == (
        "h0",
        -0.005,
        0.0,
        0.2,
        True,
        "m",
    )


def test_two_designs_resting_at_the_same_gaps_are_the_same_vehicle():
    """Same mass, same speed, same equilibrium: the design gap h0 (only the origin of the coordinates and
    the reference of the force model's anchored terms) must not change the eigenvalues."""
    reports = []
    for h0 in (25 * MM, 21.3 * MM, 15 * MM):
        vehicle = build_vehicle_3dof(Vehicle3DOFParams(h0=h0, speed=23.08, mass=0.30317, zeta=0.01))
        x_eq = find_equilibrium(vehicle)
        reports.append((vehicle.gaps(x_eq)[0][0, 0], analyse(vehicle, x_eq)[0]))
    for gap, report in reports[1:]:
        assert gap == pytest.approx(reports[0][0], abs=1e-12)
        np.testing.assert_allclose(
            np.sort_complex(report.eigenvalues), np.sort_complex(reports[0][1].eigenvalues), rtol=1e-7, atol=1e-7
        )
    assert reports[0][1].classification == "flutter"  # (23.6 mm: inside the model's flutter band)


def test_the_vehicle_table_describes_every_vehicle_it_builds():
    from maglev_env.vehicles import VEHICLES, vehicle_spec

    for name, spec in VEHICLES.items():
        vehicle = spec.build(spec.params())
        p = spec.params()
        assert vehicle_spec(p) is spec and vehicle_spec(name) is spec
        assert len(spec.gaps(p)) == len(spec.arms(p)) == vehicle.nq  # one scale per coordinate
        assert spec.arms(p)[:2] == [1.0, 1.0] and all(arm > 0.0 for arm in spec.arms(p))
        assert vehicle.force_model.name == spec.default_preset
        assert set(spec.geometry_flags) <= {f.name for f in dataclasses.fields(spec.params)}
    with pytest.raises(ValueError, match=r"unknown vehicle '9dof'; valid: \['3dof', '5dof'\]"):
        gym.make("Maglev5DOF-v0", vehicle="9dof")
