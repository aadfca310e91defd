"""The paper's 5-DOF claims (b1-b3) with the shipped preset, as regressions (known gaps: strict xfail)."""

from __future__ import annotations

import json

import pytest

from maglev_env.analysis.claims_5dof import all_claims, check_b2, figure_runs, motions, operating_point, reports
from maglev_env.forces import data_file, load_preset
from maglev_env.units import MM

pytestmark = pytest.mark.slow

KNOWN_GAPS = {
    "b1.rk4_fig9_zeta_0.01": "from heave and roll, pitch moves 0.65 % of the largest motion (the 1 % rule of b3)",
    "b1.rk4_fig10_zeta_0.01": "from slip, heave and pitch move 0.34 % and 0.04 % of roll (the 1 % rule of b3)",
    "b3.slip": "at z_c = 0 the corner image's dF_L/dg = dF_G/dh couples slip to the faster-growing roll mode",
    "b3.roll": "drag proportional to lift turns a roll into a yaw moment (differential drag), ~18 % of roll",
}
IDS = [
    "b1.flutter_0.01",
    "b1.stable_0.05",
    "b1.rk4_fig9_zeta_0.01",
    "b1.rk4_fig9_zeta_0.05",
    "b1.rk4_fig10_zeta_0.01",
    "b1.rk4_fig10_zeta_0.05",
    "b2.modes",
    "b2.rk4",
    "b3.heave",
    "b3.slip",
    "b3.roll",
    "b3.modes",
    "b.growth_rate",
]


@pytest.fixture(scope="module")
def model():
    return load_preset("cai1995_5dof")


@pytest.fixture(scope="module")
def runs(model):
    return figure_runs(model)


@pytest.fixture(scope="module")
def claims(model, runs):
    return {c.id: c for c in all_claims(model, runs)}


def test_every_claim_is_checked(claims):
    assert list(claims) == IDS


@pytest.mark.parametrize(
    "claim_id",
    [
        pytest.param(c, marks=pytest.mark.xfail(reason=KNOWN_GAPS[c], strict=True, raises=AssertionError))
        if c in KNOWN_GAPS
        else c
        for c in IDS
    ],
)
def test_claim(claims, claim_id):
    claim = claims[claim_id]
    assert claim.passed, f"{claim_id}: expected {claim.expected}, observed {claim.observed}"


def test_preset_records_the_margins_the_code_computes(claims):
    document = json.loads(data_file("presets/cai1995_5dof.json").read_text())
    recorded = {c["id"]: c for c in document["calibration"]["claims"]}
    assert set(recorded) == set(claims)
    for claim_id, claim in claims.items():
        assert recorded[claim_id]["pass"] == claim.passed, claim_id
        assert recorded[claim_id]["margin"] == pytest.approx(claim.margin, rel=1e-6, abs=1e-9), claim_id


def test_b2_heave_roll_pitch_are_not_called_flutter(model, runs):
    """At z0 = 25 mm the slip-yaw flutter pumps heave and pitch from rest at second order: they grow at about
    twice its rate (the signature of a quadratic drive) and stay below 1 % of slip; none of heave, roll and
    pitch is called flutter."""
    (r25,) = reports(model, [operating_point(z0=25 * MM, zeta=0.05)])
    m = motions(runs["fig11"], 1, r25.spectral_abscissa)
    assert [m.trends[k] for k in (1, 4)] == ["grows", "grows"]
    assert all(m.trends[k] != "grows" for k in (0, 2, 3))
    assert m.rates[0] == pytest.approx(2 * r25.spectral_abscissa, rel=0.1)
    assert m.rates[3] == pytest.approx(2 * r25.spectral_abscissa, rel=0.1)


def test_b2_fails_if_heave_flutters_with_the_mode(model, runs):
    """b2.rk4 asks more than slip and yaw growing: a heave that grew with them (at the mode's rate, 10 % of
    slip) would make it fail."""
    fig11 = runs["fig11"]
    q = fig11.q.copy()
    q[:, 1, 0] = 0.1 * q[:, 1, 1]
    tampered = {**runs, "fig11": type(fig11)(fig11.t, q, fig11.q_si, fig11.labels, fig11.event_time, fig11.events)}
    rk4 = {c.id: c for c in check_b2(model, tampered)}["b2.rk4"]
    assert not rk4.passed, rk4.observed
