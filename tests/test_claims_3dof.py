"""The paper's 3-DOF claims (a1-a4) with the shipped preset, as regressions.

Claims this model family cannot reproduce (README, "Known gaps") are strict xfails: if a change makes one
pass, the suite says so and the README must be updated.
"""

from __future__ import annotations

import json

import pytest

from maglev_env.analysis.claims_3dof import figure_runs, linear_claims, nonlinear_claims
from maglev_env.forces import data_file, load_preset

KNOWN_GAPS = {
    "a1.band": "band 23.5-30.5 mm vs the paper's 19-35 mm: conflicts with suppression at zeta = 0.05",
    "a1.modes": "the flutter mode is slip-dominated (roll share ~0.1)",
    "a4.modes": "the divergence mode is slip-dominated (roll share ~0.1)",
}

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def model():
    return load_preset("cai1995_3dof")


@pytest.fixture(scope="module")
def linear(model):
    return {c.id: c for c in linear_claims(model)}


@pytest.fixture(scope="module")
def nonlinear(model):
    return {c.id: c for c in nonlinear_claims(model, figure_runs(model))}


LINEAR_IDS = [
    "a1.band",
    "a1.stable_10mm",
    "a1.modes",
    "a3.zeta_0.01",
    "a3.zeta_0.02",
    "a3.zeta_0.05",
    "a3.zeta_0.10",
    "a4.g0_10mm",
    "a4.g0_15mm",
    "a4.g0_20mm",
    "a4.g0_25mm",
    "a4.modes",
    "a4.zeta_0.01",
    "a4.zeta_0.02",
    "a4.zeta_0.05",
    "a4.zeta_0.10",
]
NONLINEAR_IDS = [
    "a2.bounded_10mm",
    "a2.grows_25mm",
    "a2.growth_rate",
    "a3.rk4_zeta_0.01",
    "a3.rk4_zeta_0.02",
    "a3.rk4_zeta_0.05",
    "a3.rk4_zeta_0.10",
    "a4.rk4_g0",
    "a4.rk4_damping",
]


def _mark(claim_id: str):
    if claim_id in KNOWN_GAPS:
        return pytest.param(
            claim_id, marks=pytest.mark.xfail(reason=KNOWN_GAPS[claim_id], strict=True, raises=AssertionError)
        )
    return claim_id


@pytest.mark.parametrize("claim_id", [_mark(c) for c in LINEAR_IDS])
def test_linear_claim(linear, claim_id):
    claim = linear[claim_id]
    assert claim.passed, f"{claim_id}: expected {claim.expected}, observed {claim.observed}"


@pytest.mark.parametrize("claim_id", [_mark(c) for c in NONLINEAR_IDS])
def test_nonlinear_claim(nonlinear, claim_id):
    claim = nonlinear[claim_id]
    assert claim.passed, f"{claim_id}: expected {claim.expected}, observed {claim.observed}"


def test_heave_divergence_is_reported_as_not_reproduced(nonlinear):
    claim = nonlinear["a2.heave_divergence"]
    assert not claim.passed and not claim.required


def test_every_claim_is_checked(linear, nonlinear):
    assert set(linear) == set(LINEAR_IDS)
    assert set(nonlinear) == set(NONLINEAR_IDS) | {"a2.heave_divergence"}


def test_preset_records_the_margins_the_code_computes(linear, nonlinear):
    """The calibration record in the preset file is what the current code computes (no stale numbers)."""
    recorded = {
        c["id"]: c for c in json.loads(data_file("presets/cai1995_3dof.json").read_text())["calibration"]["claims"]
    }
    current = {**linear, **nonlinear}
    assert set(recorded) == set(current)
    for claim_id, claim in current.items():
        assert recorded[claim_id]["pass"] == claim.passed, claim_id
        assert recorded[claim_id]["margin"] == pytest.approx(claim.margin, rel=1e-6, abs=1e-9), claim_id
