"""The `maglev` command-line contracts (flags, JSON fields, exit status 2 on bad input)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from maglev_env.analysis.response import DRIVEN_EXCESS
from maglev_env.cli import main
from maglev_env.cli.common import CliError
from maglev_env.cli.evaluate import evaluation_text
from maglev_env.cli.maps import parse_sweep, sweep_help
from maglev_env.cli.simulate import parse_perturbation
from maglev_env.state import DOF_3DOF
from maglev_env.units import DEG, MM


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_stability_json_contract(capsys):
    doc = run_json(capsys, ["stability", "--model", "3dof", "--h0", "25", "--g0", "12.7", "--zeta", "0", "--json"])
    assert doc["classification"] == "flutter"
    assert doc["spectral_abscissa"] > 0
    for mode in doc["modes"]:
        assert set(mode) >= {"eigenvalue", "frequency_hz", "damping_ratio", "dominant", "kind"}
        assert len(mode["eigenvalue"]) == 2
        assert set(mode["dominant"]) <= set(DOF_3DOF)
        assert mode["kind"] in {"stable", "flutter", "divergence"}
    assert max(m["eigenvalue"][0] for m in doc["modes"]) == pytest.approx(doc["spectral_abscissa"])


def test_stability_divergence_and_table(capsys):
    doc = run_json(capsys, ["stability", "--h0", "7", "--g0", "25", "--json"])
    assert doc["classification"] == "divergence"
    assert main(["stability", "--h0", "10"]) == 0
    out = capsys.readouterr().out
    assert "classification: stable" in out and "heave" in out


def test_simulate_json_contract(capsys, tmp_path):
    plot = tmp_path / "out.png"
    doc = run_json(
        capsys,
        [
            "simulate",
            "--model",
            "3dof",
            "--h0",
            "10",
            "--g0",
            "12.7",
            "--zeta",
            "0.05",
            "--perturb",
            "slip=1,roll=0.5",
            "--t-end",
            "2",
            "--plot",
            str(plot),
            "--json",
        ],
    )
    assert set(doc["dofs"]) == set(DOF_3DOF)
    for values in doc["dofs"].values():
        assert set(values) == {"peak_first_second", "peak_last_second", "growth_rate", "trend", "role", "driven"}
    assert {"saturated", "linear_range_end_s", "fit_window_s"} <= set(doc)
    assert doc["dofs"]["slip"]["peak_first_second"] == pytest.approx(1.0, rel=1e-6)  # mm, from the perturbation
    assert doc["dofs"]["roll"]["peak_first_second"] == pytest.approx(0.5, rel=1e-6)  # degrees
    assert doc["trend"] == "decays"
    assert doc["event"] == "none"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_divergence_settles_at_an_offset(capsys):
    """Past the divergence the closing gap's wall repulsion stiffens and the vehicle settles off-centre
    (Chu and Moon's two stable equilibria, quoted in the paper)."""
    doc = run_json(capsys, ["simulate", "--h0", "7", "--g0", "25", "--perturb", "slip=0.05", "--t-end", "3", "--json"])
    assert doc["classification"] == "divergence"
    assert doc["event"] == "none"
    slip = doc["dofs"]["slip"]
    assert max(slip["peak_first_second"], slip["peak_last_second"]) > 100 * 0.05


def test_simulate_reports_contact_and_leaving_the_map(capsys):
    """A run stops when a gap closes below the map's 1 mm, or when the vehicle is thrown out of its range."""
    doc = run_json(capsys, ["simulate", "--h0", "10", "--perturb", "slip=11", "--t-end", "2", "--json"])
    assert doc["event"] == "contact"
    assert 0 < doc["event_time_s"] < 1
    doc = run_json(capsys, ["simulate", "--h0", "25", "--perturb", "heave=-23", "--t-end", "2", "--json"])
    assert doc["event"] == "left_force_map"  # released 2 mm above the sheet, the light vehicle flies off


def test_map_json_contract(capsys, tmp_path):
    out = tmp_path / "map.png"
    doc = run_json(
        capsys, ["map", "--model", "3dof", "--sweep", "h0=20:30:2.5", "--g0", "12.7", "--out", str(out), "--json"]
    )
    assert doc["values"] == pytest.approx([20, 22.5, 25, 27.5, 30])
    assert doc["unit"] == "mm"
    assert len(doc["classification"]) == len(doc["spectral_abscissa"]) == len(doc["eigenvalues"]) == 5
    assert doc["classification"][2] == "flutter"
    assert out.stat().st_size > 1000


def test_perturbation_and_sweep_parsing():
    assert parse_perturbation("slip=1,roll=0.5", DOF_3DOF) == pytest.approx({"slip": 1 * MM, "roll": 0.5 * DEG})
    with pytest.raises(CliError, match="slip is given twice"):
        parse_perturbation("slip=1,roll=0.5,slip=2", DOF_3DOF)
    name, values = parse_sweep("v=10:30:10")
    assert name == "speed" and values == pytest.approx([10, 20, 30])


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["stability", "--h0", "-3"], "error: --h0 -3 mm is out of range; allowed (0, 200] mm"),
        (["stability", "--h0", "-5"], "error: --h0 -5 mm is out of range; allowed (0, 200] mm"),
        (["stability", "--zeta", "3"], "error: --zeta 3 is out of range; allowed [0, 2]"),
        (["stability", "--speed", "-1"], "error: --speed -1 m/s is out of range; allowed (0, 1000] m/s"),
        (["stability", "--h0", "abc"], "argument --h0"),
        (["stability", "--zeta", "-0.1"], "error: --zeta -0.1 is out of range; allowed [0, 2]"),
        (["stability", "--model", "9dof"], "argument --model"),
        (["stability", "--preset", "nope"], "argument --preset: unknown force preset 'nope'"),
        (["simulate", "--perturb", "pitch=1"], "argument --perturb: expected NAME=VALUE items with NAME in"),
        (["simulate", "--perturb", "slip=x"], "argument --perturb: slip: expected a number"),
        (["simulate", "--t-end", "2", "--dt", "3"], "argument --dt"),
        (["simulate", "--t-end", "1"], "argument --t-end: must be at least 2 s"),
        (["simulate", "--perturb", "slip=1,slip=2"], "argument --perturb: slip is given twice"),
        (["simulate", "--h0", "7", "--perturb", "roll=5"], "argument --perturb: 'roll=5' already closes a gap"),
        (["simulate", "--t-end", "1e9", "--dt", "1e-6"], "argument --t-end: t_end / dt"),
        (["stability", "--h0", "100"], "argument --h0: h0 = 100 mm is outside the force map"),
        (["stability", "--mass", "100", "--zeta", "0.01"], "argument --mass: no equilibrium found"),
        (["map", "--sweep", "h0=5:1:1"], "argument --sweep"),
        (["map", "--sweep", "colour=1:2:1"], "argument --sweep: cannot sweep 'colour'"),
        (["map", "--sweep", "h0=-5:10:5"], "argument --sweep: h0 = -5 mm is out of range; allowed (0, 200] mm"),
    ],
)
def test_bad_arguments_exit_2_naming_the_argument(argv, fragment):
    proc = subprocess.run([sys.executable, "-m", "maglev_env.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    assert fragment in proc.stderr
    assert len(proc.stderr.strip().splitlines()[-1]) < 300


def test_stability_5dof_json_contract(capsys):
    doc = run_json(
        capsys,
        ["stability", "--model", "5dof", "--z0", "10", "--y0", "10", "--zc", "3.175", "--zeta", "0.01", "--json"],
    )
    assert doc["classification"] == "flutter"
    assert doc["operating_point"] == {"z0_mm": 10.0, "y0_mm": 10.0, "zc_mm": 3.175, "zeta": 0.01, "speed_m_s": 36.0}
    dofs = {d for m in doc["modes"] for d in m["dominant"]}
    assert dofs == {"heave", "slip", "roll", "pitch", "yaw"}


def test_simulate_and_map_5dof(capsys):
    doc = run_json(
        capsys,
        [
            "simulate",
            "--model",
            "5dof",
            "--zeta",
            "0.05",
            "--perturb",
            "heave=0.5,pitch=0.2,yaw=0.1",
            "--t-end",
            "4",
            "--json",
        ],
    )
    assert set(doc["dofs"]) == {"heave", "slip", "roll", "pitch", "yaw"}
    assert doc["dofs"]["pitch"]["peak_first_second"] >= 0.2 - 1e-9  # degrees
    assert doc["trend"] == "decays"
    assert all(d["growth_rate"] < 0 for d in doc["dofs"].values())
    doc = run_json(capsys, ["map", "--model", "5dof", "--sweep", "zeta=0:0.06:0.02", "--json"])
    assert doc["classification"] == ["flutter", "flutter", "stable", "stable"]


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["stability", "--model", "5dof", "--h0", "3"], "argument --h0: applies to --model 3dof only"),
        (["stability", "--model", "3dof", "--zc", "3"], "argument --zc: applies to --model 5dof only"),
        (["stability", "--model", "5dof", "--z0", "0"], "error: --z0 0 mm is out of range; allowed (0, 200] mm"),
    ],
)
def test_bad_5dof_arguments(argv, fragment):
    proc = subprocess.run([sys.executable, "-m", "maglev_env.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    assert fragment in proc.stderr


def _simulate(capsys, *argv):
    return run_json(capsys, ["simulate", *argv, "--json"])


def test_simulate_labels_a_coordinate_driven_at_second_order(capsys):
    """The slip divergence at h0 = 7 mm, g0 = 25 mm: heave starts at rest and is pumped by slip at second
    order, growing at about twice the divergence rate (faster than any eigenvalue): it is labelled driven;
    no judged coordinate outgrows the spectrum."""
    doc = _simulate(capsys, "--h0", "7", "--g0", "25", "--zeta", "0.01", "--perturb", "slip=0.1")
    sigma = doc["spectral_abscissa"]
    heave, slip, roll = (doc["dofs"][d] for d in DOF_3DOF)
    assert heave["role"] == "driven" and heave["trend"] == "driven" and heave["driven"] is True
    assert heave["growth_rate"] == pytest.approx(2 * sigma, rel=0.1)
    assert slip["role"] == "excited" and slip["trend"] == "grows"
    assert slip["growth_rate"] == pytest.approx(sigma, rel=0.1)
    assert roll["role"] == "coupled" and roll["trend"] == "grows"
    for values in doc["dofs"].values():
        if values["role"] in ("excited", "coupled"):
            assert values["growth_rate"] <= sigma * (1 + DRIVEN_EXCESS)
    assert doc["trend"] == "grows" and doc["saturated"] is True


def test_simulate_trend_follows_the_linear_range_and_says_when_it_saturated(capsys):
    """h0 = 25 mm, zeta = 0.01: a 0.1 mm slip kick grows ~8x in its first second, then saturates into the
    limit cycle (below 10x its start). The trend is the linear range's: it grows, at the flutter's rate."""
    doc = _simulate(capsys, "--h0", "25", "--zeta", "0.01", "--perturb", "slip=0.1")
    sigma = doc["spectral_abscissa"]
    assert doc["classification"] == "flutter" and doc["trend"] == "grows"
    assert doc["saturated"] is True and 0.5 < doc["linear_range_end_s"] < 1.5
    assert doc["fit_window_s"] == pytest.approx([doc["linear_range_end_s"] / 2, doc["linear_range_end_s"]], abs=1e-3)
    assert doc["dofs"]["slip"]["growth_rate"] == pytest.approx(sigma, rel=0.1)
    assert doc["dofs"]["slip"]["peak_first_second"] > 5 * 0.1


def test_simulate_a_negligible_motion_is_not_growing(capsys):
    """At h0 = 10 mm (stable, zeta = 0.01) a 0.01 mm slip kick: heave moves a ten-thousandth of slip; it is
    negligible and the run decays."""
    doc = _simulate(capsys, "--h0", "10", "--zeta", "0.01", "--perturb", "slip=0.01")
    assert doc["classification"] == "stable" and doc["trend"] == "decays"
    assert doc["dofs"]["heave"]["role"] == "negligible" and doc["dofs"]["heave"]["trend"] == "negligible"
    assert doc["saturated"] is False and doc["linear_range_end_s"] == pytest.approx(5.0)


def test_simulate_table_reads_as_text(capsys):
    assert main(["simulate", "--h0", "7", "--g0", "25", "--zeta", "0.01", "--perturb", "slip=0.1"]) == 0
    out = capsys.readouterr().out
    assert "driven (started at rest" in out
    assert "left its linear range at t = " in out
    assert "0000000" not in out  # no float noise


def test_map_json_carries_its_operating_point_and_preset(capsys):
    doc = run_json(capsys, ["map", "--sweep", "g0=15:25:10", "--h0", "7", "--zeta", "0.01", "--json"])
    assert doc["preset"] == "cai1995_3dof" and doc["model"] == "3dof"
    assert doc["operating_point"] == {"h0_mm": 7.0, "zeta": 0.01, "speed_m_s": 36.0}  # g0 is the swept one
    assert doc["values"] == [15.0, 25.0] and doc["unit"] == "mm"
    assert doc["classification"] == ["stable", "divergence"]


def test_sweep_takes_lengths_in_mm_like_every_other_flag():
    for name in ("h0", "g0", "z0", "y0", "zc", "leg_length", "sheet_thickness", "magnet_length", "vehicle_height"):
        swept, values = parse_sweep(f"{name}=5:7:1")
        assert swept == name and values == pytest.approx([5 * MM, 6 * MM, 7 * MM])
    for name, unit in (("speed", "m/s"), ("zeta", "-"), ("mass", "kg"), ("sheet_conductivity", "S/m")):
        assert parse_sweep(f"{name}=1:2:1")[1] == pytest.approx([1.0, 2.0])
        assert f"{unit}: " in sweep_help() and name in sweep_help()


def test_every_sweepable_parameter_has_its_command_line_unit():
    """Each float parameter of both vehicles has a unit in the table, and a length (the parameter's own range
    error says "m") is one the command line takes in mm."""
    import dataclasses

    from maglev_env.analysis.plots import LENGTH_PARAMETERS, OTHER_UNITS
    from maglev_env.params import ParameterError, Vehicle3DOFParams, Vehicle5DOFParams

    for kind in (Vehicle3DOFParams, Vehicle5DOFParams):
        for field in dataclasses.fields(kind):
            if field.name == "inertia_factors":
                continue
            assert field.name in LENGTH_PARAMETERS or field.name in OTHER_UNITS, field.name
            with pytest.raises(ParameterError) as caught:
                kind(**{field.name: -1.0e9})
            unit = getattr(caught.value, "unit", None)
            if unit:  # parameters that state their SI unit
                assert (unit == "m") == (field.name in LENGTH_PARAMETERS), (field.name, unit)


def test_output_folders_that_cannot_be_written_exit_2(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for argv, flag in (
        (["reproduce", "--out", str(blocker / "results")], "--out"),
        (["simulate", "--plot", str(blocker / "out.png")], "--plot"),
        (["map", "--sweep", "h0=10:20:10", "--out", str(blocker / "map.png")], "--out"),
    ):
        proc = subprocess.run([sys.executable, "-m", "maglev_env.cli", *argv], capture_output=True, text=True)
        assert proc.returncode == 2, proc.stderr
        assert f"argument {flag}: cannot write into the folder" in proc.stderr
        assert "Traceback" not in proc.stderr


def test_evaluation_text_for_people():
    summary = {
        "policy": "zero",
        "env": "Maglev5DOF-v0",
        "seed": 0,
        "episodes": 20,
        "mean_return": -113.41234567,
        "std_return": 2.0,
        "failure_rate": 1.0,
        "failures": {"envelope": 12, "contact": 8},
        "mean_length_s": 3.0650000000000004,
        "rms": {"heave": 0.123456789},
        "peak": {"heave": 1.0},
        "units": {"heave": "mm"},
        "settling_time_s": None,
        "settled_fraction": 0.0,
        "control_energy": 0.0,
    }
    text = evaluation_text(summary)
    assert "failures: 100 % (20 of 20: contact 8, envelope 12)" in text
    assert "never settled (0 of 20 episodes)" in text
    assert "mean length 3.07 s" in text and "mean return -113.4" in text
    assert "None" not in text and "0000000" not in text
    settled = evaluation_text({**summary, "failure_rate": 0.05, "settling_time_s": 1.2345, "settled_fraction": 0.9})
    assert "failures: 5 % (1 of 20" in settled and "1.23 s on average (18 of 20 episodes settle)" in settled


def test_compare_report_reads_as_text():
    """report.md: failure rates as percentages, 'never' for an episode set that never settles, an unbounded
    gain margin named, three significant digits."""
    from maglev_env.evaluation.compare import report_markdown

    def policy(failure_rate, settling, settled):
        return {
            "rms": {"heave": 0.123456789},
            "units": {"heave": "mm"},
            "failure_rate": failure_rate,
            "mean_return": -113.41234567,
            "rms_scaled": 0.1,
            "settling_time_s": settling,
            "settled_fraction": settled,
            "control_energy": 3.0650000000000004,
            "design": {},
            "closed_loop": None,
        }

    lqr = policy(0.0, 3.0650000000000004, 1.0)
    lqr["closed_loop"] = {
        "stable": True,
        "open_loop_spectral_abscissa": 1.1475728489242156,
        "closed_loop_spectral_abscissa": -10.2,
        "closed_loop": [{"frequency_hz": 1.0, "damping_ratio": 0.5}],
        "gain_margin": {"low": 0.1, "high": float("inf")},
    }
    zero = policy(1.0, None, 0.0)
    zero["closed_loop"] = {
        **lqr["closed_loop"],
        "stable": False,
        "gain_margin": {"low": float("nan"), "high": float("nan")},
    }
    document = {
        "config": {"env": {"id": "Maglev5DOF-v0"}, "episodes": 20, "seed": 0},
        "version": "0",
        "git_revision": "x",
        "scenarios": {
            "nominal": {
                "description": "",
                "env_kwargs": {},
                "policies": {"zero": zero, "lqr": lqr},
                "targets": {},
            }
        },
    }
    report = report_markdown(document)
    assert "| passive | 100 % | -113 | 0.1 | 0.123 | never | 0 % | 3.07 |" in report
    assert "| LQR | 0 % | -113 | 0.1 | 0.123 | 3.07 | 100 % | 3.07 |" in report
    assert "| LQR | yes | 1.15 | -10.2 | 1 Hz, zeta 0.5 | 0.1 - unbounded |" in report
    assert "| passive | no | 1.15 | -10.2 | 1 Hz, zeta 0.5 | - |" in report  # (no stable range: no margin)
    assert "not a number" not in report
    assert "None" not in report and "0000000" not in report and "issue" not in report


def test_parameter_messages_in_the_command_lines_units():
    """Range errors (every one carries value, range and SI unit) are restated in the command line's units;
    other errors keep their text, with lengths in mm and nothing else converted."""
    from maglev_env.cli.common import parameter_message
    from maglev_env.params import ParameterError, Vehicle3DOFParams, Vehicle5DOFParams

    def error(cls, **kwargs) -> ParameterError:
        with pytest.raises(ParameterError) as caught:
            cls(**kwargs)
        return caught.value

    assert parameter_message(error(Vehicle3DOFParams, h0=-0.005), "--h0") == (
        "--h0 -5 mm is out of range; allowed (0, 200] mm"
    )
    assert parameter_message(error(Vehicle5DOFParams, zc=0.3), "--zc") == (
        "--zc 300 mm is out of range; allowed [-200, 200] mm"
    )
    assert parameter_message(error(Vehicle3DOFParams, mass=-2.0), "--mass") == (
        "--mass -2 kg is out of range; allowed (0, 100000] kg"
    )
    outside = ParameterError("h0", "h0 = 0.1 m is outside the force map of x at 36 m/s; allowed: [0.001, 0.08] m")
    assert parameter_message(outside, "--h0") == (
        "h0 = 100 mm is outside the force map of x at 36 m/s; allowed: [1, 80] mm"
    )


def test_simulate_refuses_a_step_rk4_cannot_follow_and_stability_shows_where_the_vehicle_rests():
    proc = subprocess.run(
        [sys.executable, "-m", "maglev_env.cli", "simulate", "--dt", "0.05", "--t-end", "2"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "argument --dt: 0.05 s is too long for RK4" in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "maglev_env.cli", "stability", "--speed", "20", "--json"], capture_output=True, text=True
    )
    document = json.loads(proc.stdout)
    assert document["equilibrium_gap_vertical_mm"][0] == pytest.approx(23.05, abs=0.01)  # sunk from 25 mm
    # Centred laterally: the symmetric vehicle rests at its design lateral gap, 12.7 mm. To the root finder's
    # last bits only: the compiled roll moment of the two mirrored magnets cancels to ~1e-15 (which fused
    # multiply-adds the compiler picks depends on the CPU), so the slip at rest is ~1e-18 m, not exactly 0.
    assert document["equilibrium_gap_lateral_mm"] == [pytest.approx(12.7, abs=1e-9)] * 2


def test_map_states_a_neutral_sweep_without_rounding_noise():
    argv = ["map", "--model", "3dof", "--h0", "10", "--zeta", "0", "--sweep", "g0=12:13:0.5"]
    proc = subprocess.run([sys.executable, "-m", "maglev_env.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "largest Re(s): 0 (neutral: |Re(s)| <= 1e-06) at g0 = " in proc.stdout
    assert "e-1" not in proc.stdout  # (no +7e-15 1/s)


@pytest.mark.parametrize(
    ("blocked", "argv", "expected"),
    [
        ("yaml", ["evaluate", "--policy", "zero", "--episodes", "1"], None),  # (the text report needs no extra)
        (
            "matplotlib",
            ["map", "--sweep", "h0=10:20:5", "--out", "map.png"],
            'map needs matplotlib, which is not installed: pip install -e ".[plot]"',
        ),
        ("yaml", ["train", "--config", "configs/ppo/maglev5dof-demo.yaml"], 'pip install -e ".[train]"'),
    ],
)
def test_a_missing_optional_dependency_names_its_extra(tmp_path, blocked, argv, expected):
    """A core install: a command that needs an extra exits 2 naming it; one that does not, runs."""
    code = f"import sys; sys.modules[{blocked!r}] = None\nfrom maglev_env.cli import main\nsys.exit(main({argv!r}))"
    root = Path(__file__).resolve().parents[1]
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=root if blocked == "yaml" else tmp_path, capture_output=True, text=True
    )
    if expected is None:
        assert result.returncode == 0, result.stderr[-2000:]
    else:
        assert result.returncode == 2 and expected in result.stderr, result.stderr[-2000:]
