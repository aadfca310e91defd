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
from scipy.special import expit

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

    def _edge_shape(self, g: Array) -> tuple[Array, Array, Array]:
        """E(g) - 1 and its first two derivatives (logistic edge loss)."""
        t = self.terms
        if t.edge_fraction == 0.0:
            zero = np.zeros_like(g)
            return zero, zero, zero
        offset = math.log(t.edge_fraction / (t.edge_saturation - t.edge_fraction))
        s = expit((g - t.edge_gap) / t.edge_length + offset)
        ds = s * (1.0 - s) / t.edge_length
        d2s = ds * (1.0 - 2.0 * s) / t.edge_length
        return -t.edge_saturation * s, -t.edge_saturation * ds, -t.edge_saturation * d2s

    def quasi_static(self, h: Array, g: Array, cond: ForceConditions, *, derivatives: bool = True) -> tuple[Array, ...]:
        """Quasi-static lift and guidance and their gap derivatives (before lag and drag); with
        ``derivatives=False`` the four derivatives are ``None`` and not computed (the step without lag)."""
        st = self.static_map.evaluate(h, g, derivatives=derivatives)
        lift, guidance = st.lift, st.guidance
        lift_dh, lift_dg, guidance_dh, guidance_dg = st.lift_dh, st.lift_dg, st.guidance_dh, st.guidance_dg
        if self.terms.edge_fraction > 0.0:
            # U_edge = e(g) U(h, g), e = E - 1;  F_L = -dU_edge/dh,  F_G = -dU_edge/dg.
            e, de, d2e = self._edge_shape(g)
            u = self.static_map.lift_potential(h, g, second_order=derivatives)
            lift = lift - e * u.u_h
            guidance = guidance - (de * u.u + e * u.u_g)
            if derivatives:
                lift_dh = lift_dh - e * u.u_hh
                lift_dg = lift_dg - (de * u.u_h + e * u.u_hg)
                guidance_dh = guidance_dh - (de * u.u_h + e * u.u_hg)
                guidance_dg = guidance_dg - (d2e * u.u + 2.0 * de * u.u_g + e * u.u_gg)
        s = cond.speed_factor
        lift, guidance = s * lift, s * guidance
        if derivatives:
            lift_dh, lift_dg, guidance_dh, guidance_dg = s * lift_dh, s * lift_dg, s * guidance_dh, s * guidance_dg
        if self.terms.circulation != 0.0:
            c = cond.circulation
            guidance = guidance + c * (h - cond.h_ref)
            lift = lift - c * (g - cond.g_ref)
            if derivatives:
                guidance_dh = guidance_dh + c
                lift_dg = lift_dg - c
        return lift, guidance, lift_dh, lift_dg, guidance_dh, guidance_dg

    def forces(self, h: Array, g: Array, h_rate: Array, g_rate: Array, cond: ForceConditions) -> MagnetForces:
        lagged = self.terms.lift_lag_factor > 0.0 or self.terms.guidance_lag_factor > 0.0
        lift, guidance, lift_dh, lift_dg, guidance_dh, guidance_dg = self.quasi_static(h, g, cond, derivatives=lagged)
        if self.terms.lift_lag_factor > 0.0:
            lift = lift - cond.lift_lag * (lift_dh * h_rate + lift_dg * g_rate)
        if self.terms.guidance_lag_factor > 0.0:
            guidance = guidance - cond.guidance_lag * (guidance_dh * h_rate + guidance_dg * g_rate)
        if self.drag_model == "table":
            drag = cond.speed_factor * self.static_map.drag(h, g)
        else:
            drag = cond.drag_ratio * (lift + guidance)
        return MagnetForces(lift=lift, guidance=guidance, drag=drag)
