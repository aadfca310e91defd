"""The import structure: layers that point one way, checked in fresh interpreters."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

EXTRAS = ("matplotlib", "PIL", "imageio", "tqdm", "yaml", "pydantic", "stable_baselines3", "torch", "ray", "optuna")
"""Optional dependencies (the package's extras): a module that needs a missing one is skipped, not failed."""


def loaded_after(statement: str) -> set[str]:
    """The modules a fresh interpreter has loaded after running ``statement``."""
    code = f"import sys\n{statement}\nprint('\\n'.join(sorted(sys.modules)))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    missing = re.search(r"ModuleNotFoundError: No module named '([\w.]+)'", proc.stderr)
    if proc.returncode and missing and missing.group(1).split(".")[0] in EXTRAS:
        pytest.skip(f"needs the optional {missing.group(1)}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return set(proc.stdout.split())


SCALE_OUT = ("maglev_env.scale", "ray")
ABOVE_CONTROL = ("maglev_env.evaluation", "maglev_env.training", "maglev_env.analysis", "maglev_env.cli")


@pytest.mark.parametrize(
    ("module", "not_loaded"),
    [
        ("maglev_env.control", (*SCALE_OUT, *ABOVE_CONTROL, "maglev_env.diagnostics.sweeps")),
        ("maglev_env.control.loop_map", (*SCALE_OUT, *ABOVE_CONTROL)),
        ("maglev_env.diagnostics.sweeps", (*SCALE_OUT, *ABOVE_CONTROL, "maglev_env.control", "maglev_env.envs")),
        ("maglev_env.envs", (*SCALE_OUT, *ABOVE_CONTROL, "maglev_env.control")),
        ("maglev_env.configs", (*SCALE_OUT, *ABOVE_CONTROL)),
        ("maglev_env.evaluation.compare", (*SCALE_OUT, "maglev_env.training", "maglev_env.cli")),
    ],
)
def test_a_layer_loads_nothing_above_it(module, not_loaded):
    """The controllers load no maps; the maps (open or closed loop) take a Scale but load no scale-out code
    (nor Ray); the open-loop maps load no environment; nothing loads the evaluation, training or CLI above it."""
    modules = loaded_after(f"import {module}")
    assert not sorted(m for m in modules if m.startswith(not_loaded)), module


@pytest.mark.parametrize(
    "order",
    [
        ("maglev_env.control", "maglev_env.diagnostics.sweeps"),
        ("maglev_env.diagnostics.sweeps", "maglev_env.control"),
        ("maglev_env.control.trained", "maglev_env.training.ppo"),
    ],
)
def test_modules_import_in_either_order(order):
    """Two modules that meet import in both orders (a circle between them would fail one)."""
    loaded_after("; ".join(f"import {name}" for name in order))


def package_modules() -> list[str]:
    import pkgutil

    import maglev_env

    found = pkgutil.walk_packages(maglev_env.__path__, "maglev_env.")
    return sorted(m.name for m in found if not m.name.endswith(".__main__"))  # (that one runs the command)


@pytest.mark.parametrize("module", package_modules())
def test_every_module_imports_alone(module):
    """Each module imports first in a fresh interpreter: an import circle fails whichever module starts it."""
    loaded_after(f"import {module}")
