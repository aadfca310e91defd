"""Independent checks of maglev_env/data/image_l_corner.csv (perfect-conductor L-corner image forces).

The table comes from data/scripts/make_image_force_table.py (magpylib getFT, meshed magnet,
Richardson-extrapolated). These tests only read the CSV and compare it with
methods that do not use getFT:

* point-dipole images (analytic), with and without the leading finite-size term;
* the exact far-field integral of the dipole-dipole force over both magnets
  (Gauss-Legendre product rule, numpy only);
* the face-charge form of the force, F = (J / mu0) [int_top B dA - int_bottom B dA],
  with magpylib's exact cuboid B field and Gauss-Legendre rules on the two faces;
* prototype reference values, signs, monotonicity, conservativeness, file format.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import magpylib as magpy
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.interpolate import RectBivariateSpline

CSV_PATH = Path(__file__).resolve().parents[1] / "maglev_env" / "data" / "image_l_corner.csv"
HEADER = "h_m,g_m,lift_N,guidance_N"

DIM = np.array([0.0508, 0.0254, 0.00635])  # x, y, z, m
J_T = 1.2
MU0 = magpy.mu_0
MOMENT = J_T * DIM.prod() / MU0  # A m^2
# (y sign, z sign, polarization sign) of the floor, wall and corner images
IMAGES = ((1.0, -1.0, -1.0), (-1.0, 1.0, 1.0), (-1.0, -1.0, -1.0))

N_H, N_G = 159, 119  # 1..80 mm and 1..60 mm in 0.5 mm steps
STEP = 0.0005


@pytest.fixture(scope="module")
def table() -> dict[str, NDArray[np.float64]]:
    """The CSV as h axis, g axis and (n_h, n_g) lift and guidance arrays."""
    data = np.genfromtxt(CSV_PATH, delimiter=",", names=True, comments="#")
    return {
        "raw_h": data["h_m"],
        "raw_g": data["g_m"],
        "h": data["h_m"].reshape(N_H, N_G)[:, 0],
        "g": data["g_m"].reshape(N_H, N_G)[0],
        "lift": data["lift_N"].reshape(N_H, N_G),
        "guidance": data["guidance_N"].reshape(N_H, N_G),
    }


def centre(h: NDArray[np.float64], g: NDArray[np.float64]) -> NDArray[np.float64]:
    """Real-magnet centres (..., 3)."""
    h, g = np.broadcast_arrays(np.asarray(h, float), np.asarray(g, float))
    return np.stack([np.zeros_like(h), g + DIM[1] / 2, h + DIM[2] / 2], axis=-1)


def dipole_force(r: NDArray[np.float64], m1: NDArray[np.float64], m2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Force (..., 3) on point dipole m1 from point dipole m2, r = r1 - r2 (..., 3)."""
    dist = np.linalg.norm(r, axis=-1, keepdims=True)
    u = r / dist
    a = np.sum(m1 * u, axis=-1, keepdims=True)
    b = np.sum(m2 * u, axis=-1, keepdims=True)
    c = np.sum(m1 * m2, axis=-1, keepdims=True)
    return 3 * MU0 / (4 * np.pi * dist**4) * (a * m2 + b * m1 + c * u - 5 * a * b * u)


def point_dipole_terms(
    h: NDArray[np.float64], g: NDArray[np.float64], step: float = 1e-4
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Per image: point-dipole force and its leading finite-size correction.

    Writing each magnet as a cloud of dipoles with offsets d (real) and d' (image),
    the force is the mean of F(r + d - d'); to second order this is
    F(r) + sum_k (L_k^2 / 12) d^2F/dr_k^2, because each uniform cuboid has
    offset variance L_k^2 / 12 along side k (mirroring keeps it).
    """
    m_real = np.array([0.0, 0.0, MOMENT])
    pos = centre(h, g)
    terms = []
    for y_sign, z_sign, pol_sign in IMAGES:
        r = pos - pos * np.array([1.0, y_sign, z_sign])
        m_image = pol_sign * m_real
        force = dipole_force(r, m_real, m_image)
        correction = np.zeros_like(force)
        for k in range(3):
            dr = np.zeros(3)
            dr[k] = step
            second = dipole_force(r + dr, m_real, m_image) - 2 * force + dipole_force(r - dr, m_real, m_image)
            correction += DIM[k] ** 2 / 12 * second / step**2
        terms.append((force, correction))
    return terms


def dipole_cloud_force(h: float, g: float, nodes: tuple[int, int, int]) -> NDArray[np.float64]:
    """Exact far-field force (3,): dipole-dipole force integrated over both magnets.

    A uniformly magnetised body's external field is the superposition of its
    volume elements' dipole fields, so the double volume integral is exact; it is
    evaluated with a Gauss-Legendre product rule in each magnet.
    """
    rules = [np.polynomial.legendre.leggauss(n) for n in nodes]
    grids = np.meshgrid(*[x * DIM[i] / 2 for i, (x, _) in enumerate(rules)], indexing="ij")
    offsets = np.stack(grids, axis=-1).reshape(-1, 3)
    weights = np.einsum("i,j,k->ijk", *[w / 2 for _, w in rules]).ravel()  # sum 1
    m_real = np.array([0.0, 0.0, MOMENT])
    c_real = centre(np.array(h), np.array(g))
    total = np.zeros(3)
    for y_sign, z_sign, pol_sign in IMAGES:
        mirror = np.array([1.0, y_sign, z_sign])
        r = (c_real + offsets)[:, None, :] - (c_real * mirror + offsets * mirror)[None, :, :]
        pair = dipole_force(r, m_real, pol_sign * m_real)
        total += np.einsum("i,j,ijk->k", weights, weights, pair)
    return total


def gauss_panels(a: float, b: float, n_end: int = 3, order: int = 6) -> tuple[NDArray[np.float64], ...]:
    """Composite Gauss-Legendre nodes and weights on [a, b], panels graded to the ends."""
    widths = 1.6 ** np.arange(n_end)
    edges = np.r_[0.0, np.cumsum(widths / widths.sum() * 0.5)]
    edges = np.unique(np.r_[edges, 1.0 - edges])
    x, w = np.polynomial.legendre.leggauss(order)
    nodes = np.concatenate([lo + (hi - lo) * (x + 1) / 2 for lo, hi in itertools.pairwise(edges)])
    wts = np.concatenate([w * (hi - lo) / 2 for lo, hi in itertools.pairwise(edges)])
    return a + (b - a) * nodes, wts * (b - a)


def face_charge_force(h: float, g: float) -> NDArray[np.float64]:
    """Force (3,) from the face-charge form with magpylib's exact cuboid field.

    For magnetisation M z-hat, (M . grad) B = M dB/dz, so the volume integral
    reduces exactly to M times the difference of the image field integrated over
    the top and the bottom face of the magnet.
    """
    c_real = centre(np.array(h), np.array(g))
    xs, wx = gauss_panels(-DIM[0] / 2, DIM[0] / 2)
    ys, wy = gauss_panels(c_real[1] - DIM[1] / 2, c_real[1] + DIM[1] / 2)
    xx, yy = np.meshgrid(xs, ys, indexing="ij")
    weights = np.outer(wx, wy).ravel()
    sources = [
        magpy.magnet.Cuboid(
            dimension=DIM,
            polarization=(0.0, 0.0, pol_sign * J_T),
            position=c_real * np.array([1.0, y_sign, z_sign]),
        )
        for y_sign, z_sign, pol_sign in IMAGES
    ]
    total = np.zeros(3)
    for z_face, sign in ((c_real[2] + DIM[2] / 2, 1.0), (c_real[2] - DIM[2] / 2, -1.0)):
        points = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, z_face)])
        field = magpy.getB(sources, points, sumup=True)
        total += sign * weights @ field
    return total * J_T / MU0


# --- 5. format -------------------------------------------------------------------


def test_csv_format_and_grid(table: dict[str, NDArray[np.float64]]) -> None:
    lines = CSV_PATH.read_text(encoding="utf-8").splitlines()
    assert lines[0] == HEADER
    comments = [line for line in lines if line.startswith("#")]
    assert len(comments) >= 10
    assert all(line.startswith("# ") for line in comments)
    text = "\n".join(comments)
    for word in ("magpylib", "getFT", "50.8 x 25.4 x 6.35", "J = 1.2 T", "make_image_force_table.py"):
        assert word in text
    assert len(lines) - 1 - len(comments) == N_H * N_G
    np.testing.assert_allclose(table["h"], (np.arange(N_H) + 2) * STEP, rtol=0, atol=1e-12)
    np.testing.assert_allclose(table["g"], (np.arange(N_G) + 2) * STEP, rtol=0, atol=1e-12)
    # h-major: the full g axis for each h in turn
    np.testing.assert_array_equal(table["raw_h"], np.repeat(table["h"], N_G))
    np.testing.assert_array_equal(table["raw_g"], np.tile(table["g"], N_H))
    assert np.all(np.isfinite(table["lift"])) and np.all(np.isfinite(table["guidance"]))


# --- 1. far field ------------------------------------------------------------------


def test_point_dipole_floor_formula() -> None:
    """The dipole routine reproduces F = 3 mu0 m^2 / (2 pi (2 z_c)^4) for the floor image."""
    h = np.linspace(0.01, 0.08, 8)
    z_c = h + DIM[2] / 2
    force, _ = point_dipole_terms(h, np.full_like(h, 0.03))[0]
    np.testing.assert_allclose(force[:, 2], 3 * MU0 * MOMENT**2 / (2 * np.pi * (2 * z_c) ** 4), rtol=1e-12)
    np.testing.assert_allclose(force[:, :2], 0.0, atol=1e-15)


def test_far_field_point_dipole(table: dict[str, NDArray[np.float64]]) -> None:
    """h = 60..80 mm, g = 60 mm: point-dipole L corner (three images).

    Bare point dipoles overestimate the lift by ~9 % at 80 mm: the 50.8 mm magnet
    is not small against the 166 mm floor-image distance. The leading finite-size
    term (relative order eps = (L / d)^2) accounts for that; what remains is of
    order eps^2, so each image may miss by |dF_i|^2 / |F_i| (allowing a factor 2).
    """
    rows = table["h"] >= 0.06 - 1e-9
    h = table["h"][rows]
    lift = table["lift"][rows, -1]
    guidance = table["guidance"][rows, -1]
    assert table["g"][-1] == pytest.approx(0.06)
    terms = point_dipole_terms(h, np.full_like(h, 0.06))
    bare = sum(force for force, _ in terms)
    corrected = sum(force + corr for force, corr in terms)
    tolerance = 2 * sum(np.linalg.norm(corr, axis=-1) ** 2 / np.linalg.norm(force, axis=-1) for force, corr in terms)
    # the bare dipole result is approached from below as h grows, within 10 % at 80 mm
    deviation = lift / bare[:, 2] - 1
    assert np.all(deviation < 0) and np.all(np.diff(deviation) > 0)
    assert abs(deviation[-1]) < 0.10
    assert np.all(np.abs(lift - corrected[:, 2]) <= tolerance)
    assert np.all(np.abs(guidance - corrected[:, 1]) <= tolerance)
    assert abs(lift[-1] / corrected[-1, 2] - 1) < 0.015  # about 0.9 % at h = 80 mm


@pytest.mark.parametrize(
    ("h", "g"), [(0.08, 0.06), (0.06, 0.06), (0.04, 0.06), (0.04, 0.02), (0.02, 0.03), (0.08, 0.02)]
)
def test_far_field_dipole_cloud(table: dict[str, NDArray[np.float64]], h: float, g: float) -> None:
    """Exact finite-size far field (numpy only) agrees with the table to 2e-4.

    The quadrature error of the cloud is checked by node refinement (< 2e-5); the
    table's own error away from the smallest gaps is below ~5e-5.
    """
    i = int(np.argmin(np.abs(table["h"] - h)))
    j = int(np.argmin(np.abs(table["g"] - g)))
    fine = dipole_cloud_force(h, g, (8, 6, 2))
    coarse = dipole_cloud_force(h, g, (6, 4, 2))
    np.testing.assert_allclose(coarse[1:], fine[1:], rtol=2e-5)
    assert table["lift"][i, j] == pytest.approx(fine[2], rel=2e-4)
    assert table["guidance"][i, j] == pytest.approx(fine[1], rel=2e-4)


# --- independent near-field check -----------------------------------------------------


@pytest.mark.parametrize(
    ("h", "g"), [(0.001, 0.001), (0.001, 0.03), (0.003, 0.002), (0.005, 0.005), (0.01, 0.0125), (0.025, 0.025)]
)
def test_face_charge_cross_check(table: dict[str, NDArray[np.float64]], h: float, g: float) -> None:
    """Face-charge integral with magpylib getB (not getFT) agrees to 0.1 %.

    0.1 % is the convergence target of the table at the smallest gaps (its worst
    deviation, at h = g = 1 mm, is about 0.06 %).
    """
    i = int(np.argmin(np.abs(table["h"] - h)))
    j = int(np.argmin(np.abs(table["g"] - g)))
    force = face_charge_force(h, g)
    assert table["lift"][i, j] == pytest.approx(force[2], rel=1e-3)
    assert table["guidance"][i, j] == pytest.approx(force[1], rel=1e-3)


# --- 2. prototype reference values -------------------------------------------------


@pytest.mark.parametrize(
    ("quantity", "h", "g", "expected"),
    [
        ("lift", 0.010, 0.0127, 13.9),
        ("guidance", 0.010, 0.0127, 3.20),
        ("lift", 0.025, 0.0127, 1.94),
        ("guidance", 0.025, 0.025, 0.72),
        ("lift", 0.007, 0.025, 26.1),
    ],
)
def test_prototype_reference_values(
    table: dict[str, NDArray[np.float64]], quantity: str, h: float, g: float, expected: float
) -> None:
    """A separate prototype (same geometry, distributed magnet): agreement within 2 %.

    The prototype values are given to three digits; the table is within 1 % of all.
    """
    spline = RectBivariateSpline(table["h"], table["g"], table[quantity], kx=3, ky=3)
    assert float(spline(h, g)[0, 0]) == pytest.approx(expected, rel=0.02)


# --- 3. signs and monotonicity ---------------------------------------------------------


def test_signs_and_monotonicity(table: dict[str, NDArray[np.float64]]) -> None:
    lift, guidance, g = table["lift"], table["guidance"], table["g"]
    assert np.all(lift > 0)  # repelled by the floor
    assert np.all(np.diff(lift, axis=0) < 0)  # weaker with height, at every g
    assert np.all(guidance > 0)  # repelled by the wall
    far = g >= 0.003
    assert np.all(np.diff(guidance[:, far], axis=1) < 0)  # weaker with gap, at every h
    # magnitudes: ~120 N floor repulsion at 1 mm minus the corner image's pull
    assert 85 < lift[0, 0] < 95 and 115 < lift[0, -1] < 125


# --- 4. conservativeness ---------------------------------------------------------------


def test_conservative_cross_derivatives(table: dict[str, NDArray[np.float64]]) -> None:
    """d(lift)/dg = d(guidance)/dh = -d2U/dh dg for the image interaction energy U.

    np.gradient (second order) has a truncation error of order (step / scale)^2,
    about 1 % of the largest cross derivative at h, g >= 5 mm. Combining steps
    0.5 mm and 1 mm as (4 D(0.5) - D(1)) / 3 cancels it; what remains comes from
    the table's own error (< ~5e-5 relative and smooth), so 1e-4 of the largest
    value is a tight bound there, down to h, g = 3 mm.
    """
    h, g, lift, guidance = table["h"], table["g"], table["lift"], table["guidance"]

    def cross(step: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        sub = slice(None, None, step)
        return (
            np.gradient(lift[sub, sub], g[sub], axis=1),
            np.gradient(guidance[sub, sub], h[sub], axis=0),
        )

    def interior(hs: NDArray[np.float64], gs: NDArray[np.float64], lowest: float) -> NDArray[np.bool_]:
        mask = (hs[:, None] >= lowest - 1e-9) & (gs[None, :] >= lowest - 1e-9)
        mask[[0, -1], :] = False
        mask[:, [0, -1]] = False
        return mask

    dl_dg, dg_dh = cross(1)
    mask = interior(h, g, 0.005)
    scale = np.max(np.abs(dl_dg[mask]))
    assert scale > 100.0  # N/m: the check is not trivially satisfied
    assert np.max(np.abs(dl_dg - dg_dh)[mask]) < 0.02 * scale

    dl_dg_2, dg_dh_2 = cross(2)
    rich_l = (4 * dl_dg[::2, ::2] - dl_dg_2) / 3
    rich_g = (4 * dg_dh[::2, ::2] - dg_dh_2) / 3
    mask = interior(h[::2], g[::2], 0.003)
    scale = np.max(np.abs(rich_l[mask]))
    assert np.max(np.abs(rich_l - rich_g)[mask]) < 1e-4 * scale
