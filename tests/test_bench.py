"""The benchmark's pieces run and report what they claim (figures are not asserted: no timing tests)."""

from __future__ import annotations

import numpy as np

from maglev_env import bench
from maglev_env.diagnostics.sweeps import analyse_grid, stability_map
from maglev_env.params import Vehicle5DOFParams


def test_rates_and_memory_are_positive_numbers():
    assert bench.single_env_rate("Maglev3DOF-v0", steps=5, repeats=1) > 0
    assert bench.vector_env_rate("Maglev3DOF-v0", 2, steps=2, repeats=1, mode="vector_entry_point") > 0
    assert bench.vector_env_rate("Maglev3DOF-v0", 2, steps=2, repeats=1, mode="sync") > 0
    assert bench.vector_memory_mb("Maglev3DOF-v0", 2, steps=1) > 0
    grid = bench.grid_rate("5dof", 2, 1)
    assert grid["points"] == 4 and grid["seconds"] > 0


def test_grid_analysis_equals_the_one_parameter_sweeps():
    """Each row of a 2-D grid is the same eigen-analysis as a 1-D sweep through it."""
    base = Vehicle5DOFParams()
    z0, y0 = np.array([0.008, 0.012]), np.array([0.009, 0.011, 0.013])
    grid = analyse_grid(base, {"z0": z0, "y0": y0})
    assert grid.values.shape == (6, 2)
    for i, z in enumerate(z0):
        line = stability_map(base.replace(z0=float(z)), "y0", y0)
        np.testing.assert_allclose(grid.spectral_abscissa[3 * i : 3 * i + 3], line.spectral_abscissa, rtol=1e-9)
        np.testing.assert_array_equal(grid.classification[3 * i : 3 * i + 3], line.classification)


def test_judge_and_table_report_every_target():
    document = {
        "machine": {"cpu": "x", "cores": 2, "versions": {"numpy": "2"}},
        "single_env": {
            "steps_per_s": {"Maglev5DOF-v0": 10.0, "Maglev3DOF-v0": 20.0, "Pendulum-v1": 100.0},
            "ratio_to_pendulum": {"Maglev5DOF-v0": 0.1, "Maglev3DOF-v0": 0.2, "Pendulum-v1": 1.0},
        },
        "vector_env": {
            "env_steps_per_s": {
                "Maglev5DOF-v0": {
                    "4096": {"native": 5e4, "sync": 10.0, "sync_measured_at": 256, "native_over_sync": 5e3}
                }
            },
            "memory_mb": {"Maglev5DOF-v0": {"4096": 150.0}},
        },
        "stability_map": {"5dof": {"points": 10_000, "seconds": 2.0, "analyses_per_s": 5e3}},
        "startup": {"cold_process_s": 3.0, "warm_process_s": 2.0},
        "ppo": {"timesteps": 10, "wall_s": 2.0, "env_s": 1.0, "env_share": 0.5},
    }
    targets = bench.judge(document)
    assert targets["single_5dof_vs_pendulum >= 1"] == 0.1
    assert targets["vector_5dof_4096 >= 3e5 env-steps/s"] == 5e4
    assert targets["warm_start <= 1.0 s"] == 2.0 and targets["cold_start <= 10 s"] == 3.0
    assert targets["ppo_env_share < 0.05"] == 0.5
    document["targets"] = targets
    text = bench.table(document)
    assert "Maglev5DOF-v0" in text and "ppo_env_share" in text


def test_the_accuracy_budget_holds_at_the_registered_substeps():
    """The registered substeps of an id keep its seeded episodes within the budget of the 100-substep
    reference, and fewer substeps are worse (the measurement the defaults were chosen by; one id and seed
    here: the whole table takes minutes)."""
    from maglev_env.bench import ACCURACY_BUDGET, accuracy_budget

    env_id = "Maglev3DOFDivergence-v0"
    document = accuracy_budget((env_id,), substeps=(1, 2, 4), seeds=(0,))
    row = document["ids"][env_id]
    errors = [row["error"][str(n)] for n in (1, 2, 4)]
    assert row["default_substeps"] == 2 and row["fewest_within_budget"] == 2
    assert errors[0] > ACCURACY_BUDGET >= errors[1] > errors[2] > 0.0
    assert errors[1] / errors[2] > 8.0  # (fourth order: 16 in the asymptotic range)
