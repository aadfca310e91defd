"""Frames of the vehicle in its guideway, drawn with Pillow (headless, no display needed).

A frame (``FRAME_SHAPE``) holds four panels: the front and the side view of the vehicle in its guideway (motion
and gaps exaggerated ``EXAGGERATION`` times, so that millimetres show next to a 200 mm vehicle), each magnet's
gaps and actuator forces as bars, and the last ``HISTORY_SECONDS`` of scaled motion as a strip chart; a red
banner across the top when the episode failed. ``human`` mode shows the same frames in a matplotlib window.

Everything that does not move (guideway, axes, labels) is drawn once per operating point into a background;
a frame copies it and draws the vehicle, the bars and the traces. The picture is drawn at ``SUPERSAMPLE`` times
the frame's size and reduced (anti-aliasing).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

try:
    from PIL import Image, ImageDraw, ImageFont, features
except ImportError as error:  # pragma: no cover - an install without the plot extra
    raise ImportError("rendering needs Pillow: pip install 'maglev-env[plot]'") from error

from maglev_env.envs.core import FAILURES
from maglev_env.forces.base import Array
from maglev_env.units import MM
from maglev_env.vehicles import vehicle_spec

FRAME_SHAPE = (320, 960, 3)
"""Height, width, channels of an ``rgb_array`` frame (uint8)."""
EXAGGERATION = 4.0
"""Displacements (and the equilibrium gaps) are drawn this many times larger than life."""
HISTORY_SECONDS = 2.0
"""Time span of the strip chart (s)."""
SCALED_RANGE = 0.6
"""The strip chart's vertical range, +- this in scaled displacement (1 = the static gap closed at a magnet);
traces beyond it run along the chart's edge."""
LOW_GAP = 0.5
"""A gap bar turns red below this fraction of its design gap."""
SUPERSAMPLE = 2
"""Drawing resolution over the frame's (anti-aliasing by reduction)."""
DRAWN_LEG = 76.2 * MM
"""Length of the guideway's legs drawn for a vehicle whose parameters have none (the paper's S)."""

PANELS = {"front": (0, 290), "side": (290, 470), "gauges": (470, 640), "chart": (640, 960)}
"""Horizontal extent of each panel in the frame (pixels)."""
TITLE_HEIGHT = 22
BANNER_HEIGHT = 24
FAILURE_TEXT = {
    "contact": "contact: a gap closed below the force map",
    "left_force_map": "a gap left the force map",
    "non-finite state": "the state stopped being finite",
    "envelope": "a displacement left the envelope",
}
"""What each ``info["failure"]`` value means, for the banner (another value of ``FAILURES`` is shown by name)."""

WHITE, BLACK, GRID = (255, 255, 255), (0, 0, 0), (225, 225, 225)
GUIDEWAY, BODY, BODY_EDGE, MAGNET = (150, 150, 150), (178, 207, 231), (31, 119, 180), (214, 39, 40)
GAP_FILL, LOW_FILL, FORCE_FILL, EMPTY = (158, 202, 225), (240, 120, 110), (253, 174, 107), (245, 245, 245)
TRACE_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189))
"""One colour a degree of freedom (matplotlib's first five)."""


def _font(size: int) -> ImageFont.FreeTypeFont:
    """Pillow's bundled scalable font at ``size`` pixels."""
    return ImageFont.load_default(size=size)


def _rotation(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _box(y0: float, y1: float, z0: float, z1: float) -> Array:
    return np.array([[y0, z0], [y1, z0], [y1, z1], [y0, z1]])


@dataclass(frozen=True)
class _Layout:
    """Where the views sit in the (supersampled) picture, and what in them does not move (m, pixels)."""

    scale: float
    """Pixels per metre (both views)."""
    front_origin: tuple[float, float]
    """Where the c.g. at rest is drawn, from the panel's top left corner."""
    side_origin: tuple[float, float]
    guideway: tuple[Array, ...]
    """Front view: the two L sections (y, z)."""
    floor: Array
    """Side view: the floor (x, z)."""
    body: Array
    magnets: tuple[Array, ...]
    hull: Array
    side_magnets: tuple[Array, ...]
    design_gaps: tuple[float, float]


class Renderer:
    """Draws frames for one environment; ``mode`` is ``"rgb_array"`` or ``"human"``.

    ``params`` may be replaced between frames (a new operating point per episode): the background follows."""

    def __init__(self, mode: str, vehicle: str, params: Any, dof_names: tuple[str, ...]) -> None:
        if mode not in ("rgb_array", "human"):
            raise ValueError(f"render mode {mode!r} is not supported; valid: ['rgb_array', 'human']")
        spec = vehicle_spec(vehicle)  # (a ValueError naming the vehicles for an unknown one)
        self.drawing = spec.drawing
        self.gap_names = spec.coordinate_gaps[:2]  # (heave's and slip's: vertical, lateral)
        if not features.check("freetype2"):
            raise RuntimeError("drawing frames needs Pillow with FreeType support (pip install -U pillow)")
        self.mode, self.vehicle, self.params, self.dof_names = mode, vehicle, params, dof_names
        self.n_magnets = len(self.drawing.magnet_labels)
        k = SUPERSAMPLE
        self._fonts = {"title": _font(13 * k), "label": _font(12 * k), "small": _font(11 * k), "banner": _font(15 * k)}
        self._background: tuple[Any, _Layout, Image.Image] | None = None
        self._window: tuple[Any, Any, Any] | None = None

    def close(self) -> None:
        """Close the window (``human`` mode)."""
        if self._window is not None:
            plt, fig, _ = self._window
            plt.close(fig)
            self._window = None

    @property
    def pixels_per_metre(self) -> float:
        """The views' scale (frame pixels per metre of the drawing; displacements and gaps are drawn
        ``EXAGGERATION`` times larger), at the current ``params``."""
        return self._prepared()[0].scale / SUPERSAMPLE

    def _geometry(self) -> tuple[float, float, float, float]:
        """(half span of the magnets b, depth of the magnets below the c.g., vertical gap, lateral gap), m."""
        p, vertical, lateral = self.params, *self.gap_names
        return p.magnet_half_span, getattr(p, self.drawing.depth), getattr(p, vertical), getattr(p, lateral)

    def _layout(self) -> _Layout:
        """The views' scale and placement, and the shapes at rest (front: y right, z up; side: x forward)."""
        p, e, k = self.params, EXAGGERATION, SUPERSAMPLE
        b, depth, h0, g0 = self._geometry()
        mw, mt, ml = p.magnet_width, p.magnet_thickness, p.magnet_length
        leg, sheet = getattr(p, "leg_length", DRAWN_LEG), p.sheet_thickness
        height, length = getattr(p, self.drawing.height), getattr(p, self.drawing.length)
        floor_z = -depth - mt / 2 - e * h0
        wall_y = b + mw / 2 + e * g0
        # The legs are lengthened by the exaggeration of the gaps: their ends stay where they are beside the magnet.
        floor_end, wall_top = wall_y - leg - (e - 1) * g0, floor_z + leg + (e - 1) * h0
        guideway = tuple(
            np.array(
                [
                    [s * wall_y, floor_z],
                    [s * floor_end, floor_z],
                    [s * floor_end, floor_z - sheet],
                    [s * (wall_y + sheet), floor_z - sheet],
                    [s * (wall_y + sheet), wall_top],
                    [s * wall_y, wall_top],
                ]
            )
            for s in (-1.0, 1.0)
        )
        body = _box(-p.width / 2, p.width / 2, -depth, height - depth)
        magnets = tuple(_box(s * b - mw / 2, s * b + mw / 2, -depth - mt / 2, -depth + mt / 2) for s in (-1.0, 1.0))
        hull = _box(-length / 2, length / 2, -depth, height - depth)
        arm = self.drawing.fore_aft_arm
        stations = (0.0,) if arm is None else (getattr(p, arm), -getattr(p, arm))
        side_magnets = tuple(_box(x - ml / 2, x + ml / 2, -depth - mt / 2, -depth + mt / 2) for x in stations)
        # One scale for both views: the front view's guideway and the vehicle with room to heave up to the envelope.
        top, bottom = height - depth + e * LOW_GAP * h0, floor_z - sheet
        (f0, f1), (s0, s1) = PANELS["front"], PANELS["side"]
        usable = FRAME_SHAPE[0] - TITLE_HEIGHT - 16
        scale = k * min((f1 - f0 - 16) / (2 * (wall_y + sheet)), (s1 - s0 - 24) / length, usable / (top - bottom))
        z_mid = k * (TITLE_HEIGHT + 8 + usable / 2) + scale * (top + bottom) / 2
        half_panel = k * (s1 - s0) / 2 / scale
        floor = _box(-half_panel, half_panel, floor_z - sheet, floor_z)
        return _Layout(
            scale,
            (k * (f1 - f0) / 2, z_mid),
            (k * (s1 - s0) / 2, z_mid),
            guideway,
            floor,
            body,
            magnets,
            hull,
            side_magnets,
            (h0, g0),
        )

    # -- drawing helpers (supersampled pixels) --

    def _text(self, draw: ImageDraw.ImageDraw, xy: tuple[float, float], text: str, font: str = "label", **kw) -> None:
        k = SUPERSAMPLE
        draw.text((xy[0] * k, xy[1] * k), text, font=self._fonts[font], fill=kw.pop("fill", BLACK), **kw)

    @staticmethod
    def _rect(draw: ImageDraw.ImageDraw, x0: float, y0: float, x1: float, y1: float, **kw) -> None:
        k = SUPERSAMPLE
        draw.rectangle((x0 * k, y0 * k, max(x0 * k, x1 * k - 1), max(y0 * k, y1 * k - 1)), **kw)

    @staticmethod
    def _polygon(draw: ImageDraw.ImageDraw, points: Array, origin: tuple[float, float], scale: float, **kw) -> None:
        pixels = np.column_stack([origin[0] + scale * points[:, 0], origin[1] - scale * points[:, 1]])
        draw.polygon([tuple(p) for p in pixels.tolist()], **kw)

    @staticmethod
    def _in_panel(panel: str, origin: tuple[float, float]) -> tuple[float, float]:
        """A panel's origin in the whole picture."""
        return origin[0] + SUPERSAMPLE * PANELS[panel][0], origin[1]

    def _chart_box(self) -> tuple[int, int, int, int]:
        x0, x1 = PANELS["chart"]
        return x0 + 36, TITLE_HEIGHT + 22, x1 - 12, FRAME_SHAPE[0] - 34

    def _chart_y(self, value: Array | float) -> Array:
        _, top, _, bottom = self._chart_box()
        middle, half = (top + bottom) / 2, (bottom - top) / 2
        return middle - half * np.clip(value, -SCALED_RANGE, SCALED_RANGE) / SCALED_RANGE

    def _gauge_geometry(self) -> dict[str, Any]:
        x0, _ = PANELS["gauges"]
        return {"label": x0 + 6, "col": (x0 + 34, x0 + 102), "width": 62, "row": 20, "gap_top": TITLE_HEIGHT + 30}

    def _draw_background(self, layout: _Layout) -> Image.Image:
        """The picture without anything that moves."""
        k = SUPERSAMPLE
        height, width, _ = FRAME_SHAPE
        image = Image.new("RGB", (width * k, height * k), WHITE)
        draw = ImageDraw.Draw(image)
        front, side = self._in_panel("front", layout.front_origin), self._in_panel("side", layout.side_origin)
        for section in layout.guideway:
            self._polygon(draw, section, front, layout.scale, fill=GUIDEWAY)
        self._polygon(draw, layout.floor, side, layout.scale, fill=GUIDEWAY)
        titles = {"front": f"front (motion, gaps x{EXAGGERATION:g})", "side": "side", "gauges": "gaps and actuators"}
        for name, text in titles.items():
            x0, x1 = PANELS[name]
            self._text(draw, ((x0 + x1) / 2, 14), text, "title", anchor="mm")
        for x in (PANELS["side"][0], PANELS["gauges"][0], PANELS["chart"][0]):
            self._rect(draw, x, 6, x + 1, height - 6, fill=GRID)
        # Gauges: column heads, row labels, empty bars.
        g = self._gauge_geometry()
        top, row = g["gap_top"], g["row"]
        (c0, c1), bar = g["col"], g["width"]
        labels = self.drawing.magnet_labels
        self._text(draw, (g["label"], top - 22), "gap (mm)", "small", anchor="lm")
        for col, head in zip((c0, c1), ("vertical", "lateral"), strict=True):
            self._text(draw, (col + bar / 2, top - 3), head, "small", anchor="ms")
        for i, label in enumerate(labels):
            y = top + i * row
            self._text(draw, (g["label"], y + row / 2), label, "label", anchor="lm")
            for col in (c0, c1):
                self._rect(draw, col, y + 1, col + bar, y + row - 2, fill=EMPTY, outline=GRID)
        # Chart: grid, zero line, ticks, legend.
        cx0, ctop, cx1, cbottom = self._chart_box()
        for value in (-0.5, 0.0, 0.5):
            y = float(self._chart_y(value))
            self._rect(draw, cx0, y, cx1, y + 1, fill=BLACK if value == 0.0 else GRID)
            self._text(draw, (cx0 - 4, y), f"{value:g}", "small", anchor="rm")
        self._rect(draw, cx0, ctop, cx1, cbottom, outline=(160, 160, 160))
        self._text(draw, ((cx0 + cx1) / 2, FRAME_SHAPE[0] - 6), "time (s)", "small", anchor="ms")
        step = (cx1 - cx0) / max(len(self.dof_names), 1)
        for i, name in enumerate(self.dof_names):
            x = cx0 + 4 + i * step
            self._rect(draw, x, ctop - 9, x + 12, ctop - 7, fill=TRACE_COLOURS[i % len(TRACE_COLOURS)])
            self._text(draw, (x + 16, ctop - 8), name, "small", anchor="lm")
        return image

    def _prepared(self) -> tuple[_Layout, Image.Image]:
        """Layout and background of the current ``params`` (made again when they change)."""
        if self._background is None or self._background[0] is not self.params:
            layout = self._layout()
            self._background = (self.params, layout, self._draw_background(layout))
        return self._background[1], self._background[2]

    def _check_extras(self, gaps: Array | None, forces: Array | None, failure: str | None) -> None:
        if gaps is not None and np.shape(gaps) != (2, self.n_magnets):
            raise ValueError(
                f"gaps must have shape (2, {self.n_magnets}) (vertical, then lateral gap of each magnet, m); "
                f"got {np.shape(gaps)}"
            )
        shapes = ((2 * self.n_magnets,), (len(self.dof_names),))
        if forces is not None and np.shape(forces) not in shapes:
            raise ValueError(
                f"forces must have shape {shapes[0]} (lift, then guidance of each magnet) or {shapes[1]} (one "
                f"generalised force per degree of freedom), as fractions of full scale; got {np.shape(forces)}"
            )
        if failure is not None and failure not in FAILURES[1:]:
            raise ValueError(f"failure {failure!r} is not one of {list(FAILURES[1:])} (or None)")

    def frame(
        self,
        q: Array,
        history_t: Array,
        history_q: Array,
        scaled_history: Array,
        time: float,
        *,
        gaps: Array | None = None,
        forces: Array | None = None,
        failure: str | None = None,
    ) -> np.ndarray | None:
        """Draw the vehicle at displacement ``q`` (nq, SI) with the recent scaled motion (``history_t`` (T,) s,
        ``scaled_history`` (T, nq); ``history_q``, the same in SI, is not drawn); return the RGB frame
        (``rgb_array``) or show it (``human``, returns None).

        Optional: ``gaps`` (2, n_magnets), the vertical then the lateral gap of each magnet (m); ``forces``, the
        actuator forces as fractions of their full scale (-1..1): (2 n_magnets,) each magnet's active lift then
        active guidance, or (nq,) one generalised force or moment per degree of freedom;
        ``failure``, the episode's ``info["failure"]`` (a banner across the top). The bars of what is not
        given read "n/a"."""
        self._check_extras(gaps, forces, failure)
        layout, background = self._prepared()
        image = background.copy()
        draw = ImageDraw.Draw(image)
        self._draw_vehicle(image, layout, np.asarray(q, dtype=float))
        self._draw_gauges(draw, layout, gaps, forces)
        self._draw_chart(draw, np.asarray(history_t, dtype=float), np.asarray(scaled_history, dtype=float), time)
        if failure is not None:
            self._rect(draw, 0, 0, FRAME_SHAPE[1], BANNER_HEIGHT, fill=(190, 20, 20))
            text = f"FAILED at t = {time:.2f} s: {FAILURE_TEXT.get(failure, failure)}"
            self._text(draw, (FRAME_SHAPE[1] / 2, BANNER_HEIGHT / 2), text, "banner", fill=WHITE, anchor="mm")
        if SUPERSAMPLE > 1:
            image = image.reduce(SUPERSAMPLE)
        rgb = np.array(image)
        if self.mode == "human":
            self._show(rgb)
            return None
        return rgb

    def _draw_vehicle(self, image: Image.Image, layout: _Layout, q: Array) -> None:
        """Body and magnets moved by the exaggerated heave and slip, turned by roll (front) and pitch (side), each
        view clipped to its panel. A state that is not finite is not drawn (the banner says so)."""
        if not np.all(np.isfinite(q)):
            return
        e, k = EXAGGERATION, SUPERSAMPLE
        heave, slip, roll = q[0], q[1], q[2]
        # Heave up and roll from +y toward +z, or (aerospace axes) heave down and roll right side down.
        up = 1.0 if self.drawing.heave_up else -1.0
        pitch = q[3] if len(q) > 3 else 0.0  # nose up
        front = ("front", layout.front_origin, up * e * roll, (e * slip, up * e * heave), layout.body, layout.magnets)
        side = ("side", layout.side_origin, e * pitch, (0.0, up * e * heave), layout.hull, layout.side_magnets)
        for panel, origin, angle, offset, body, magnets in (front, side):
            x0, x1 = PANELS[panel]
            box = (k * x0, 0, k * x1, image.height)
            view = image.crop(box)
            draw = ImageDraw.Draw(view)
            turn = _rotation(angle).T
            self._polygon(draw, body @ turn + offset, origin, layout.scale, fill=BODY, outline=BODY_EDGE, width=k)
            for magnet in magnets:
                self._polygon(draw, magnet @ turn + offset, origin, layout.scale, fill=MAGNET)
            image.paste(view, box)

    def _draw_gauges(self, draw: ImageDraw.ImageDraw, layout: _Layout, gaps: Array | None, forces: Array | None):
        """Gap bars (full length: twice the design gap; the black mark: the design gap), then the actuators:
        centred bars, per magnet (lift, guidance) or per degree of freedom (generalised forces)."""
        g = self._gauge_geometry()
        top, row, bar = g["gap_top"], g["row"], g["width"]
        (c0, c1), n = g["col"], self.n_magnets
        for i in range(n):
            for j, col in enumerate((c0, c1)):
                y = top + i * row
                if gaps is None:
                    self._text(draw, (col + bar / 2, y + row / 2), "n/a", "small", anchor="mm")
                    continue
                design, value = layout.design_gaps[j], float(gaps[j][i])
                fraction = min(max(value / (2 * design), 0.0), 1.0) if np.isfinite(value) else 0.0
                if fraction > 0.0:
                    fill = GAP_FILL if value >= LOW_GAP * design else LOW_FILL
                    self._rect(draw, col, y + 1, col + bar * fraction, y + row - 2, fill=fill)
                self._rect(draw, col + bar / 2, y, col + bar / 2 + 1, y + row - 1, fill=BLACK)
                self._text(draw, (col + 3, y + row / 2), f"{value / MM:.1f}", "small", anchor="lm")
        top += row * n + 36
        per_magnet = forces is None or len(forces) == 2 * n
        self._text(draw, (g["label"], top - 22), "actuator (% of full scale)", "small", anchor="lm")
        heads = (("lift", c0), ("guidance", c1)) if per_magnet else (("force or moment", (c0 + c1) / 2),)
        for head, col in heads:
            self._text(draw, (col + bar / 2, top - 3), head, "small", anchor="ms")
        labels = self.drawing.magnet_labels if per_magnet else self.dof_names
        bars = ((c0, bar), (c1, bar)) if per_magnet else ((c0 + 12, c1 + bar - c0 - 12),)  # (room for "heave")
        for i, label in enumerate(labels):
            y = top + i * row
            self._text(draw, (g["label"], y + row / 2), label, "label" if per_magnet else "small", anchor="lm")
            for j, (col, length) in enumerate(bars):
                self._rect(draw, col, y + 1, col + length, y + row - 2, fill=EMPTY, outline=GRID)
                middle = col + length / 2
                if forces is None:
                    self._text(draw, (middle, y + row / 2), "n/a", "small", anchor="mm")
                    continue
                value = float(forces[j * n + i] if per_magnet else forces[i])
                share = min(max(value, -1.0), 1.0) if np.isfinite(value) else 0.0
                left, right = sorted((middle, middle + share * length / 2))
                if right > left:
                    self._rect(draw, left, y + 1, right, y + row - 2, fill=FORCE_FILL)
                self._rect(draw, middle, y, middle + 1, y + row - 1, fill=BLACK)
                self._text(draw, (col + 3, y + row / 2), f"{100 * value:+.0f}", "small", anchor="lm")

    def _draw_chart(self, draw: ImageDraw.ImageDraw, t: Array, scaled: Array, time: float) -> None:
        """The traces over the last ``HISTORY_SECONDS`` (a window that scrolls once it is full)."""
        k = SUPERSAMPLE
        x0, _, x1, bottom = self._chart_box()
        end = max(time, HISTORY_SECONDS)
        start = end - HISTORY_SECONDS
        chart_x0, chart_x1 = PANELS["chart"]
        self._text(
            draw, ((chart_x0 + chart_x1) / 2, 14), f"scaled displacement, t = {time:.2f} s", "title", anchor="mm"
        )
        first_tick = np.ceil(start / 0.5 - 1e-9) * 0.5
        for tick in np.arange(first_tick, end + 1e-9, 0.5):
            x = x0 + (x1 - x0) * (tick - start) / HISTORY_SECONDS
            self._rect(draw, x, bottom, x + 1, bottom + 4, fill=BLACK)
            self._text(draw, (x, bottom + 6), f"{tick + 0.0:.1f}", "small", anchor="mt")
        shown = t >= start - 1e-9
        if shown.sum() < 2:
            return
        xs = k * (x0 + (x1 - x0) * (t[shown] - start) / HISTORY_SECONDS)
        for i in range(scaled.shape[1]):
            ys = k * self._chart_y(scaled[shown, i])
            finite = np.isfinite(ys)  # (a state that stopped being finite ends its trace)
            points = np.column_stack([xs[finite], ys[finite]]).tolist()
            if len(points) > 1:
                colour = TRACE_COLOURS[i % len(TRACE_COLOURS)]
                draw.line([tuple(p) for p in points], fill=colour, width=round(1.5 * k), joint="curve")

    def _show(self, rgb: np.ndarray) -> None:
        """The frame in a matplotlib window, updated in place."""
        if self._window is None:
            import matplotlib.pyplot as plt

            height, width, _ = FRAME_SHAPE
            fig = plt.figure(figsize=(width / 100, height / 100), dpi=100)
            axes = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            axes.set_axis_off()
            self._window = (plt, fig, axes.imshow(rgb, interpolation="nearest"))
        else:
            self._window[2].set_data(rgb)
        plt, fig, _ = self._window
        fig.canvas.draw_idle()
        plt.pause(0.001)
