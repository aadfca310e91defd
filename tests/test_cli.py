"""The `maglev` command-line contracts (flags, JSON fields, exit status 2 on bad input)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from maglev_env.cli import main, parse_perturbation, parse_sweep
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
        assert set(values) == {"peak_first_second", "peak_last_second", "growth_rate", "trend"}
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
    doc = run_json(capsys, ["simulate", "--h0", "10", "--perturb", "slip=11", "--t-end", "1", "--json"])
    assert doc["event"] == "contact"
    assert 0 < doc["event_time_s"] < 1
    doc = run_json(capsys, ["simulate", "--h0", "25", "--perturb", "heave=-23", "--t-end", "1", "--json"])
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
    name, values = parse_sweep("v=10:30:10")
    assert name == "speed" and values == pytest.approx([10, 20, 30])


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["stability", "--h0", "-3"], "argument --h0: h0 = -0.003 is out of range"),
        (["stability", "--h0", "abc"], "argument --h0"),
        (["stability", "--zeta", "-0.1"], "argument --zeta"),
        (["stability", "--model", "9dof"], "argument --model"),
        (["stability", "--preset", "nope"], "argument --preset: unknown force preset 'nope'"),
        (["simulate", "--perturb", "pitch=1"], "argument --perturb: expected NAME=VALUE items with NAME in"),
        (["simulate", "--perturb", "slip=x"], "argument --perturb: slip: expected a number"),
        (["simulate", "--t-end", "1", "--dt", "0.3"], "argument --dt"),
        (["simulate", "--h0", "7", "--perturb", "roll=5"], "argument --perturb: 'roll=5' already closes a gap"),
        (["simulate", "--t-end", "1e9", "--dt", "1e-6"], "argument --t-end: t_end / dt"),
        (["stability", "--h0", "100"], "argument --h0: h0 = 0.1 m is outside the force map"),
        (["stability", "--mass", "100", "--zeta", "0.01"], "argument --mass: no equilibrium found"),
        (["map", "--sweep", "h0=5:1:1"], "argument --sweep"),
        (["map", "--sweep", "colour=1:2:1"], "argument --sweep: cannot sweep 'colour'"),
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
        (["stability", "--model", "5dof", "--z0", "0"], "argument --z0: z0 = 0.0 is out of range"),
    ],
)
def test_bad_5dof_arguments(argv, fragment):
    proc = subprocess.run([sys.executable, "-m", "maglev_env.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    assert fragment in proc.stderr
