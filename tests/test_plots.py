"""Figures say what happened: lines end at an event, eigenvalues are marked by kind and coloured by their
dominant coordinate, Fig. 3 separates its curves, titles carry the operating point, every axis its unit.

The figures are captured before they are saved (``save_atomic`` is replaced), and their artists inspected.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from maglev_env.analysis import plots, reproduce
from maglev_env.cli import main
from maglev_env.units import MM

pytest.importorskip("matplotlib")


@pytest.fixture
def captured(monkeypatch):
    """The figures the plot functions would save, by file name."""
    figures: dict[str, object] = {}

    def keep(fig, path):
        figures[Path(path).name] = fig
        return Path(path)

    monkeypatch.setattr(plots, "save_atomic", keep)
    monkeypatch.setattr(reproduce, "save_atomic", keep)
    return figures


def _lines(ax, gid: str):
    return [line for line in ax.get_lines() if line.get_gid() == gid]


def _every_axis_has_a_unit(fig) -> None:
    for ax in fig.axes:
        assert "(" in ax.get_ylabel() and ax.get_ylabel().endswith(")"), ax.get_ylabel()
    assert "(" in fig.axes[-1].get_xlabel(), fig.axes[-1].get_xlabel()


def test_time_histories_end_at_the_event_and_mark_it(captured):
    t = np.arange(0.0, 5.0 + 1e-9, 0.01)
    q = np.stack([np.sin(t), 1e-3 * t], axis=1)
    q[t > 2.0] = q[t <= 2.0][-1]  # a run frozen after its contact, as the integrator leaves it
    plots.plot_time_histories(
        t, [("run", q)], ("slip", "roll"), "h.png", "title", event_times=[2.0], event_names=["contact"]
    )
    fig = captured["h.png"]
    for ax in fig.axes:
        (line,) = _lines(ax, "run")
        assert line.get_xdata().max() == pytest.approx(2.0)  # no flat line after the event
        (event,) = _lines(ax, "event")
        assert list(event.get_xdata()) == [2.0, 2.0]
    labels = [text.get_text() for text in fig.axes[0].get_legend().get_texts()]
    assert "run: contact at 2.00 s" in labels
    _every_axis_has_a_unit(fig)


def test_envelope_is_the_leading_eigenvalue_over_the_linear_range(captured):
    t = np.arange(0.0, 3.0 + 1e-9, 0.01)
    sigma = 1.5
    q = np.stack([2e-3 * np.exp(sigma * t) * np.cos(30 * t), 1e-9 * t], axis=1)
    plots.plot_time_histories(
        t, [("run", q)], ("slip", "heave"), "e.png", envelopes=[(sigma, 1.0, np.array([2e-3, np.nan]), True)]
    )
    fig = captured["e.png"]
    upper, lower = _lines(fig.axes[0], "envelope")
    assert upper.get_xdata().max() == pytest.approx(1.0)
    np.testing.assert_allclose(upper.get_ydata(), 2.0 * np.exp(sigma * upper.get_xdata()))  # mm
    np.testing.assert_allclose(lower.get_ydata(), -upper.get_ydata())
    assert _lines(fig.axes[1], "envelope") == []  # no envelope for a coordinate left unjudged
    assert any("sigma = +1.5 1/s" in text.get_text() for text in fig.axes[0].get_legend().get_texts())


@pytest.fixture(scope="module")
def small_map():
    from maglev_env.diagnostics.sweeps import stability_map
    from maglev_env.params import Vehicle3DOFParams

    return stability_map(Vehicle3DOFParams(g0=12.7 * MM, zeta=0.0), "h0", np.array([10.0, 25.0]) * MM)


def test_map_marks_each_eigenvalue_by_kind_and_dominant_coordinate(captured, small_map):
    plots.plot_stability_map(small_map, "m.png", "title")
    fig = captured["m.png"]
    real = fig.axes[0]
    groups = {c.get_gid(): c.get_offsets() for c in real.collections if c.get_gid()}
    # h0 = 25 mm flutters in a slip-dominated mode: its unstable conjugate pair is two slip triangles at 25 mm.
    flutter = groups["slip:flutter"]
    assert flutter[:, 0].tolist() == [25.0, 25.0]
    assert flutter[:, 1].tolist() == pytest.approx([small_map.spectral_abscissa[1]] * 2)
    # Every point marked stable has Re(s) <= 0 (to the classification's tolerance), every eigenvalue is drawn.
    assert all((offsets[:, 1] <= 1e-5).all() for gid, offsets in groups.items() if gid.endswith(":stable"))
    assert sum(len(o) for o in groups.values()) == small_map.eigenvalues.size
    colours = {c.get_gid(): c.get_facecolor()[0][:3] for c in real.collections if c.get_gid()}
    from matplotlib.colors import to_rgb

    assert colours["slip:flutter"] == pytest.approx(to_rgb(plots.DOF_COLOURS["slip"]))
    labels = {text.get_text() for text in real.get_legend().get_texts()}
    assert {"slip-dominated mode", "flutter eigenvalue", "stable eigenvalue", "flutter (vehicle)"} <= labels
    _every_axis_has_a_unit(fig)


def test_map_without_an_equilibrium_at_some_points_still_draws(captured, small_map):
    """Points without an equilibrium (NaN eigenvalues, classification no_equilibrium) are shaded, not drawn."""
    eigenvalues = small_map.eigenvalues.copy()
    eigenvalues[0] = np.nan
    classification = np.array(["no_equilibrium", small_map.classification[1]], dtype=object)
    broken = dataclasses.replace(small_map, eigenvalues=eigenvalues, classification=classification)
    plots.plot_stability_map(broken, "n.png")
    real = captured["n.png"].axes[0]
    drawn = np.concatenate([c.get_offsets() for c in real.collections if c.get_gid()])
    assert set(drawn[:, 0].tolist()) == {25.0}
    assert "no equilibrium (vehicle)" in {text.get_text() for text in real.get_legend().get_texts()}


def test_fig3_separates_the_four_gaps(captured):
    """The lowest eigenvalue of M^-1 K tells the four g0 apart (at zeta = 0 three have max Re(s) = 0 exactly);
    at zero offset it is the a4 claims' number."""
    from maglev_env.analysis import claims_3dof
    from maglev_env.forces import load_preset

    model = load_preset("cai1995_3dof")
    offsets = np.linspace(-2.0, 2.0, 5)
    reproduce.plot_fig3(model, Path("fig3.png"), offsets)
    fig = captured["fig3.png"]
    top, bottom = fig.axes
    curves = np.array([line.get_ydata() for line in top.get_lines() if len(line.get_xdata()) == offsets.size])
    assert curves.shape == (4, offsets.size)
    gaps = np.abs(curves[:, np.newaxis, :] - curves[np.newaxis, :, :])
    assert gaps[~np.eye(4, dtype=bool)].min() > 1.0  # 1/s^2: no two curves on top of each other
    params = [claims_3dof.operating_point(h0=7 * MM, g0=g * MM) for g in claims_3dof.DIVERGENCE_GAPS_MM]
    np.testing.assert_allclose(curves[:, 2], claims_3dof.lowest_stiffness_eigenvalue(model, params), rtol=1e-9)
    assert curves[3].max() < 0 < curves[:3].min()  # only g0 = 25 mm diverges
    assert "(1/s^2)" in top.get_ylabel() and "(1/s)" in bottom.get_ylabel()
    assert "v = 36 m/s" in top.get_title() and "zeta = 0" in top.get_title()
    _every_axis_has_a_unit(fig)


def test_simulate_plot_after_contact_and_its_title(captured, capsys):
    """The paper's Fig. 11 case from the command line: the 5-DOF vehicle at z0 = 25 mm flutters into contact."""
    import json

    argv = ["simulate", "--model", "5dof", "--z0", "25", "--zeta", "0.05", "--perturb", "slip=0.001"]
    assert main([*argv, "--plot", "sim.png", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["event"] == "contact"
    fig = captured["sim.png"]
    for ax in fig.axes:
        (line,) = _lines(ax, "run")
        assert line.get_xdata().max() == pytest.approx(doc["event_time_s"])
        assert _lines(ax, "event")[0].get_xdata()[0] == pytest.approx(doc["event_time_s"])
    title = fig.axes[0].get_title()
    for part in ("z0 = 25 mm", "v = 36 m/s", "zeta = 0.05", "preset cai1995_5dof", "slip=0.001"):
        assert part in title, title
    # The envelope follows the leading eigenvalue to the end of the linear range, on slip and yaw.
    envelope = _lines(fig.axes[1], "envelope")
    assert envelope and envelope[0].get_xdata().max() == pytest.approx(doc["linear_range_end_s"], abs=1e-3)
    _every_axis_has_a_unit(fig)
