"""The EDS force model: a static map, a thin-sheet speed law and the motion-dependent terms.

Per magnet, with local gaps ``h`` (vertical) and ``g`` (lateral), all batch-first ``(N, n_magnets)``:

1. **Static map** F_L(h, g), F_G(g, h) (:mod:`maglev_env.forces.static_map`), either perfect-conductor
   (scaled by a thin-sheet speed factor S(v), physics note 4.1) or measured at the operating speed.
2. **Edge decentering** (physics note 4.4): a conservative potential ``U_edge = (E(g) - 1) U(h, g)``,
   ``U = int_h^inf F_L dh'``, so the lift falls by the factor E(g) as the magnet moves toward the inner edge
   of the horizontal leg and a matching lateral force pushes it there. *Departure from the note:* the note's
   ``E = 1 - eps exp((g - g_e)/l)`` turns the lift negative a few ``l`` past ``g_e`` (at g = 45 mm for the
   prototype values), which a nonlinear run reaches; here E is a logistic with the same value ``1 - eps`` at
   ``g_e`` and the same e-folding length ``l`` below it (its tail is ``eps sat / (sat - eps)`` times the
   note's), saturating at ``1 - edge_saturation`` (``sat``).
3. **Circulatory cross-stiffness** (physics note 4.5): ``F_G += S_c (h - h_ref)``, ``F_L -= S_c (g - g_ref)``,
   ``S_c = eta_c |dF_G/dg|(h_ref, g_ref)`` of the static map alone (speed-scaled, without the edge term),
   at the design gaps: a curl field, the only way coupled-mode (stiffness) flutter can
   arise (a potential field has dF_L/dg = dF_G/dh).
4. **Eddy-current lag** (physics note 4.6): ``tau dF/dt + F = F_qs(q)``, kept to first order in tau*omega
   as ``F = F_qs - tau (dF_qs/dh h_dot + dF_qs/dg g_dot)``, i.e. the damping matrix ``C = -tau K``. This
   keeps the state purely mechanical; at the calibrated tau ~ 2 ms and omega ~ 50 rad/s the neglected
   terms are O((tau omega)^2) ~ 1 %. ``tau = kappa mu0 sigma d / (2 k)`` with k = pi / (magnet width) for
   lift and pi / (magnet length) for guidance.
5. **Drag** along -x: ``(w / v)(F_L + F_G)`` for a thin sheet (Davis, via Saslow 1992), or the table's.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from maglev_env._jit import kernel
from maglev_env.forces.base import Array, ForceConditions, MagnetForces
from maglev_env.forces.static_map import SplineForceMap
from maglev_env.params import _check
from maglev_env.units import MM, MU0

SPEED_FACTORS = ("thin_sheet_dipole", "thin_sheet_2d", "none")
"""How the static map scales with speed: ``1 - w / sqrt(v^2 + w^2)`` (3-D dipole over a thin sheet),
``v^2 / (v^2 + w^2)`` (2-D line current / one Fourier mode), or not at all (a table measured at speed)."""
DRAG_MODELS = ("thin_sheet", "table")

LIFT_WAVELENGTH = 2 * 25.4 * MM
"""Field wavelength 2 x magnet width behind the lift lag, k_L = 2 pi / wavelength (physics note 4.6)."""
GUIDANCE_WAVELENGTH = 2 * 50.8 * MM
"""Field wavelength 2 x magnet length behind the guidance lag."""


@dataclass(frozen=True)
class MotionTerms:
    """Parameters of the terms beyond the static map (all default to off)."""

    edge_fraction: float = 0.0
    """eps: fraction of lift lost at ``edge_gap`` (-)."""
    edge_gap: float = 25.0 * MM
    """g_e (m)."""
    edge_length: float = 4.0 * MM
    """l: e-folding length of the edge loss below ``edge_gap`` (m)."""
    edge_saturation: float = 0.5
    """Largest fraction of lift the edge can take (-), reached far past ``edge_gap``."""
    circulation: float = 0.0
    """eta_c: circulatory cross-stiffness in units of the guidance stiffness |dF_G/dg| (-)."""
    lift_lag_factor: float = 0.0
    """kappa_L: lift lag in units of mu0 sigma d / (2 k_L) (-)."""
    guidance_lag_factor: float = 0.0
    """kappa_G: guidance lag in units of mu0 sigma d / (2 k_G) (-)."""

    def __post_init__(self) -> None:
        _check("edge_fraction", self.edge_fraction, 0.0, 0.99, low_open=False)
        _check("edge_saturation", self.edge_saturation, 0.0, 1.0)
        if self.edge_fraction >= self.edge_saturation:
            raise ValueError(
                f"edge_fraction = {self.edge_fraction!r} must be below edge_saturation = {self.edge_saturation!r}"
            )
        _check("edge_gap", self.edge_gap, 0.0, 0.2)
        _check("edge_length", self.edge_length, 0.0, 0.2)
        _check("circulation", self.circulation, -10.0, 10.0, low_open=False)
        _check("lift_lag_factor", self.lift_lag_factor, 0.0, 100.0, low_open=False)
        _check("guidance_lag_factor", self.guidance_lag_factor, 0.0, 100.0, low_open=False)

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> MotionTerms:
        """Build from a mapping, rejecting unknown keys with the list of valid ones."""
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(values) - set(valid))
        if unknown:
            raise ValueError(f"unknown motion-term parameters {unknown}; valid: {valid}")
        return cls(**values)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def _column(values: Array) -> Array:
    return np.asarray(values, dtype=float).reshape(-1, 1)


def speed_factor(kind: str, speed: Array, drag_peak_speed: Array) -> Array:
    """Thin-sheet speed factor S(v) for a drag-peak speed w = 2 / (mu0 sigma d) (physics note 4.1)."""
    v, w = np.asarray(speed, float), np.asarray(drag_peak_speed, float)
    if kind == "thin_sheet_dipole":
        return 1.0 - w / np.sqrt(v**2 + w**2)
    if kind == "thin_sheet_2d":
        return v**2 / (v**2 + w**2)
    if kind == "none":
        return np.ones_like(v * w)
    raise ValueError(f"unknown speed factor {kind!r}; valid: {list(SPEED_FACTORS)}")


@kernel
def _quasi_static_kernel(
    splines: Array,
    h: Array,
    g: Array,
    speed_factor: Array,
    circulation: Array,
    h_ref: Array,
    g_ref: Array,
    per_row: int,
    edge: bool,
    saturation: float,
    edge_gap: float,
    edge_length: float,
    offset: float,
    circulatory: bool,
    derivatives: bool,
    rates: Array,
    lift_lag: Array,
    guidance_lag: Array,
    drag_ratio: Array,
    lift_lagged: bool,
    guidance_lagged: bool,
    out: Array,
) -> None:
    """Terms 1-3 of the module docstring at every point: ``out (6, P)`` = lift, guidance, dL/dh, dL/dg,
    dG/dh, dG/dg. ``splines (K, T, P)``: the static map's lift, guidance (and the lift potential U if
    ``edge``) with their derivatives (:data:`~maglev_env.forces.bicubic.ORDER_TERMS`); conditions ``(R, 1)``
    per row (``per_row`` points each, or one row for all).

    Edge: ``U_edge = e(g) U(h, g)`` with ``e = E - 1 = -sat s``, ``s`` the logistic of ``(g - g_e)/l + offset``;
    ``F_L = -dU_edge/dh``, ``F_G = -dU_edge/dg``. Speed: the factor S multiplies the static map. Circulation:
    ``F_G += S_c (h - h_ref)``, ``F_L -= S_c (g - g_ref)``.

    With ``out`` of three rows instead (the forces): terms 4-5 as well, ``out (3, P)`` = lift and guidance with
    the eddy-current lag where switched on (``rates (2, P)``: h_dot, g_dot) and the thin-sheet drag
    ``drag_ratio (F_L + F_G)`` (replaced by the caller for a table's drag)."""
    for p in range(h.size):
        k = p // per_row if speed_factor.shape[0] > 1 else 0
        lift, guidance = splines[0, 0, p], splines[1, 0, p]
        l_h = l_g = g_h = g_g = 0.0
        if derivatives:
            l_h, l_g, g_h, g_g = splines[0, 1, p], splines[0, 2, p], splines[1, 1, p], splines[1, 2, p]
        if edge:
            s = 1.0 / (1.0 + np.exp(-((g[p] - edge_gap) / edge_length + offset)))
            e = -saturation * s
            de = e * (1.0 - s) / edge_length
            d2e = de * (1.0 - 2.0 * s) / edge_length
            u, u_h, u_g = splines[2, 0, p], splines[2, 1, p], splines[2, 2, p]
            lift -= e * u_h
            guidance -= de * u + e * u_g
            if derivatives:
                u_hh, u_hg, u_gg = splines[2, 3, p], splines[2, 4, p], splines[2, 5, p]
                l_h -= e * u_hh
                l_g -= de * u_h + e * u_hg
                g_h -= de * u_h + e * u_hg
                g_g -= d2e * u + 2.0 * de * u_g + e * u_gg
        factor = speed_factor[k, 0]
        lift, guidance = factor * lift, factor * guidance
        l_h, l_g, g_h, g_g = factor * l_h, factor * l_g, factor * g_h, factor * g_g
        if circulatory:
            c = circulation[k, 0]
            guidance += c * (h[p] - h_ref[k, 0])
            lift -= c * (g[p] - g_ref[k, 0])
            g_h += c
            l_g -= c
        if out.shape[0] == 6:
            out[0, p], out[1, p], out[2, p], out[3, p], out[4, p], out[5, p] = lift, guidance, l_h, l_g, g_h, g_g
        else:
            if lift_lagged:
                lift -= lift_lag[k, 0] * (l_h * rates[0, p] + l_g * rates[1, p])
            if guidance_lagged:
                guidance -= guidance_lag[k, 0] * (g_h * rates[0, p] + g_g * rates[1, p])
            out[0, p], out[1, p], out[2, p] = lift, guidance, drag_ratio[k, 0] * (lift + guidance)


class EDSForceModel:
    """Static map + speed law + motion-dependent terms, evaluated per magnet (see the module docstring).

    :param name: registry or preset name, for reports.
    :param static_map: the static force map.
    :param speed_law: one of :data:`SPEED_FACTORS`.
    :param drag_model: ``"thin_sheet"`` or ``"table"`` (needs a ``drag_N`` column).
    :param terms: motion-dependent terms.
    """

    def __init__(
        self,
        name: str,
        static_map: SplineForceMap,
        *,
        speed_law: str = "thin_sheet_dipole",
        drag_model: str = "thin_sheet",
        terms: MotionTerms | None = None,
    ) -> None:
        if speed_law not in SPEED_FACTORS:
            raise ValueError(f"unknown speed_law {speed_law!r}; valid: {list(SPEED_FACTORS)}")
        if drag_model not in DRAG_MODELS:
            raise ValueError(f"unknown drag_model {drag_model!r}; valid: {list(DRAG_MODELS)}")
        if drag_model == "table" and not static_map.has_drag:
            raise ValueError("drag_model='table' needs a force table with a drag_N column")
        self.name = name
        self.static_map = static_map
        self.speed_law = speed_law
        self.drag_model = drag_model
        self.terms = terms if terms is not None else MotionTerms()

    def __repr__(self) -> str:
        return (
            f"EDSForceModel(name={self.name!r}, table={self.static_map.table.source!r}, "
            f"speed_law={self.speed_law!r}, drag_model={self.drag_model!r}, terms={self.terms})"
        )

    def valid_gaps(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self.static_map.valid_gaps()

    def conditions(
        self, *, speed: Array, conductivity: Array, thickness: Array, h_ref: Array, g_ref: Array
    ) -> ForceConditions:
        v, sigma, d = _column(speed), _column(conductivity), _column(thickness)
        h_ref, g_ref = _column(h_ref), _column(g_ref)
        w = 2.0 / (MU0 * sigma * d)
        factor = speed_factor(self.speed_law, v, w)
        stiffness = self.static_map.evaluate(h_ref, g_ref).guidance_dg
        circulation = self.terms.circulation * np.abs(stiffness) * factor
        base_lag = MU0 * sigma * d / 2.0
        lift_lag = self.terms.lift_lag_factor * base_lag / (2.0 * math.pi / LIFT_WAVELENGTH)
        guidance_lag = self.terms.guidance_lag_factor * base_lag / (2.0 * math.pi / GUIDANCE_WAVELENGTH)
        return ForceConditions(
            speed=v,
            speed_factor=factor,
            drag_ratio=w / v,
            h_ref=h_ref,
            g_ref=g_ref,
            circulation=circulation,
            lift_lag=lift_lag,
            guidance_lag=guidance_lag,
        )

    def _terms(
        self, h: Array, g: Array, cond: ForceConditions, derivatives: bool, rates: tuple[Array, Array] | None = None
    ) -> tuple[tuple[int, ...], Array]:
        """One compiled spline pass and one compiled combination (:func:`_quasi_static_kernel`): the six
        quasi-static outputs, or with ``rates`` the three forces. Returns the gaps' shape and ``(6 or 3, P)``."""
        t = self.terms
        edge = t.edge_fraction > 0.0
        order = (2 if edge else 1) if derivatives else (1 if edge else 0)
        h, g = np.asarray(h, dtype=float), np.asarray(g, dtype=float)
        if h.shape != g.shape:
            h, g = np.broadcast_arrays(h, g)
        shape = h.shape
        rows = cond.speed_factor.shape[0]
        if rows > 1 and (h.ndim != 2 or h.shape[0] != rows):
            raise ValueError(f"gaps of shape {shape} for conditions of {rows} rows; expected ({rows}, n_magnets)")
        splines = self.static_map.splines(h, g, order=order, potential=edge)
        if rates is None:
            rate_array, out = np.empty((2, 0)), np.empty((6, h.size))
        else:
            rate_array = np.empty((2, h.size))
            rate_array[0], rate_array[1] = np.ravel(rates[0]), np.ravel(rates[1])
            out = np.empty((3, h.size))
        _quasi_static_kernel(
            splines.reshape(*splines.shape[:2], -1),
            np.ascontiguousarray(h.ravel()),
            np.ascontiguousarray(g.ravel()),
            cond.speed_factor,
            cond.circulation,
            cond.h_ref,
            cond.g_ref,
            shape[1] if h.ndim == 2 else max(h.size, 1),
            edge,
            t.edge_saturation,
            t.edge_gap,
            t.edge_length,
            math.log(t.edge_fraction / (t.edge_saturation - t.edge_fraction)) if edge else 0.0,
            t.circulation != 0.0,
            derivatives,
            rate_array,
            cond.lift_lag,
            cond.guidance_lag,
            cond.drag_ratio,
            t.lift_lag_factor > 0.0,
            t.guidance_lag_factor > 0.0,
            out,
        )
        return shape, out

    def quasi_static(self, h: Array, g: Array, cond: ForceConditions, *, derivatives: bool = True) -> tuple[Array, ...]:
        """Quasi-static lift and guidance and their gap derivatives (before lag and drag); with
        ``derivatives=False`` the four derivatives are ``None`` and not computed (the step without lag)."""
        shape, out = self._terms(h, g, cond, derivatives)
        values = [v.reshape(shape) for v in out]
        if not derivatives:
            return values[0], values[1], None, None, None, None
        return tuple(values)

    def forces(self, h: Array, g: Array, h_rate: Array, g_rate: Array, cond: ForceConditions) -> MagnetForces:
        lagged = self.terms.lift_lag_factor > 0.0 or self.terms.guidance_lag_factor > 0.0
        shape, out = self._terms(h, g, cond, lagged, rates=(h_rate, g_rate))
        lift, guidance, drag = (v.reshape(shape) for v in out)
        if self.drag_model == "table":
            drag = cond.speed_factor * self.static_map.drag(h, g)
        return MagnetForces(lift=lift, guidance=guidance, drag=drag)
