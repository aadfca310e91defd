"""Tabulate static perfect-conductor image forces on a magnet in an L-shaped guideway.

One permanent magnet (cuboid 50.8 x 25.4 x 6.35 mm along x, y, z, magnetised
along +z with polarization J = 1.2 T) sits in the inside corner of an L-shaped
conducting guideway: the floor is the plane z = 0 (conductor at z < 0), the wall
is the plane y = 0 (conductor at y < 0). In the high-speed limit both legs act as
infinite perfect conductors (B_normal = 0 on them), which the method of images
replaces by three image magnets of the same shape:

* floor image:  mirrored through z = 0,         polarization -J z-hat;
* wall image:   mirrored through y = 0,         polarization +J z-hat;
* corner image: mirrored through y = 0 and z = 0, polarization -J z-hat.

With h the gap from the floor to the magnet's bottom face and g the gap from the
wall to its wall-side face, the real magnet's centre is at
(0, g + 12.7 mm, h + 3.175 mm). The table holds the force of the image field on
the real magnet: lift_N (+z, positive = repelled by the floor) and guidance_N
(+y, positive = repelled by the wall). This is the full force of the image field
on the magnet; the factor 1/2 of the image method applies to the energy only.

Method: magpylib's own force routine ``magpylib.getFT`` (exact cuboid B field,
target meshed into cells, F = sum over cells of (m . grad) B with central
differences). Two exact reductions and one extrapolation keep it fast:

* the force of each image depends only on the offset between image and magnet,
  so the floor term depends on h only and the wall term on g only; only the
  corner term needs the full (h, g) grid;
* the cell-midpoint rule has an error that falls as the square of the cell size,
  so each term is a Richardson extrapolation (4 F(2n) - F(n)) / 3 of two meshes,
  the second with twice the divisions along every side. Every grid point uses
  the same meshes, so the table has no jumps where a mesh would change.

A convergence study at h = g = 1 mm, the smallest gaps, is printed and written
into the CSV comments: doubling every mesh once more changes the total lift
there by about 0.05 %. tests/test_image_table.py checks the table against
methods that do not use getFT (point dipoles, an exact far-field dipole
integral, and the face-charge form of the force with magpylib's getB).

The header line comes first and the '# ' provenance lines follow it, because
numpy.genfromtxt(path, delimiter=",", names=True, comments="#") takes its field
names from the first line even when that line is a comment. Run time is about
two minutes on two cores.

Usage (from the repository root, with the project venv active)::

    python data/scripts/make_image_force_table.py            # writes maglev_env/data/image_l_corner.csv
    python data/scripts/make_image_force_table.py --out other.csv
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import magpylib as magpy
import numpy as np
from numpy.typing import NDArray

# --- geometry and material (SI units) ----------------------------------------
MAGNET_DIM = (0.0508, 0.0254, 0.00635)  # x (travel), y (lateral), z (vertical), m
POLARIZATION_T = 1.2  # J = Br, along +z

# --- grid: h and g in 0.5 mm steps (integer multiples avoid float drift) ------
STEP_M = 0.0005
H_AXIS = np.arange(2, 161) * STEP_M  # 1 mm .. 80 mm, 159 values
G_AXIS = np.arange(2, 121) * STEP_M  # 1 mm .. 60 mm, 119 values

# --- numerics -----------------------------------------------------------------
FD_EPS_M = 1e-6  # getFT finite-difference step; ~1e-5 x magnet size, as documented
# Coarse meshes (cell divisions along x, y, z of the target magnet); each term is the
# Richardson extrapolation of this mesh and of the mesh with twice the divisions.
# The corner image sits diagonally away from the magnet, so its error comes from
# the y and z divisions: it gets relatively more of them.
FLOOR_WALL_MESH = (32, 16, 8)  # with (64, 32, 16)
CORNER_MESH = (6, 6, 3)  # with (12, 12, 6)
MAX_OBSERVERS = 1_500_000  # field evaluation points per getFT call (memory bound)

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "maglev_env" / "data" / "image_l_corner.csv"
HEADER = "h_m,g_m,lift_N,guidance_N"


@dataclass(frozen=True)
class Image:
    """An image magnet: signs applied to the real magnet's y, z and polarization."""

    name: str
    y_sign: float
    z_sign: float
    pol_sign: float


FLOOR = Image("floor", y_sign=1.0, z_sign=-1.0, pol_sign=-1.0)
WALL = Image("wall", y_sign=-1.0, z_sign=1.0, pol_sign=1.0)
CORNER = Image("corner", y_sign=-1.0, z_sign=-1.0, pol_sign=-1.0)
IMAGES = (FLOOR, WALL, CORNER)


def magnet_centre(h: NDArray[np.float64], g: NDArray[np.float64]) -> NDArray[np.float64]:
    """Centres (n, 3) of the real magnet for gaps h (floor) and g (wall), metres."""
    _, dim_y, dim_z = MAGNET_DIM
    return np.column_stack([np.zeros_like(h), g + dim_y / 2, h + dim_z / 2])


def doubled(meshing: tuple[int, int, int]) -> tuple[int, int, int]:
    """The mesh with twice the cell divisions along every side."""
    nx, ny, nz = meshing
    return (2 * nx, 2 * ny, 2 * nz)


def image_force(
    image: Image,
    h: NDArray[np.float64],
    g: NDArray[np.float64],
    meshing: tuple[int, int, int],
) -> NDArray[np.float64]:
    """Force (n, 3), N, of one image's field on the real magnet, via magpylib.getFT.

    The n (h, g) pairs are passed as paths of the real and the image magnet, in
    chunks that keep the number of field evaluation points below MAX_OBSERVERS.
    """
    centre = magnet_centre(h, g)
    image_centre = centre * np.array([1.0, image.y_sign, image.z_sign])
    n_obs_per_point = 7 * int(np.prod(meshing))  # cell centre + 6 FD points
    chunk = max(1, MAX_OBSERVERS // n_obs_per_point)
    forces = np.empty((len(h), 3))
    for start in range(0, len(h), chunk):
        part = slice(start, start + chunk)
        real = magpy.magnet.Cuboid(
            dimension=MAGNET_DIM,
            polarization=(0.0, 0.0, POLARIZATION_T),
            position=centre[part],
        )
        mirror = magpy.magnet.Cuboid(
            dimension=MAGNET_DIM,
            polarization=(0.0, 0.0, image.pol_sign * POLARIZATION_T),
            position=image_centre[part],
        )
        force, _torque = magpy.getFT(mirror, real, meshing=meshing, eps=FD_EPS_M, squeeze=False)
        forces[part] = force[0, :, 0, :]  # (source, path, target, xyz)
    return forces


def extrapolated_force(
    image: Image,
    h: NDArray[np.float64],
    g: NDArray[np.float64],
    meshing: tuple[int, int, int],
    label: str = "",
) -> NDArray[np.float64]:
    """Image force (n, 3), N, Richardson-extrapolated from meshing and its doubling.

    The cell-midpoint rule of getFT has an error proportional to the square of the
    cell size, so (4 F(2n) - F(n)) / 3 cancels its leading term. The points are
    processed in blocks, with progress output.
    """
    forces = np.empty((len(h), 3))
    block = 1190  # ten rows of the (h, g) grid
    for start in range(0, len(h), block):
        part = slice(start, start + block)
        coarse = image_force(image, h[part], g[part], meshing)
        fine = image_force(image, h[part], g[part], doubled(meshing))
        forces[part] = (4.0 * fine - coarse) / 3.0
        done = min(start + block, len(h))
        print(f"  {label or image.name}: {done} of {len(h)} points", flush=True)
    return forces


def compute_table(
    h_axis: NDArray[np.float64], g_axis: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lift and guidance (n_h, n_g), N: vector sum of the three image forces.

    The floor image's offset from the magnet is (0, 0, -2 z_c), so its force
    depends on h only; the wall image's is (0, -2 y_c, 0), so its force depends
    on g only. Only the corner image is computed on the full grid.
    """
    hh, gg = np.meshgrid(h_axis, g_axis, indexing="ij")
    g_any = np.full_like(h_axis, g_axis[0])
    h_any = np.full_like(g_axis, h_axis[0])
    floor = extrapolated_force(FLOOR, h_axis, g_any, FLOOR_WALL_MESH, "floor (h only)")
    wall = extrapolated_force(WALL, h_any, g_axis, FLOOR_WALL_MESH, "wall (g only)")
    corner = extrapolated_force(CORNER, hh.ravel(), gg.ravel(), CORNER_MESH)
    total = floor[:, np.newaxis, :] + wall[np.newaxis, :, :]
    total += corner.reshape((*hh.shape, 3))
    return total[..., 2], total[..., 1]


def convergence_study(h_m: float, g_m: float) -> list[str]:
    """Each image's force at one (h, g) under repeated mesh doubling.

    Lists the plain getFT value of each mesh, its change from the previous mesh,
    and the Richardson value of each pair ('<- table' marks the pair the table
    uses), then the total lift and guidance with the table's meshes and with all
    meshes doubled once more.
    """
    h, g = np.array([h_m]), np.array([g_m])
    lines = [f"Convergence at h = {h_m * 1e3:g} mm, g = {g_m * 1e3:g} mm:"]
    studies = [
        (FLOOR, FLOOR_WALL_MESH, (8, 4, 2), {"lift": 2}),
        (WALL, FLOOR_WALL_MESH, (8, 4, 2), {"guidance": 1}),
        (CORNER, CORNER_MESH, CORNER_MESH, {"lift": 2, "guidance": 1}),
    ]
    table_total = np.zeros(3)
    doubled_total = np.zeros(3)
    for image, used, coarsest, components in studies:
        meshes = [coarsest]
        while len(meshes) < 4 or doubled(doubled(used)) not in meshes:
            meshes.append(doubled(meshes[-1]))
        plain = [image_force(image, h, g, mesh)[0] for mesh in meshes]
        rich = [(4.0 * fine - coarse) / 3.0 for coarse, fine in itertools.pairwise(plain)]
        used_pair = meshes.index(used)
        table_total += rich[used_pair]
        doubled_total += rich[used_pair + 1]
        for name, axis in components.items():
            lines.append(f" {image.name} image, {name} (N):")
            for i, mesh in enumerate(meshes):
                text = f"  mesh {mesh}: {plain[i][axis]:.6f}"
                if i > 0:
                    change = plain[i][axis] / plain[i - 1][axis] - 1.0
                    mark = " <- table" if i - 1 == used_pair else ""
                    text += f" (change {change:+.3%}), Richardson {rich[i - 1][axis]:.6f}{mark}"
                lines.append(text)
    for name, axis in {"lift": 2, "guidance": 1}.items():
        change = doubled_total[axis] / table_total[axis] - 1.0
        lines.append(
            f" total {name}: {table_total[axis]:.6f} N with the table's meshes,"
            f" {doubled_total[axis]:.6f} N with all meshes doubled ({change:+.4%})"
        )
    return lines


def write_csv(
    path: Path,
    h_axis: NDArray[np.float64],
    g_axis: NDArray[np.float64],
    lift: NDArray[np.float64],
    guidance: NDArray[np.float64],
    notes: list[str],
) -> None:
    """Write the table, h-major, with the header first and '# ' provenance lines.

    The header comes first because numpy.genfromtxt(names=True, comments="#")
    takes its field names from the first line even when that line is a comment.
    """
    hh, gg = np.meshgrid(h_axis, g_axis, indexing="ij")
    rows = np.column_stack([hh.ravel(), gg.ravel(), lift.ravel(), guidance.ravel()])
    dim_mm = " x ".join(f"{d * 1e3:g}" for d in MAGNET_DIM)
    comments = [
        "Static perfect-conductor (high-speed-limit) image forces on one permanent",
        "magnet in the inside corner of an L-shaped conducting guideway.",
        "Floor: plane z = 0 (conductor below); wall: plane y = 0 (conductor at y < 0).",
        "Images: floor (mirror z, -J), wall (mirror y, +J), corner (mirror y and z, -J).",
        f"Magnet: cuboid {dim_mm} mm (x travel, y lateral, z vertical), polarization J = {POLARIZATION_T} T along +z.",
        "h_m: floor to magnet bottom face; g_m: wall to magnet wall-side face (m).",
        "lift_N: +z force on the real magnet from the image field (+ = repelled by floor).",
        "guidance_N: +y force on the real magnet (+ = repelled by wall).",
        "Full force of the image field (the 1/2 of the image method is for energy only).",
        f"Grid: h {h_axis[0]:g}..{h_axis[-1]:g} m, g {g_axis[0]:g}..{g_axis[-1]:g} m,"
        f" step {STEP_M:g} m; {len(h_axis)} x {len(g_axis)} points, h-major.",
        f"Method: image method with magpylib {magpy.__version__} getFT (exact cuboid"
        f" field, meshed target, FD step {FD_EPS_M:g} m).",
        "Floor term depends on h only, wall term on g only, corner term on both.",
        "Each term: Richardson (4 F(2n) - F(n))/3 of getFT with meshes n and 2n:",
        f"floor and wall {FLOOR_WALL_MESH} and {doubled(FLOOR_WALL_MESH)},"
        f" corner {CORNER_MESH} and {doubled(CORNER_MESH)} (cells along x, y, z).",
        *notes,
        f"Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC"
        " by data/scripts/make_image_force_table.py",
    ]
    with path.open("w", encoding="utf-8") as f:
        f.write(HEADER + "\n")
        for line in comments:
            f.write(f"# {line}\n")
        np.savetxt(f, rows, fmt="%.9e", delimiter=",")


def main() -> None:
    """Compute the table and write it; print progress and the convergence study."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output CSV")
    args = parser.parse_args()

    t0 = time.perf_counter()
    print("convergence study ...", flush=True)
    notes = convergence_study(0.001, 0.001)
    print("\n".join(notes), flush=True)
    lift, guidance = compute_table(H_AXIS, G_AXIS)
    runtime = time.perf_counter() - t0
    notes.append(f"Run time {runtime:.0f} s.")
    write_csv(args.out, H_AXIS, G_AXIS, lift, guidance, notes)
    print(f"wrote {args.out} ({lift.size} rows) in {runtime:.1f} s", flush=True)


if __name__ == "__main__":
    main()
