"""The import structure: layers that point one way, checked in fresh interpreters."""

from __future__ import annotations

import subprocess
import sys

import pytest


def loaded_after(statement: str) -> set[str]:
    """The modules a fresh interpreter has loaded after running ``statement``."""
    code = f"import sys\n{statement}\nprint('\\n'.join(sorted(sys.modules)))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(proc.stdout.split())


def test_the_controllers_load_no_scale_out_and_no_analysis_above_them():
    """Importing the classical controllers loads neither the chunked batch work (nor Ray) nor the maps, the
    evaluation or the training code that use them."""
    modules = loaded_after("import maglev_env.baselines")
    above = ("maglev_env.scale", "maglev_env.diagnostics.sweeps", "maglev_env.evaluation", "maglev_env.training")
    assert not sorted(m for m in modules if m.startswith(above) or m == "ray" or m.startswith("ray."))


@pytest.mark.parametrize(
    "order",
    [
        ("maglev_env.baselines", "maglev_env.diagnostics.sweeps"),
        ("maglev_env.diagnostics.sweeps", "maglev_env.baselines"),
        ("maglev_env.evaluation.trained", "maglev_env.training.ppo"),
    ],
)
def test_modules_import_in_either_order(order):
    loaded_after("; ".join(f"import {name}" for name in order))
