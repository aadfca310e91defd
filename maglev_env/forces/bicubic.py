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
def _basis(knots: Array, i: int, x: float, values: Array, slopes: Array, scratch: Array) -> None:
    """The four non-zero cubic basis functions at ``x`` (span ``i``) and their first derivatives
    (``scratch (3, DEGREE + 1)``: work space)."""
    left, right, quadratic = scratch[0], scratch[1], scratch[2]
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
        if j == DEGREE - 1:
            for r in range(DEGREE):
                quadratic[r] = values[r]
    # dN_{m,3}/dx = 3 (N_{m,2} / (t_{m+3} - t_m) - N_{m+1,2} / (t_{m+4} - t_{m+1})), m = i - 3 + r.
    for r in range(DEGREE + 1):
        m = i - DEGREE + r
        slope = 0.0
        if r >= 1:
            slope += quadratic[r - 1] / (knots[m + DEGREE] - knots[m])
        if r <= DEGREE - 1:
            slope -= quadratic[r] / (knots[m + DEGREE + 1] - knots[m + 1])
        slopes[r] = DEGREE * slope


@kernel
def _evaluate(tx: Array, ty: Array, coefficients: Array, h: Array, g: Array, derivatives: bool, out: Array) -> None:
    """``out (K, 3, P)``: value, d/dh and d/dg of K splines at P points (derivatives only if asked)."""
    n_splines, nx, ny = coefficients.shape
    bx, dbx = np.empty(DEGREE + 1), np.empty(DEGREE + 1)
    by, dby = np.empty(DEGREE + 1), np.empty(DEGREE + 1)
    scratch = np.empty((3, DEGREE + 1))
    for p in range(h.size):
        x = min(max(h[p], tx[DEGREE]), tx[nx])
        y = min(max(g[p], ty[DEGREE]), ty[ny])
        i = _span(tx, nx, x)
        j = _span(ty, ny, y)
        _basis(tx, i, x, bx, dbx, scratch)
        _basis(ty, j, y, by, dby, scratch)
        for k in range(n_splines):
            value = 0.0
            d_h = 0.0
            d_g = 0.0
            for a in range(DEGREE + 1):
                row = i - DEGREE + a
                inner = 0.0
                inner_g = 0.0
                for b in range(DEGREE + 1):
                    c = coefficients[k, row, j - DEGREE + b]
                    inner += by[b] * c
                    inner_g += dby[b] * c
                value += bx[a] * inner
                if derivatives:
                    d_h += dbx[a] * inner
                    d_g += bx[a] * inner_g
            out[k, 0, p] = value
            out[k, 1, p] = d_h
            out[k, 2, p] = d_g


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

    def __call__(self, h: Array, g: Array, *, derivatives: bool = True) -> Array:
        """``(K, 3, *shape)``: each spline's value, d/dh and d/dg at the points (h, g), broadcast together
        (zeros for the derivatives if ``derivatives=False``)."""
        h, g = np.broadcast_arrays(np.asarray(h, dtype=float), np.asarray(g, dtype=float))
        shape = h.shape
        hf, gf = np.ascontiguousarray(h.ravel()), np.ascontiguousarray(g.ravel())
        out = np.zeros((self.coefficients.shape[0], 3, hf.size))
        _evaluate(self.tx, self.ty, self.coefficients, hf, gf, derivatives, out)
        return out.reshape(self.coefficients.shape[0], 3, *shape)
