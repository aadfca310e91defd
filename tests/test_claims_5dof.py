"""The paper's 5-DOF claims (b1-b3) with the shipped preset, as regressions (known gaps: strict xfail)."""

from __future__ import annotations

import json

import pytest

from maglev_env.analysis.claims_5dof import all_claims
from maglev_env.forces import data_file, load_preset

pytestmark = pytest.mark.slow

KNOWN_GAPS = {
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
def claims():
    return {c.id: c for c in all_claims(load_preset("cai1995_5dof"))}


def test_every_claim_is_checked(claims):
    assert list(claims) == IDS


@pytest.mark.parametrize(
    "claim_id",
    [
        pytest.param(c, marks=pytest.mark.xfail(reason=KNOWN_GAPS[c], strict=True)) if c in KNOWN_GAPS else c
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
