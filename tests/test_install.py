"""The built wheel carries the force table and presets, and works outside the source tree."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """Build from a copy of the tracked tree, so no build/ or egg-info lands in the checkout."""
    source = tmp_path_factory.mktemp("source") / "maglev_env_src"
    shutil.copytree(
        ROOT,
        source,
        symlinks=True,
        ignore=shutil.ignore_patterns(
            ".venv", ".git", "results", "runs", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache"
        ),
    )
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(source)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("maglev_env-*.whl")
    return path


def test_wheel_contains_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "maglev_env/_data/image_l_corner.csv" in names
    assert "maglev_env/_data/presets/cai1995_3dof.json" in names
    assert "maglev_env/py.typed" in names


def test_installed_wheel_loads_every_force_model(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    script = (
        "import maglev_env, pathlib, sys\n"
        "assert pathlib.Path(maglev_env.__file__).is_relative_to(sys.argv[1]), maglev_env.__file__\n"
        "from maglev_env.forces import FORCE_MODELS, load_preset, make_force_model, preset_names\n"
        "for name in preset_names(): load_preset(name)\n"
        "make_force_model('image'); make_force_model('dipole')\n"
        "make_force_model('tabulated', table='image_l_corner.csv')\n"
        "from maglev_env.physics import build_vehicle_3dof\n"
        "from maglev_env.diagnostics import analyse\n"
        "import gymnasium as gym\n"
        "env = gym.make('Maglev5DOF-v0'); env.reset(seed=0); env.step(env.action_space.sample())\n"
        "from maglev_env.baselines import LQRController; LQRController(env)\n"
        "leaks = [n for n, m in sys.modules.items() if n.startswith('maglev_env') and getattr(m, '__file__', None)\n"
        "         and not pathlib.Path(m.__file__).is_relative_to(sys.argv[1])]\n"
        "assert not leaks, f'modules not from the wheel: {leaks}'\n"
        "print(analyse(build_vehicle_3dof())[0].classification)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    proc = subprocess.run(
        [sys.executable, "-c", script, str(target)], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "flutter"
