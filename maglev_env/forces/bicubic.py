"""Compiled evaluation of scipy's bicubic force splines: the same piecewise polynomials.

scipy's ``RectBivariateSpline`` fits the force tables and stays the reference; its Python overhead per call
is far too much for the ~10^5 magnet evaluations of an agent step (the benchmarks page gives the figures). A
bicubic spline is one bicubic polynomial on each cell of its table (a cell lies inside one knot span), so
:class:`TensorSplines` samples scipy's splines at 4 x 4 points of every cell once, solves for the 16
coefficients of each cell's polynomial in the cell's own coordinates ``t, u`` in [0, 1], and the compiled
:func:`cell_values` evaluates it by Horner's rule with its derivatives: no basis recursion, no work arrays,
the cell found by one multiplication on a uniform grid (a binary search otherwise). Arguments outside the
table are clamped to it, as fitpack clamps them. Compiled code is cached on disk (``cache=True``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from maglev_env._jit import inlined_row_kernel, kernel
from maglev_env.forces.base import Array

if TYPE_CHECKING:  # (scipy.interpolate is slow to import: only the fit needs it)
    from scipy.interpolate import RectBivariateSpline

DEGREE = 3
ORDER_TERMS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
"""Derivative orders (d/dh, d/dg) of the outputs, in output order: value, first, then second derivatives."""
SAMPLES = np.linspace(0.0, 1.0, DEGREE + 1)
"""Where each cell's polynomial is sampled (cell coordinates) to find its coefficients."""


@inlined_row_kernel
def locate(breaks: Array, inv_width: Array, uniform: float, x: float) -> tuple[int, float, float]:
    """Cell ``i`` holding ``x`` (clamped to the table), ``x``'s coordinate ``t`` in it (0 to 1) and the cell's
    ``1 / width``; ``uniform`` is ``1 / spacing`` of an evenly spaced table (0: search). NaN gives ``t`` NaN."""
    if x != x:  # NaN: no cell to find (an index from it would read outside the table); NaN values follow
        return 0, x, inv_width[0]
    last = breaks.size - 2
    x = min(max(x, breaks[0]), breaks[last + 1])
    if uniform > 0.0:
        i = min(int((x - breaks[0]) * uniform), last)
    else:
        low, high = 0, last + 1
        while high - low > 1:
            middle = (low + high) // 2
            if x < breaks[middle]:
                high = middle
            else:
                low = middle
        i = low
    return i, (x - breaks[i]) * inv_width[i], inv_width[i]


@inlined_row_kernel
def cell_values(
    coefficients: Array, i: int, j: int, k: int, t: float, u: float, scale_h: float, scale_g: float, second: bool
) -> tuple[float, float, float, float, float, float]:
    """Spline ``k`` in cell ``(i, j)`` at cell coordinates ``(t, u)``: value, d/dh, d/dg, d2/dh2, d2/dhdg,
    d2/dg2 (the last three 0 unless ``second``); ``scale_h``, ``scale_g``: the cell's ``1 / width``. The value
    and first derivatives are the same arithmetic either way.

    Horner's rule in t over the coefficients of each power of t, themselves cubics in u evaluated with
    their u-derivatives (``p``, ``p_t``, ``p_tt``: the running polynomial and its t-derivatives)."""
    p = p_t = p_tt = q = q_t = w = 0.0  # in t: of the value (p), of d/du (q), of d2/du2 (w)
    for a in range(DEGREE, -1, -1):
        c0, c1 = coefficients[i, j, k, a, 0], coefficients[i, j, k, a, 1]
        c2, c3 = coefficients[i, j, k, a, 2], coefficients[i, j, k, a, 3]
        if second:
            p_tt = p_tt * t + 2.0 * p_t
            q_t = q_t * t + q
            w = w * t + (2.0 * c2 + 6.0 * u * c3)
        p_t = p_t * t + p
        p = p * t + (c0 + u * (c1 + u * (c2 + u * c3)))
        q = q * t + (c1 + u * (2.0 * c2 + 3.0 * u * c3))
    return p, p_t * scale_h, q * scale_g, p_tt * scale_h * scale_h, q_t * scale_h * scale_g, w * scale_g * scale_g


@kernel
def _evaluate(
    breaks_h: Array,
    inv_h: Array,
    uniform_h: float,
    breaks_g: Array,
    inv_g: Array,
    uniform_g: float,
    coefficients: Array,
    first: int,
    h: Array,
    g: Array,
    out: Array,
) -> None:
    """``out (K, T, P)``: the first T of :data:`ORDER_TERMS` (1, 3 or 6) of splines
    ``first .. first + K - 1`` at P points."""
    for p in range(h.size):
        i, t, scale_h = locate(breaks_h, inv_h, uniform_h, h[p])
        j, u, scale_g = locate(breaks_g, inv_g, uniform_g, g[p])
        for k in range(out.shape[0]):
            values = cell_values(coefficients, i, j, first + k, t, u, scale_h, scale_g, out.shape[1] == 6)
            for d in range(out.shape[1]):
                out[k, d, p] = values[d]


def _axis(breaks: Array) -> tuple[Array, Array, float]:
    """Breakpoints, their cells' ``1 / width`` and ``1 / spacing`` if evenly spaced (to 1e-9), else 0."""
    breaks = np.ascontiguousarray(breaks, dtype=float)
    width = np.diff(breaks)
    if breaks.ndim != 1 or breaks.size < 2 or not np.all(width > 0.0):
        raise ValueError(f"cell edges must be a strictly increasing 1-D array of 2 or more, got {breaks!r}")
    uniform = np.ptp(width) <= 1e-9 * width.mean()
    return breaks, 1.0 / width, float(1.0 / width.mean()) if uniform else 0.0


class SplineData(NamedTuple):
    """Tensor splines as the compiled kernels take them: each axis's breaks, ``1 / width`` of its cells and
    ``1 / spacing`` (0 for a non-uniform axis), and the cell polynomials ``(I, J, K, 4, 4)``."""

    breaks_h: Array
    inv_h: Array
    uniform_h: float
    breaks_g: Array
    inv_g: Array
    uniform_g: float
    coefficients: Array


class TensorSplines:
    """Several cubic ``RectBivariateSpline`` s on the same knots as per-cell bicubic polynomials (compiled).

    :param splines: the fitted splines.
    :param breaks: the cells' edges along h and g (default: the distinct knots); every cell must lie inside
        one knot span (a force table's own grid does).
    """

    @classmethod
    def from_coefficients(cls, coefficients: Array, breaks: tuple[Array, Array]) -> TensorSplines:
        """The splines from their cells' polynomials ``(I, J, K, 4, 4)`` (:attr:`coefficients` of an earlier
        fit) on the cell edges ``breaks``, without scipy."""
        out = cls.__new__(cls)
        out.h_axis, out.g_axis = _axis(breaks[0]), _axis(breaks[1])
        coefficients = np.ascontiguousarray(coefficients, dtype=float)
        cells = (out.h_axis[1].size, out.g_axis[1].size)
        if coefficients.ndim != 5 or coefficients.shape[:2] != cells or coefficients.shape[3:] != (4, 4):
            raise ValueError(
                f"coefficients must have shape ({cells[0]}, {cells[1]}, K, 4, 4), got {coefficients.shape}"
            )
        out.coefficients = coefficients
        return out

    def __init__(self, splines: list[RectBivariateSpline], breaks: tuple[Array, Array] | None = None) -> None:
        tx, ty = splines[0].get_knots()
        for spline in splines:
            sx, sy = spline.get_knots()
            if spline.degrees != (DEGREE, DEGREE) or not (np.array_equal(sx, tx) and np.array_equal(sy, ty)):
                raise ValueError("TensorSplines needs bicubic splines on the same knots")
        breaks_h, breaks_g = breaks if breaks is not None else (np.unique(tx), np.unique(ty))
        for knots, edges, name in ((tx, breaks_h, "h"), (ty, breaks_g, "g")):
            if not np.all(np.isin(np.unique(knots), edges)) or edges[0] != knots[0] or edges[-1] != knots[-1]:
                raise ValueError(f"the {name} cells must hold the spline's knots among their edges")
        self.h_axis, self.g_axis = _axis(breaks_h), _axis(breaks_g)
        self.coefficients = np.ascontiguousarray(
            np.stack([self._cell_polynomials(s) for s in splines], axis=2)
        )  # (cells along h, cells along g, K, 4, 4): c[a, b] multiplies t^a u^b

    def _cell_polynomials(self, spline: RectBivariateSpline) -> Array:
        """``(I, J, 4, 4)``: each cell's polynomial, from scipy's values at 4 x 4 points of the cell."""
        (breaks_h, inv_h, _), (breaks_g, inv_g, _) = self.h_axis, self.g_axis
        # A cell's last sample can round past the next break: keep the samples non-decreasing, as scipy's
        # grid evaluation needs (a shift of one rounding unit).
        h = np.maximum.accumulate((breaks_h[:-1, np.newaxis] + SAMPLES / inv_h[:, np.newaxis]).ravel())
        g = np.maximum.accumulate((breaks_g[:-1, np.newaxis] + SAMPLES / inv_g[:, np.newaxis]).ravel())
        values = spline(h, g, grid=True).reshape(inv_h.size, DEGREE + 1, inv_g.size, DEGREE + 1)
        inverse = np.linalg.inv(np.vander(SAMPLES, DEGREE + 1, increasing=True))  # samples -> power coefficients
        return np.einsum("pa,iajb,qb->ijpq", inverse, values, inverse)

    @property
    def data(self) -> SplineData:
        """What the compiled kernels take for these splines (:class:`SplineData`)."""
        return SplineData(*self.h_axis, *self.g_axis, self.coefficients)

    def __call__(self, h: Array, g: Array, *, order: int = 1, which: slice = slice(None)) -> Array:
        """``(K, T, *shape)``: each spline's value (``order=0``, T = 1), with d/dh and d/dg (``order=1``, T =
        3), and with d2/dh2, d2/dhdg, d2/dg2 (``order=2``, T = 6), at the points (h, g) broadcast together;
        ``which`` picks a contiguous range of the splines (default all)."""
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2, got {order!r}")
        h, g = np.asarray(h, dtype=float), np.asarray(g, dtype=float)
        if h.shape != g.shape:
            h, g = np.broadcast_arrays(h, g)
        shape = h.shape
        hf, gf = np.ascontiguousarray(h.ravel()), np.ascontiguousarray(g.ravel())
        chosen = range(self.coefficients.shape[2])[which]
        if chosen.step != 1:
            raise ValueError(f"which must pick a contiguous range of the splines, got {which!r}")
        out = np.empty((len(chosen), (1, 3, 6)[order], hf.size))
        _evaluate(*self.data, chosen.start if len(chosen) else 0, hf, gf, out)
        return out.reshape(*out.shape[:2], *shape)
