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


@kernel
def _derivative(knots: Array, i: int, degree: int, lower: Array, out: Array) -> None:
    """Derivatives of the ``degree + 1`` non-zero basis functions of span ``i`` from the ``degree``
    functions one degree lower (or their derivatives): ``dN_{m,p} = p (N_{m,p-1} / (t_{m+p} - t_m) -
    N_{m+1,p-1} / (t_{m+p+1} - t_{m+1}))``, m = i - p + r (terms with an empty knot interval vanish)."""
    for r in range(degree + 1):
        m = i - degree + r
        total = 0.0
        if r >= 1 and knots[m + degree] > knots[m]:
            total += lower[r - 1] / (knots[m + degree] - knots[m])
        if r <= degree - 1 and knots[m + degree + 1] > knots[m + 1]:
            total -= lower[r] / (knots[m + degree + 1] - knots[m + 1])
        out[r] = degree * total


@kernel
def _basis(knots: Array, i: int, x: float, order: int, ders: Array, scratch: Array) -> None:
    """``ders[d, r]``: the d-th derivative (d <= ``order`` <= 2) of the four non-zero cubic basis
    functions at ``x`` in span ``i`` (de Boor-Cox, The NURBS Book A2.2); ``scratch (6, 4)``: work space."""
    left, right, values = scratch[0], scratch[1], ders[0]
    linear, quadratic, d_quadratic = scratch[2], scratch[3], scratch[4]
    values[0] = 1.0
    for j in range(1, DEGREE + 1):
        left[j] = x - knots[i + 1 - j]
        right[j] = knots[i + j] - x
        saved = 0.0
        for r in range(j):
            temp = values[r] / (right[r + 1] + left[j - r])
            values[r] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        values[j] = saved
        if j == 1:
            linear[0], linear[1] = values[0], values[1]
        elif j == 2:
            quadratic[0], quadratic[1], quadratic[2] = values[0], values[1], values[2]
    if order >= 1:
        _derivative(knots, i, DEGREE, quadratic, ders[1])
    if order >= 2:
        _derivative(knots, i, DEGREE - 1, linear, d_quadratic)
        _derivative(knots, i, DEGREE, d_quadratic, ders[2])


ORDER_TERMS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
"""Derivative orders (d/dh, d/dg) of the outputs, in output order: value, first, then second derivatives."""


@kernel
def _evaluate(tx: Array, ty: Array, coefficients: Array, h: Array, g: Array, order: int, out: Array) -> None:
    """``out (K, T, P)``: the first T of :data:`ORDER_TERMS` (1, 3 or 6 for ``order`` 0, 1, 2) of K splines
    at P points."""
    n_splines, nx, ny = coefficients.shape
    n_terms = out.shape[1]
    bx, by = np.zeros((3, DEGREE + 1)), np.zeros((3, DEGREE + 1))
    scratch = np.empty((6, DEGREE + 1))
    dh = (0, 1, 0, 2, 1, 0)
    dg = (0, 0, 1, 0, 1, 2)
    for p in range(h.size):
        x = min(max(h[p], tx[DEGREE]), tx[nx])
        y = min(max(g[p], ty[DEGREE]), ty[ny])
        i = _span(tx, nx, x)
        j = _span(ty, ny, y)
        _basis(tx, i, x, order, bx, scratch)
        _basis(ty, j, y, order, by, scratch)
        for k in range(n_splines):
            for t in range(n_terms):
                total = 0.0
                for a in range(DEGREE + 1):
                    row = i - DEGREE + a
                    inner = 0.0
                    for b in range(DEGREE + 1):
                        inner += by[dg[t], b] * coefficients[k, row, j - DEGREE + b]
                    total += bx[dh[t], a] * inner
                out[k, t, p] = total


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

    def __call__(self, h: Array, g: Array, *, order: int = 1) -> Array:
        """``(K, T, *shape)``: each spline's value (``order=0``, T = 1), with d/dh and d/dg (``order=1``, T =
        3), and with d2/dh2, d2/dhdg, d2/dg2 (``order=2``, T = 6), at the points (h, g) broadcast together."""
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2, got {order!r}")
        h, g = np.asarray(h, dtype=float), np.asarray(g, dtype=float)
        if h.shape != g.shape:
            h, g = np.broadcast_arrays(h, g)
        shape = h.shape
        hf, gf = np.ascontiguousarray(h.ravel()), np.ascontiguousarray(g.ravel())
        out = np.empty((self.coefficients.shape[0], (1, 3, 6)[order], hf.size))
        _evaluate(self.tx, self.ty, self.coefficients, hf, gf, order, out)
        return out.reshape(*out.shape[:2], *shape)
