"""Your own force table: a measured-style CSV of lift and guidance on a gap grid in, stability out.

The CSV has columns ``h_m, g_m, lift_N, guidance_N`` (optionally ``drag_N``) on a regular grid, ``#``
comment lines allowed; a ``# Magnet: cuboid L x W x T mm`` line names the magnet it was measured with (the
vehicle's magnet sizes must match it). Here a synthetic table stands in for measurements: the shipped image
table scaled by 0.9, on a coarser grid, with 1 % seeded noise. The table is taken as measured at the
operating speed (``speed_law="none"``).

    python examples/custom_force_table.py [--out my_table.csv]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from maglev_env.diagnostics import analyse
from maglev_env.diagnostics.sweeps import stability_map
from maglev_env.forces import make_force_model
from maglev_env.params import Vehicle3DOFParams
from maglev_env.physics import build_vehicle_3dof


def synthetic_measurements(path: Path, seed: int = 0) -> None:
    """Write a measured-style table: the image model's static forces x 0.9 on a 1 mm grid, 1 % noise."""
    reference = make_force_model("image")
    h, g = np.meshgrid(np.arange(0.002, 0.0601, 0.001), np.arange(0.002, 0.0451, 0.001), indexing="ij")
    lift, guidance = reference.static_map.evaluate(h.ravel(), g.ravel())[:2]
    noise = np.random.default_rng(seed).normal(1.0, 0.01, (2, h.size))
    rows = np.column_stack([h.ravel(), g.ravel(), 0.9 * lift * noise[0], 0.9 * guidance * noise[1]])
    header = "# Synthetic measurements (the image table x 0.9 with 1 % noise).\n"
    header += "# Magnet: cuboid 50.8 x 25.4 x 6.35 mm\nh_m,g_m,lift_N,guidance_N\n"
    path.write_text(header + "\n".join(",".join(f"{v:.9g}" for v in row) for row in rows) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("my_force_table.csv"))
    args = parser.parse_args()
    synthetic_measurements(args.out)
    model = make_force_model("tabulated", table=args.out)
    print(f"wrote {args.out}; force model {model.name}, gaps {model.valid_gaps()} m")

    params = Vehicle3DOFParams(h0=0.025, g0=0.0127, zeta=0.01)
    report = analyse(build_vehicle_3dof(params, model))[0]
    print(
        f"3-DOF at h0 = 25 mm, g0 = 12.7 mm: {report.classification}, largest Re(s) {report.spectral_abscissa:+.4f} 1/s"
    )
    sweep = stability_map(params, "h0", np.linspace(0.006, 0.04, 18), model)
    for h0, kind, abscissa in zip(sweep.values, sweep.classification, sweep.spectral_abscissa, strict=True):
        print(f"  h0 = {h0 * 1e3:5.1f} mm: {kind:<14} {abscissa:+.4f} 1/s")


if __name__ == "__main__":
    main()
