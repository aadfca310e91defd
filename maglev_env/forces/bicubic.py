"""Compiled evaluation of scipy's bicubic force splines (issue 6): same knots, same coefficients.

scipy's ``RectBivariateSpline`` fits the force tables and stays the reference; evaluating it costs about
17 us of Python overhead per call, and the force model needs six calls (lift, guidance and their four
first derivatives) per ``rhs``. :class:`TensorSplines` evaluates several splines that share their knots in
one numba-compiled pass: the B-spline basis at each point (de Boor-Cox, The NURBS Book A2.2) is computed once
and contracted with every spline's coefficients. Arguments outside the knot range are clamped to it, as
fitpack clamps them. Compiled code is cached on disk (``cache=True``), so only the first import compiles.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import RectBivariateSpline

from maglev_env._jit import kernel
from maglev_env.forces.base import Array

DEGREE = 3


@kernel
def _span(knots: Array, n_coefficients: int, x: float) -> int:
    """Index i with knots[i] <= x < knots[i + 1] among the cubic spans (the last span includes its end)."""
    low, high = DEGREE, n_coefficients
    if x >= knots[high]:
        return high - 1
    while high - low > 1:
        middle = (low + high) // 2
        if x < knots[middle]:
            high = middle
        else:
            low = middle
    return low


def reciprocal_spacings(knots: Array) -> Array:
    """``inv[d, m] = 1 / (t[m + d] - t[m])`` for d = 0..3 (0 where the interval is empty): the kernels
    multiply by these instead of dividing (divisions dominated the basis evaluation)."""
    inv = np.zeros((DEGREE + 1, knots.size))
    for d in range(1, DEGREE + 1):
        spacing = knots[d:] - knots[:-d]
        inv[d, : knots.size - d] = np.divide(1.0, spacing, out=np.zeros_like(spacing), where=spacing > 0.0)
    return inv


@kernel
def _derivative(inv: Array, i: int, degree: int, lower: Array, lower_row: int, out: Array, out_row: int) -> None:
    """Derivatives of the ``degree + 1`` non-zero basis functions of span ``i`` from the ``degree``
    functions one degree lower (or their derivatives) in ``lower[lower_row]``, into ``out[out_row]``:
    ``dN_{m,p} = p (N_{m,p-1} / (t_{m+p} - t_m) - N_{m+1,p-1} / (t_{m+p+1} - t_{m+1}))``, m = i - p + r
    (terms with an empty knot interval vanish)."""
    for r in range(degree + 1):
        m = i - degree + r
        total = 0.0
        if r >= 1:
            total += lower[lower_row, r - 1] * inv[degree, m]
        if r <= degree - 1:
            total -= lower[lower_row, r] * inv[degree, m + 1]
        out[out_row, r] = degree * total


LEFT, RIGHT, LINEAR, QUADRATIC, D_QUADRATIC = 0, 1, 2, 3, 4
"""Rows of the basis work space."""


@kernel
def _basis(knots: Array, inv: Array, i: int, x: float, order: int, ders: Array, work: Array) -> None:
    """``ders[d, r]``: the d-th derivative (d <= ``order`` <= 2) of the four non-zero cubic basis
    functions at ``x`` in span ``i`` (de Boor-Cox, The NURBS Book A2.2); ``inv``: the knots'
    :func:`reciprocal_spacings`; ``work (5, 4)``: work space."""
    ders[0, 0] = 1.0
    for j in range(1, DEGREE + 1):
        work[LEFT, j] = x - knots[i + 1 - j]
        work[RIGHT, j] = knots[i + j] - x
        saved = 0.0
        for r in range(j):
            temp = ders[0, r] * inv[j, i + r + 1 - j]  # 1 / (right[r + 1] + left[j - r])
            ders[0, r] = saved + work[RIGHT, r + 1] * temp
            saved = work[LEFT, j - r] * temp
        ders[0, j] = saved
        if j < DEGREE:  # keep the degree-1 and degree-2 functions for the derivatives
            for r in range(j + 1):
                work[LINEAR if j == 1 else QUADRATIC, r] = ders[0, r]
    if order >= 1:
        _derivative(inv, i, DEGREE, work, QUADRATIC, ders, 1)
    if order >= 2:
        _derivative(inv, i, DEGREE - 1, work, LINEAR, work, D_QUADRATIC)
        _derivative(inv, i, DEGREE, work, D_QUADRATIC, ders, 2)


ORDER_TERMS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
"""Derivative orders (d/dh, d/dg) of the outputs, in output order: value, first, then second derivatives."""


@kernel
def _evaluate(
    tx: Array, ty: Array, inv_x: Array, inv_y: Array, coefficients: Array, h: Array, g: Array, order: int, out: Array
) -> None:
    """``out (K, T, P)``: the first T of :data:`ORDER_TERMS` (1, 3 or 6 for ``order`` 0, 1, 2) of K splines
    at P points."""
    n_splines, nx, ny = coefficients.shape
    bx, by = np.zeros((3, DEGREE + 1)), np.zeros((3, DEGREE + 1))
    work = np.empty((5, DEGREE + 1))
    for p in range(h.size):
        x = min(max(h[p], tx[DEGREE]), tx[nx])
        y = min(max(g[p], ty[DEGREE]), ty[ny])
        i = _span(tx, nx, x)
        j = _span(ty, ny, y)
        _basis(tx, inv_x, i, x, order, bx, work)
        _basis(ty, inv_y, j, y, order, by, work)
        for k in range(n_splines):
            value = d_h = d_g = d_hh = d_hg = d_gg = 0.0
            for a in range(DEGREE + 1):
                row = i - DEGREE + a
                s0 = s1 = s2 = 0.0
                for b in range(DEGREE + 1):
                    c = coefficients[k, row, j - DEGREE + b]
                    s0 += by[0, b] * c
                    s1 += by[1, b] * c
                    s2 += by[2, b] * c
                value += bx[0, a] * s0
                d_h += bx[1, a] * s0
                d_g += bx[0, a] * s1
                d_hh += bx[2, a] * s0
                d_hg += bx[1, a] * s1
                d_gg += bx[0, a] * s2
            out[k, 0, p] = value
            if order >= 1:
                out[k, 1, p], out[k, 2, p] = d_h, d_g
            if order >= 2:
                out[k, 3, p], out[k, 4, p], out[k, 5, p] = d_hh, d_hg, d_gg


class TensorSplines:
    """Several cubic ``RectBivariateSpline`` s on the same knots, evaluated together (compiled)."""

    def __init__(self, splines: list[RectBivariateSpline]) -> None:
        tx, ty = splines[0].get_knots()
        for spline in splines:
            kx, ky = spline.degrees
            sx, sy = spline.get_knots()
            if (kx, ky) != (DEGREE, DEGREE) or not (np.array_equal(sx, tx) and np.array_equal(sy, ty)):
                raise ValueError("TensorSplines needs bicubic splines on the same knots")
        # fitpack's full knot vectors carry the boundary knots DEGREE + 1 times.
        self.tx = np.ascontiguousarray(tx, dtype=float)
        self.ty = np.ascontiguousarray(ty, dtype=float)
        nx, ny = tx.size - DEGREE - 1, ty.size - DEGREE - 1
        self.coefficients = np.ascontiguousarray(np.stack([s.get_coeffs().reshape(nx, ny) for s in splines]))
        self.inv_x, self.inv_y = reciprocal_spacings(self.tx), reciprocal_spacings(self.ty)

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
        coefficients = self.coefficients[which]
        out = np.empty((coefficients.shape[0], (1, 3, 6)[order], hf.size))
        _evaluate(self.tx, self.ty, self.inv_x, self.inv_y, coefficients, hf, gf, order, out)
        return out.reshape(*out.shape[:2], *shape)
