"""Frames of the vehicle in its guideway (matplotlib, headless): front and side views, recent motion.

Gaps and motions are exaggerated (``EXAGGERATION``) so that millimetres show next to a 200 mm vehicle.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from maglev_env.forces.base import Array

EXAGGERATION = 4.0
"""Displacements (and the equilibrium gaps) are drawn this many times larger than life."""
HISTORY_SECONDS = 2.0
LAYOUT = {"left": 0.016, "right": 0.984, "bottom": 0.16, "top": 0.9, "wspace": 0.17}
"""Margins and spacing of the three panels (figure fractions; where matplotlib's tight layout settles for these
panels). Fixed, so that a frame depends on the state alone: a tight layout per frame starts from the last
one, and a renderer's first frame came out laid out otherwise than the same state drawn later."""


def _figure(interactive: bool):
    import matplotlib

    if not interactive:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(9.6, 3.2), dpi=100, gridspec_kw={"width_ratios": [1.2, 1.0, 1.4], **LAYOUT})
    return plt, fig, axes


class Renderer:
    """Draws frames for one environment; ``mode`` is ``"rgb_array"`` or ``"human"``."""

    def __init__(self, mode: str, vehicle: str, params: Any, dof_names: tuple[str, ...]) -> None:
        self.mode, self.vehicle, self.params, self.dof_names = mode, vehicle, params, dof_names
        self.plt, self.fig, self.axes = _figure(mode == "human")

    def close(self) -> None:
        self.plt.close(self.fig)

    def _geometry(self) -> tuple[float, float, float, float]:
        """(half span of the magnets b, depth of the magnets below the c.g., vertical gap, lateral gap), m."""
        p = self.params
        if self.vehicle == "3dof":
            return p.magnet_half_span, p.magnet_depth, p.h0, p.g0
        return p.magnet_half_span, p.zc, p.z0, p.y0

    def frame(
        self, q: Array, history_t: Array, history_q: Array, scaled_history: Array, time: float
    ) -> np.ndarray | None:
        """Draw the vehicle at displacement ``q`` (nq, SI) with the recent scaled motion; return RGB (rgb_array)."""
        front, side, trace = self.axes
        for ax in self.axes:
            ax.clear()
        b, depth, h0, g0 = self._geometry()
        p = self.params
        mw, mt = p.magnet_width, p.magnet_thickness
        e = EXAGGERATION
        heave, slip, roll = q[0], q[1], q[2]
        up = 1.0 if self.vehicle == "3dof" else -1.0  # the 5-DOF heave is positive down
        width = p.width
        height = p.height if self.vehicle == "3dof" else p.vehicle_height
        leg, sheet = 76.2e-3, 6.35e-3
        floor_z = -depth - mt / 2 - e * h0
        wall_y = b + mw / 2 + e * g0
        # Guideway: an L under and outboard of each magnet (gaps exaggerated).
        for sgn in (-1, 1):
            front.fill(
                [
                    sgn * wall_y,
                    sgn * (wall_y - leg),
                    sgn * (wall_y - leg),
                    sgn * (wall_y + sheet),
                    sgn * (wall_y + sheet),
                    sgn * wall_y,
                ],
                [floor_z, floor_z, floor_z - sheet, floor_z - sheet, floor_z + leg, floor_z + leg],
                color="0.6",
            )
        # Vehicle body and magnets, rotated by roll and moved by the exaggerated heave and slip.
        body = np.array(
            [[-width / 2, -depth], [width / 2, -depth], [width / 2, height - depth], [-width / 2, height - depth]]
        )
        magnets = [
            np.array(
                [
                    [s * b - mw / 2, -depth - mt / 2],
                    [s * b + mw / 2, -depth - mt / 2],
                    [s * b + mw / 2, -depth + mt / 2],
                    [s * b - mw / 2, -depth + mt / 2],
                ]
            )
            for s in (-1, 1)
        ]
        angle = e * roll * (1.0 if self.vehicle == "3dof" else -1.0)
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        offset = np.array([e * slip, up * e * heave])
        front.fill(*(body @ rot.T + offset).T, color="C0", alpha=0.35)
        for magnet in magnets:
            front.fill(*(magnet @ rot.T + offset).T, color="C3")
        front.set_title(f"front (motion and gaps x{e:.0f})", fontsize=8)
        front.set_aspect("equal")
        front.axis("off")
        # Side view (x forward to the right): heave and pitch.
        length = getattr(p, "vehicle_length", width)
        pitch = q[3] if len(q) > 3 else 0.0
        side.fill(
            [-0.7 * length, 0.7 * length, 0.7 * length, -0.7 * length],
            [floor_z, floor_z, floor_z - sheet, floor_z - sheet],
            color="0.6",
        )
        hull = np.array(
            [
                [-length / 2, -depth - mt / 2],
                [length / 2, -depth - mt / 2],
                [length / 2, height - depth],
                [-length / 2, height - depth],
            ]
        )
        ang = e * pitch
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        side.fill(*(hull @ rot.T + np.array([0.0, up * e * heave])).T, color="C0", alpha=0.35)
        side.set_title("side", fontsize=8)
        side.set_aspect("equal")
        side.axis("off")
        # Recent motion in scaled units (1 = the static gap closed at a magnet).
        for k, name in enumerate(self.dof_names):
            trace.plot(history_t, scaled_history[:, k], lw=1, label=name)
        trace.set_ylim(-0.6, 0.6)
        trace.axhline(0.0, color="k", lw=0.5)
        trace.set_xlabel("time (s)", fontsize=8)
        trace.set_title(f"scaled displacement, t = {time:.2f} s", fontsize=8)
        trace.legend(fontsize=6, loc="upper left", ncol=len(self.dof_names))
        trace.tick_params(labelsize=7)
        self.fig.canvas.draw()
        if self.mode == "human":
            self.plt.pause(0.001)
            return None
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
