"""Frames: the drawn gaps against the vehicle's own gaps, the chart's traces against its grid, the gap and actuator
bars, the failure banner, a frame depending on its inputs alone, and the human window showing the same frames."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("PIL")

from maglev_env.envs.render import (
    EXAGGERATION,
    FAILURE_TEXT,
    FRAME_SHAPE,
    GAP_FILL,
    LOW_FILL,
    PANELS,
    TRACE_COLOURS,
    Renderer,
)
from maglev_env.params import Vehicle3DOFParams
from maglev_env.state import DOF_3DOF

IDS = {"3dof": "Maglev3DOF-v0", "5dof": "Maglev5DOF-v0"}
TOLERANCE_PX = 2.0
"""Edges blend over a pixel after the reduction; a drawn gap is read to within this."""


@pytest.fixture(scope="module", params=sorted(IDS))
def env(request):
    env = gym.make(IDS[request.param], render_mode="rgb_array").unwrapped
    yield env
    env.close()


def _at(env, scaled_offset) -> tuple[np.ndarray, np.ndarray]:
    """Reset to displacements given in scaled units; the frame and the vehicle's gaps ``(2, n_magnets)``."""
    offset = np.zeros(env.vehicle.nx)
    offset[: env.vehicle.nq] = np.asarray(scaled_offset) * env.scales.displacement[0]
    env.reset(seed=0, options={"state": offset})
    h, g, _, _ = env.vehicle.gaps(env._x)
    return env.render(), np.vstack([h, g])


def _red(pixels: np.ndarray) -> np.ndarray:
    rgb = pixels.astype(int)
    return (rgb[..., 0] - rgb[..., 1] > 60) & (rgb[..., 0] - rgb[..., 2] > 60)


def _grey(pixels: np.ndarray) -> np.ndarray:
    rgb = pixels.astype(int)
    neutral = (np.abs(rgb[..., 0] - rgb[..., 1]) < 8) & (np.abs(rgb[..., 1] - rgb[..., 2]) < 8)
    return neutral & (rgb[..., 0] > 100) & (rgb[..., 0] < 215)


def _body(pixels: np.ndarray) -> np.ndarray:
    return np.abs(pixels.astype(int) - (178, 207, 231)).sum(axis=2) < 30


def _clusters(columns: np.ndarray, n: int) -> list[np.ndarray]:
    """Split sorted column indices into ``n`` runs at the ``n - 1`` widest jumps."""
    cuts = np.sort(np.argsort(np.diff(columns))[len(columns) - n :] + 1) if n > 1 else []
    return np.split(columns, cuts)


def _drawn_vertical_gaps(frame: np.ndarray, panel: str, n: int) -> list[float]:
    """Pixels between each magnet's bottom and the floor below it, at the magnet's middle column, left to right."""
    x0, x1 = PANELS[panel]
    view = frame[:, x0:x1]
    magnet, guideway = _red(view), _grey(view)
    gaps = []
    for cluster in _clusters(np.flatnonzero(magnet.any(axis=0)), n):
        column = round(cluster.mean())
        bottom = np.flatnonzero(magnet[:, column]).max()
        floor = bottom + 1 + np.argmax(guideway[bottom + 1 :, column])
        gaps.append(float(floor - bottom - 1))
    return gaps


def _drawn_lateral_gaps(frame: np.ndarray) -> list[float]:
    """Pixels between each front-view magnet's outer face and its wall, at the magnet's middle row (left, right)."""
    x0, x1 = PANELS["front"]
    view = frame[:, x0:x1]
    magnet, guideway = _red(view), _grey(view)
    gaps = []
    for cluster, outward in zip(_clusters(np.flatnonzero(magnet.any(axis=0)), 2), (-1, 1), strict=True):
        row = round(np.flatnonzero(magnet[:, cluster].any(axis=1)).mean())
        red = cluster[magnet[row, cluster]]
        if outward < 0:
            face = red.min()
            wall = face - 1 - np.argmax(guideway[row, face - 1 :: -1])
            gaps.append(float(face - wall - 1))
        else:
            face = red.max()
            wall = face + 1 + np.argmax(guideway[row, face + 1 :])
            gaps.append(float(wall - face - 1))
    return gaps


# heave, slip, roll (, pitch, yaw) in scaled units: 3-DOF heave is up, 5-DOF heave down and roll right side down.
FRONT_STATES = {
    "3dof": [(0.2, -0.15, 0.1), (-0.2, 0.2, -0.12)],
    "5dof": [(0.2, -0.15, 0.1, 0, 0), (-0.2, 0.2, -0.12, 0, 0)],
}


@pytest.mark.parametrize("case", [0, 1])
def test_the_front_view_draws_the_vehicles_gaps_four_times_larger(env, case):
    frame, gaps = _at(env, FRONT_STATES[env.vehicle_name][case])
    assert frame.shape == FRAME_SHAPE and frame.dtype == np.uint8
    per_metre = env._renderer.pixels_per_metre * EXAGGERATION
    # Without pitch and yaw the rear magnets stand behind the front ones: the front pair is magnets 0 and 1.
    expected_vertical, expected_lateral = gaps[0, :2] * per_metre, gaps[1, :2] * per_metre
    assert abs(expected_vertical[0] - expected_vertical[1]) > 4 * TOLERANCE_PX  # (the roll shows)
    np.testing.assert_allclose(_drawn_vertical_gaps(frame, "front", 2), expected_vertical, atol=TOLERANCE_PX)
    np.testing.assert_allclose(_drawn_lateral_gaps(frame), expected_lateral, atol=TOLERANCE_PX)


def test_the_side_view_draws_heave_and_pitch_as_gaps(env):
    if env.vehicle_name == "3dof":
        frame, gaps = _at(env, (0.25, 0.0, 0.0))
        expected = [gaps[0, 0]]
    else:  # nose up: the front magnets (drawn on the right, x forward) rise
        frame, gaps = _at(env, (0.1, 0.0, 0.0, 0.15, 0.0))
        expected = [gaps[0, 2], gaps[0, 0]]  # rear-left, front-left
        assert gaps[0, 0] - gaps[0, 2] > 0.25 * env.params.z0
    per_metre = env._renderer.pixels_per_metre * EXAGGERATION
    drawn = _drawn_vertical_gaps(frame, "side", len(expected))
    np.testing.assert_allclose(drawn, np.array(expected) * per_metre, atol=TOLERANCE_PX)


def _renderer(mode: str = "rgb_array", params=None) -> Renderer:
    return Renderer(mode, "3dof", params or Vehicle3DOFParams(), DOF_3DOF)


def _history(values=(0.0, 0.0, 0.0), seconds: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(seconds / 0.01) + 1) * 0.01
    return t, np.tile(np.asarray(values, dtype=float), (len(t), 1))


def _draw(renderer: Renderer, q=(0.0, 0.0, 0.0), values=(0.0, 0.0, 0.0), **extras) -> np.ndarray:
    t, scaled = _history(values)
    return renderer.frame(np.asarray(q, dtype=float), t, scaled * 0.01, scaled, float(t[-1]), **extras)


def _chart_interior(frame: np.ndarray) -> np.ndarray:
    x0, x1 = PANELS["chart"]
    return frame[50:280, x0 + 60 : x1 - 30]  # (inside the axes, clear of the legend and the tick labels)


def test_the_chart_draws_each_trace_on_the_gridline_of_its_value():
    renderer = _renderer()
    t = np.array([0.0])
    empty = _chart_interior(renderer.frame(np.zeros(3), t, np.zeros((1, 3)), np.zeros((1, 3)), 0.0)).astype(int)
    grey_rows = np.flatnonzero(np.all((empty > 150) & (empty < 250), axis=(1, 2)))
    zero_row = np.flatnonzero(np.all(empty < 60, axis=(1, 2)))
    assert len(grey_rows) and len(zero_row)
    upper, lower = grey_rows[grey_rows < zero_row[0]], grey_rows[grey_rows > zero_row[-1]]
    chart = _chart_interior(_draw(renderer, values=(0.5, -0.5, 0.0))).astype(int)
    for colour, gridline in ((TRACE_COLOURS[0], upper), (TRACE_COLOURS[1], lower), (TRACE_COLOURS[2], zero_row)):
        rows = np.flatnonzero((np.abs(chart - colour).sum(axis=2) < 60).any(axis=1))
        assert len(rows) and np.abs(np.median(rows) - np.mean(gridline)) <= 1.0, (colour, rows, gridline)


def _bar_fill(frame: np.ndarray, row: int, column: int, width: int, colour) -> np.ndarray:
    """Columns (from the bar's left end) of ``colour`` along the bar's bottom pixel row (below its text)."""
    line = frame[row, column : column + width].astype(int)
    return np.flatnonzero(np.abs(line - colour).sum(axis=1) < 30)


def test_gap_bars_grow_with_the_gap_and_turn_red_below_half_the_design_gap():
    renderer = _renderer()
    p = renderer.params
    layout = renderer._gauge_geometry()
    top, row, width = layout["gap_top"], layout["row"], layout["width"]
    (vertical, lateral) = layout["col"]
    gaps = np.array([[1.5 * p.h0, 0.3 * p.h0], [p.g0, 0.75 * p.g0]])
    frame = _draw(renderer, gaps=gaps)
    bottom = [top + i * row + row - 3 for i in range(2)]
    for column, magnet, fraction, colour in (
        (vertical, 0, 0.75, GAP_FILL),
        (vertical, 1, 0.15, LOW_FILL),
        (lateral, 0, 0.5, GAP_FILL),
        (lateral, 1, 0.375, GAP_FILL),
    ):
        filled = _bar_fill(frame, bottom[magnet], column, width, colour)
        assert filled.min() <= 1 and abs(filled.max() + 1 - fraction * width) <= 1.5, (magnet, filled)
    without = _draw(renderer)
    assert not any(len(_bar_fill(without, y, c, width, GAP_FILL)) for y in bottom for c in (vertical, lateral))


def test_force_bars_fill_from_the_middle_toward_the_sign_of_the_force():
    renderer = _renderer()
    layout = renderer._gauge_geometry()
    row, width = layout["row"], layout["width"]
    force_top = layout["gap_top"] + 2 * row + 36
    forces = np.array([0.5, -1.0, 0.25, -2.0])  # lift L, lift R, guidance L, guidance R (beyond full scale: full)
    frame = _draw(renderer, forces=forces)
    orange = (253, 174, 107)
    for k, expected in enumerate((0.5, -1.0, 0.25, -1.0)):
        column = layout["col"][k // 2]
        filled = _bar_fill(frame, force_top + (k % 2) * row + row - 3, column, width, orange)
        middle = width / 2  # (the zero mark)
        if expected > 0:
            assert filled.min() >= middle - 1 and abs(filled.max() + 1 - (middle + expected * middle)) <= 1.5, k
        else:
            assert filled.max() <= middle + 1 and abs(filled.min() - (middle + expected * middle)) <= 1.5, k


def test_the_banner_shows_a_failure_and_changes_nothing_else():
    renderer = _renderer()
    calm = _draw(renderer, q=(0.002, 0.0, 0.0))
    failed = {name: _draw(renderer, q=(0.002, 0.0, 0.0), failure=name) for name in FAILURE_TEXT}
    for name, frame in failed.items():
        band = frame[:24].astype(int)
        assert np.mean((band[..., 0] > 150) & (band[..., 1] < 60)) > 0.8, name  # red across the top
        np.testing.assert_array_equal(frame[24:], calm[24:])
    assert np.all(calm[0] == 255)
    assert not np.array_equal(failed["contact"], failed["envelope"])  # (each says what failed)


def test_a_frame_depends_on_its_inputs_alone():
    renderer = _renderer()
    first = _draw(renderer, q=(0.003, -0.002, 0.01), values=(0.1, -0.2, 0.3))
    moved = _draw(renderer, q=(-0.004, 0.002, -0.02), values=(-0.3, 0.2, 0.1), failure="contact")
    again = _draw(renderer, q=(0.003, -0.002, 0.01), values=(0.1, -0.2, 0.3))
    assert not np.array_equal(first, moved)
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(_draw(_renderer(), q=(0.003, -0.002, 0.01), values=(0.1, -0.2, 0.3)), first)


def test_new_params_redraw_the_guideway():
    renderer = _renderer()
    before = _draw(renderer)
    other = Vehicle3DOFParams(h0=0.02, g0=0.015)
    renderer.params = other  # (as the env sets it for a new operating point)
    after = _draw(renderer)
    assert not np.array_equal(before, after)
    np.testing.assert_array_equal(after, _draw(_renderer(params=other)))


def test_human_mode_shows_the_same_frames_in_one_window():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    human, rgb = _renderer("human"), _renderer()
    for q in ((0.0, 0.0, 0.0), (0.004, 0.001, -0.01)):
        assert _draw(human, q=q) is None
        np.testing.assert_array_equal(np.asarray(human._window[2].get_array()), _draw(rgb, q=q))
    figure = human._window[1]
    assert plt.fignum_exists(figure.number)
    human.close()
    assert not plt.fignum_exists(figure.number) and human._window is None


@pytest.mark.parametrize(
    ("extras", "message"),
    [
        ({"gaps": np.zeros((2, 4))}, r"gaps must have shape \(2, 2\) .* got \(2, 4\)"),
        ({"forces": np.zeros(5)}, r"forces must have shape \(4,\) .* or \(3,\) .* got \(5,\)"),
        ({"failure": "crash"}, r"failure 'crash' is not one of \['contact', 'left_force_map', 'non-finite state'"),
    ],
)
def test_bad_indicator_values_are_refused(extras, message):
    with pytest.raises(ValueError, match=message):
        _draw(_renderer(), **extras)


def test_generalised_forces_get_one_bar_per_degree_of_freedom():
    renderer = _renderer()
    per_dof = _draw(renderer, forces=np.array([0.5, 0.0, -0.5]))
    per_magnet = _draw(renderer, forces=np.array([0.5, 0.0, -0.5, 0.0]))
    x0, x1 = PANELS["gauges"]
    assert not np.array_equal(per_dof[:, x0:x1], per_magnet[:, x0:x1])
    np.testing.assert_array_equal(per_dof[:, :x0], per_magnet[:, :x0])


def test_the_front_view_stays_in_its_panel_and_a_state_that_is_not_finite_is_not_drawn():
    renderer = _renderer()
    front, rest = slice(0, PANELS["front"][1]), _draw(renderer)
    far = _draw(renderer, q=(0.0, 0.07, 0.3))  # (slip and roll that carry the body over the side view's panel)
    assert _body(far[:, PANELS["front"][1] - 3 : PANELS["front"][1]]).any()  # (the body reaches the panel's edge)
    np.testing.assert_array_equal(far[:, PANELS["side"][0] :], rest[:, PANELS["side"][0] :])
    lost = _draw(renderer, q=(np.nan, 0.0, 0.0), values=(np.nan, np.nan, np.nan), failure="non-finite state")
    assert not _body(lost[:, front]).any() and not _red(lost[24:, front]).any() and _grey(lost[:, front]).any()
    chart = _chart_interior(lost).astype(int)
    assert not any((np.abs(chart - colour).sum(axis=2) < 60).any() for colour in TRACE_COLOURS[:3])


def test_the_env_draws_its_failure_and_its_actuators():
    """``env.render`` passes the episode's failure (a red banner until the next reset) and the actuator forces
    (a frame with commands differs from one without, at the same state)."""
    import gymnasium as gym

    from maglev_env.envs.render import BANNER_HEIGHT

    env = gym.make("Maglev5DOF-v0", render_mode="rgb_array")
    env.reset(seed=0)
    red = np.array([190, 20, 20])

    def banner(frame: np.ndarray) -> bool:
        return bool((frame[2, 2] == red).all() and (frame[BANNER_HEIGHT - 3, -3] == red).all())

    assert not banner(env.render())
    terminated = False
    while not terminated:
        _, _, terminated, truncated, info = env.step(np.zeros(8, np.float32))
        assert not truncated
    assert info["failure"] is not None and banner(env.render())
    env.reset(seed=0)
    assert not banner(env.render())
    still = env.render()
    unwrapped = env.unwrapped
    unwrapped._buffers.force[0] = 0.5 * unwrapped.task.force_scale[0]  # (the same state, other forces)
    assert (env.render() != still).any()
