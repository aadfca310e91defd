"""What a time history says (maglev_env.analysis.response): roles, linear range, saturation, trends.

Synthetic records with known rates, so each rule is checked against a number fixed in advance.
"""

from __future__ import annotations

import numpy as np
import pytest

from maglev_env.analysis.response import (
    DRIVEN_EXCESS,
    LINEAR_TOLERANCE,
    MIN_FIT_S,
    MOTION_FLOOR,
    RUNAWAY_RATE,
    coordinate_roles,
    envelope_amplitudes,
    linear_prediction,
    run_response,
)

T = np.arange(0.0, 5.0 + 1e-9, 1e-3)
OMEGA = 2 * np.pi * 5.0
SIGMA = 2.0


def test_linear_prediction_is_the_matrix_exponential():
    """x'' = -w^2 x from (1, 0): cos(w t), -w sin(w t), to the integrator's tolerance."""
    a = np.array([[0.0, 1.0], [-(OMEGA**2), 0.0]])
    x = linear_prediction(a, np.array([1.0, 0.0]), T)
    assert x.shape == (T.size, 2)
    np.testing.assert_allclose(x[:, 0], np.cos(OMEGA * T), atol=1e-9)
    np.testing.assert_allclose(x[:, 1], -OMEGA * np.sin(OMEGA * T), atol=1e-7)


def test_a_coordinate_driven_at_second_order_is_labelled_not_given_the_modes_rate():
    """Slip flutters at sigma from a kick; heave, at rest at t = 0, follows slip^2: it grows at 2 sigma, faster
    than any eigenvalue, so it is ``driven`` and the overall trend comes from slip."""
    slip = 1e-5 * np.exp(SIGMA * T) * np.cos(OMEGA * T)
    heave = 50.0 * slip**2  # 5 % of slip at the end: above the motion floor
    q = np.stack([heave, slip], axis=1)
    response = run_response(T, q, np.ones(2), limit=np.inf, spectral_abscissa=SIGMA)
    heave_r, slip_r = response.dofs
    assert slip_r.role == "excited" and slip_r.trend == "grows"
    assert slip_r.growth_rate == pytest.approx(SIGMA, rel=0.02)
    assert heave_r.growth_rate == pytest.approx(2 * SIGMA, rel=0.02)  # what the fit sees: the second order
    assert heave_r.role == "driven" and heave_r.trend == "driven"
    assert heave_r.to_dict("heave")["driven"] is True and slip_r.to_dict("slip")["driven"] is False
    assert response.trend == "grows"
    # Without the spectrum nothing can be called driven: the rate is then taken at face value.
    assert run_response(T, q, np.ones(2), limit=np.inf).dofs[0].trend == "grows"


def test_a_coordinate_set_moving_at_the_modes_rate_is_coupled_not_driven():
    slip = 1e-5 * np.exp(SIGMA * T) * np.cos(OMEGA * T)
    roll = 0.1 * 1e-5 * np.exp(SIGMA * T) * np.sin(OMEGA * T)  # at rest at t = 0, linear in the same mode
    response = run_response(T, np.stack([slip, roll], axis=1), np.ones(2), limit=np.inf, spectral_abscissa=SIGMA)
    assert [d.role for d in response.dofs] == ["excited", "coupled"]
    assert [d.trend for d in response.dofs] == ["grows", "grows"]


def test_a_motion_below_the_floor_is_not_growing():
    """A stable vehicle: slip decays; heave, a millionth of slip, creeps up. The run decays."""
    slip = 1e-5 * np.exp(-0.2 * T) * np.cos(OMEGA * T)
    heave = 1e-11 * np.exp(1.0 * T) * np.cos(3 * OMEGA * T)
    response = run_response(T, np.stack([heave, slip], axis=1), np.ones(2), limit=np.inf, spectral_abscissa=-0.2)
    assert response.dofs[0].role == "negligible" and response.dofs[0].trend == "negligible"
    assert response.dofs[0].growth_rate > RUNAWAY_RATE  # it does creep up, but is too small to judge
    assert response.trend == "decays"


def test_roles_at_their_thresholds():
    floor = MOTION_FLOOR
    assert coordinate_roles([1.0, 0.0], [1.0, 1.0001 * floor], [0.0, 0.0]) == ["excited", "coupled"]
    assert coordinate_roles([1.0, 0.0], [1.0, 0.9999 * floor], [0.0, 0.0]) == ["excited", "negligible"]
    ceiling = SIGMA * (1 + DRIVEN_EXCESS)
    assert coordinate_roles([1.0, 0.0], [1.0, 0.5], [SIGMA, 0.999 * ceiling], SIGMA) == ["excited", "coupled"]
    assert coordinate_roles([1.0, 0.0], [1.0, 0.5], [SIGMA, 1.001 * ceiling], SIGMA) == ["excited", "driven"]
    # A kicked coordinate is never driven, whatever its rate.
    assert coordinate_roles([1.0, 0.5], [1.0, 0.5], [SIGMA, 10 * SIGMA], SIGMA) == ["excited", "excited"]
    # Near a zero abscissa the excess is at least RUNAWAY_RATE.
    assert coordinate_roles([1.0, 0.0], [1.0, 0.5], [0.0, 0.99 * RUNAWAY_RATE], 0.0)[1] == "coupled"


def _saturating(t: np.ndarray, a0: float, ceiling: float) -> np.ndarray:
    """A flutter that grows at SIGMA from a0 and saturates at ``ceiling``: envelope a0 g / (1 + x^4)^(1/4),
    g = e^(SIGMA t), x = (a0 / ceiling)(g - 1)."""
    growth = np.exp(SIGMA * t)
    x = (a0 / ceiling) * (growth - 1.0)
    return a0 * growth / (1.0 + x**4) ** 0.25 * np.cos(OMEGA * t)


def test_a_run_that_saturates_is_judged_on_its_linear_range_and_says_so():
    """A kick that grows 8x and saturates (never 10x its start): the linear range is where the run follows
    the linear prediction; there it grows at SIGMA. Judged on the whole record it would be 'bounded'."""
    a0, ceiling = 1e-4, 8e-4
    q = _saturating(T, a0, ceiling)[:, np.newaxis]
    q_linear = (a0 * np.exp(SIGMA * T) * np.cos(OMEGA * T))[:, np.newaxis]
    response = run_response(T, q, np.ones(1), q_linear=q_linear, spectral_abscissa=SIGMA)
    # The envelope falls LINEAR_TOLERANCE below the exponential where (1 + x^4)^(1/4) = 1 + LINEAR_TOLERANCE.
    x = ((1.0 + LINEAR_TOLERANCE) ** 4 - 1.0) ** 0.25
    expected_end = np.log(1.0 + x * ceiling / a0) / SIGMA  # 1.01 s; the crossing shows at a peak of |cos|
    assert response.saturated
    assert expected_end - 0.02 <= response.linear_range_end_s <= expected_end + 0.1
    assert response.fit_window_s == pytest.approx((0.5 * response.linear_range_end_s, response.linear_range_end_s))
    assert response.trend == "grows" and response.dofs[0].growth_rate == pytest.approx(SIGMA, rel=0.1)
    assert response.to_dict() == {
        "trend": "grows",
        "saturated": True,
        "linear_range_end_s": response.linear_range_end_s,
        "fit_window_s": list(response.fit_window_s),
    }
    # Without the prediction (the 10x rule) the run never leaves its 'linear range' and reads as bounded.
    assert run_response(T, q, np.ones(1)).trend == "bounded"


def test_a_kick_already_beyond_the_linear_range_is_judged_on_the_whole_run():
    """Started at the limit cycle: the linear prediction departs at once (shorter than MIN_FIT_S), the rates
    are the whole record's, and a limit cycle is bounded."""
    q = (8e-4 * np.cos(OMEGA * T))[:, np.newaxis]
    q_linear = (8e-4 * np.exp(SIGMA * T) * np.cos(OMEGA * T))[:, np.newaxis]
    response = run_response(T, q, np.ones(1), q_linear=q_linear, spectral_abscissa=SIGMA)
    assert response.saturated and response.linear_range_end_s < MIN_FIT_S
    assert response.fit_window_s == pytest.approx((2.5, 5.0))
    assert response.trend == "bounded"


def test_a_run_that_stops_at_an_event_is_judged_up_to_it():
    q = (1e-5 * np.exp(SIGMA * T) * np.cos(OMEGA * T))[:, np.newaxis]
    frozen = q.copy()
    frozen[T > 3.0] = q[T <= 3.0][-1]  # the state is frozen after the event
    response = run_response(T, frozen, np.ones(1), limit=np.inf, event_time=3.0)
    assert response.linear_range_end_s == pytest.approx(3.0)
    assert response.dofs[0].peak_last_second == pytest.approx(np.abs(q[(T >= 2.0) & (T <= 3.0)]).max())
    assert response.dofs[0].growth_rate == pytest.approx(SIGMA, rel=0.02)


def test_envelope_amplitude_reproduces_the_exponential():
    q = np.stack([3e-6 * np.exp(SIGMA * T) * np.cos(OMEGA * T), -2e-6 * np.exp(SIGMA * T)], axis=1)
    amplitude = envelope_amplitudes(T, q, SIGMA, (1.0, 2.0), ["excited", "excited"])
    assert amplitude == pytest.approx([3e-6, 2e-6], rel=1e-3)
    signed = envelope_amplitudes(T, q, SIGMA, (1.0, 2.0), ["excited", "driven"], signed=True)
    assert signed[0] == pytest.approx(3e-6, rel=1e-3) and np.isnan(signed[1])
