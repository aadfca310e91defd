"""Linearisation, eigenvalues and classification against systems with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from maglev_env.diagnostics import KINDS, analyse, classify, damp, linearize, mode_kinds, poles
from maglev_env.diagnostics.stability import reports_from_matrices
from maglev_env.diagnostics.sweeps import stability_map
from maglev_env.params import Vehicle3DOFParams
from maglev_env.physics import LinearSystem, build_vehicle_3dof
from maglev_env.units import MM


def second_order(k: np.ndarray, c: np.ndarray | None = None) -> np.ndarray:
    """A = [[0, I], [-K, -C]] for unit masses."""
    n = k.shape[0]
    c = np.zeros_like(k) if c is None else c
    return np.block([[np.zeros((n, n)), np.eye(n)], [-k, -c]])


def test_linearising_a_linear_system_returns_its_matrices():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 4, 4))
    b = rng.normal(size=(3, 4, 2))
    got_a, got_b = linearize(LinearSystem(a, b), rng.normal(size=(3, 4)), rng.normal(size=(3, 2)))
    assert got_a == pytest.approx(a, abs=1e-9)
    assert got_b == pytest.approx(b, abs=1e-9)


def test_circulatory_pair_flutters_with_the_hand_computed_eigenvalue():
    # K = [[k, q], [-q, k]]: s^2 = -k -/+ i q, so s = +-sqrt(-k + i q) etc.; for k = 4, q = 3:
    # -k + 3i = -4 + 3i = (1/sqrt2 + 3/sqrt2 i)^2 * ... exactly (0.5^(1/2) (1 + 3i))^2 = 0.5 (-8 + 6i) = -4 + 3i.
    a = second_order(np.array([[4.0, 3.0], [-3.0, 4.0]]))
    s = np.sort_complex(poles(a[np.newaxis])[0])
    root = np.sqrt(0.5) * (1 + 3j)
    expected = np.sort_complex(np.array([root, -root, np.conj(root), -np.conj(root)]))
    assert s == pytest.approx(expected, abs=1e-12)
    assert classify(s[np.newaxis])[0] == "flutter"
    wn, zeta, _ = damp(s[np.newaxis])
    assert wn[0] == pytest.approx(np.full(4, 5.0**0.5), abs=1e-12)  # |s|^2 = |−4+3i| = 5
    assert np.sort(zeta[0]) == pytest.approx(np.sort([-np.sqrt(0.1), -np.sqrt(0.1), np.sqrt(0.1), np.sqrt(0.1)]))


def test_negative_stiffness_diverges_and_damping_does_not_help():
    k = np.diag([-9.0, 4.0])
    for c in (0.0, 0.5, 3.0):
        s = poles(second_order(k, c * np.eye(2))[np.newaxis])
        assert classify(s)[0] == "divergence"
    # Undamped: s = +-3 exactly.
    s = poles(second_order(k)[np.newaxis])[0]
    assert max(s.real) == pytest.approx(3.0, abs=1e-12)


def test_neutral_and_damped_oscillators_are_stable():
    s_neutral = poles(second_order(np.diag([4.0, 9.0]))[np.newaxis])
    s_damped = poles(second_order(np.diag([4.0, 9.0]), 0.1 * np.eye(2))[np.newaxis])
    assert list(classify(np.vstack([s_neutral, s_damped]))) == ["stable", "stable"]
    assert KINDS[mode_kinds(s_neutral)[0, 0]] == "stable"


def test_mode_report_names_the_dominant_coordinates():
    k = np.array([[4.0, 0.0], [0.0, 25.0]])
    reports = reports_from_matrices(second_order(k)[np.newaxis], ("slip", "roll"), np.ones((1, 2)))
    modes = reports[0].modes
    assert [m.dominant for m in modes] == [["slip"], ["roll"]]
    assert [round(m.frequency_hz * 2 * np.pi, 12) for m in modes] == [2.0, 5.0]
    document = reports[0].to_dict()
    assert set(document) == {"classification", "spectral_abscissa", "modes"}
    assert set(document["modes"][0]) >= {"eigenvalue", "frequency_hz", "damping_ratio", "dominant", "kind"}


def test_stability_map_batched_equals_single_analyses(dipole_full):
    values = np.array([8.0, 15.0, 25.0, 33.0]) * MM
    base = Vehicle3DOFParams(zeta=0.01)
    smap = stability_map(base, "h0", values, dipole_full)
    for value, abscissa, kind in zip(values, smap.spectral_abscissa, smap.classification, strict=True):
        single = analyse(build_vehicle_3dof(base.replace(h0=value), dipole_full))[0]
        assert single.spectral_abscissa == pytest.approx(abscissa, rel=1e-9, abs=1e-12)
        assert single.classification == kind


def test_stability_map_rejects_unknown_parameters(dipole_full):
    with pytest.raises(ValueError, match="cannot sweep 'banana'; sweepable parameters:"):
        stability_map(Vehicle3DOFParams(), "banana", [1.0], dipole_full)
    with pytest.raises(ValueError, match="h0"):
        stability_map(Vehicle3DOFParams(), "h0", [-1.0], dipole_full)


def test_batched_helpers_of_the_stability_maps_equal_the_plain_ones():
    """The threaded eig, the input-free state matrix and the fast grid points give exactly what numpy's
    eig, linearize's A and dataclasses.replace give."""
    import dataclasses

    from maglev_env.diagnostics.stability import PARALLEL_EIG, eig
    from maglev_env.params import ParameterError, Vehicle5DOFParams, grid_points
    from maglev_env.physics import build_vehicle_5dof
    from maglev_env.physics.linearize import linearize, state_matrix

    a = np.random.default_rng(3).normal(size=(PARALLEL_EIG + 7, 6, 6))
    for got, expected in zip(eig(a), np.linalg.eig(a), strict=True):
        np.testing.assert_array_equal(got, expected)
    vehicle = build_vehicle_5dof([Vehicle5DOFParams(zc=zc) for zc in (0.0, 0.003)])
    x0 = np.random.default_rng(4).normal(0.0, 1e-4, (2, 10))
    np.testing.assert_array_equal(state_matrix(vehicle, x0), linearize(vehicle, x0)[0])
    base = Vehicle5DOFParams(zeta=0.01)
    points = np.array([[0.01, 0.012], [0.02, 0.011]])
    expected = [dataclasses.replace(base, z0=z0, y0=y0) for z0, y0 in points]
    assert grid_points(base, ["z0", "y0"], points) == expected
    with pytest.raises(ParameterError, match=r"z0 = -1\.0 m is out of range"):
        grid_points(base, ["z0"], np.array([[-1.0]]))
    with pytest.raises(ValueError, match="unknown parameters"):
        grid_points(base, ["colour"], np.array([[1.0]]))
