"""Eigen-analysis in python-control's vocabulary (``poles``, ``damp``) plus maglev's classification.

A linearised vehicle ``x_dot = A x`` is

* ``stable``: every eigenvalue has Re(s) <= tol (neutral undamped modes count as stable, as in the
  paper's Fig. 4 at h0 = 10 mm);
* ``flutter``: its least stable eigenvalue is an unstable complex pair (growing oscillation);
* ``divergence``: its least stable eigenvalue is unstable and real (static buckling-like drift).

The tolerance ``tol = abs_tol + rel_tol |s|`` absorbs the central-difference error of the linearisation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from maglev_env._jit import on_all_cores
from maglev_env.forces.base import Array
from maglev_env.physics.base import BatchedSystem
from maglev_env.physics.equilibrium import find_equilibrium
from maglev_env.physics.linearize import state_matrix

KINDS = ("stable", "flutter", "divergence")
ABS_TOL = 1.0e-6
"""Absolute tolerance on Re(s) (1/s)."""
REL_TOL = 1.0e-6
"""Tolerance on Re(s) relative to |s|."""
DOMINANT_FRACTION = 0.3
"""A coordinate is dominant in a mode if its scaled amplitude is at least this fraction of the largest."""


PARALLEL_EIG = 2048
"""Batches of at least this many matrices are eigen-decomposed on all cores."""


def eig(a: Array) -> tuple[Array, Array]:
    """``numpy.linalg.eig`` of a batch ``(N, n, n)``, in blocks on all cores from :data:`PARALLEL_EIG`
    matrices (:func:`~maglev_env._jit.on_all_cores`; each matrix is solved alone either way: same results)."""
    a = np.asarray(a, dtype=float)
    parts: dict[int, tuple[Array, Array]] = {}

    def rows(start: int, stop: int) -> None:
        parts[start] = np.linalg.eig(a[start:stop])

    on_all_cores(rows, len(a), PARALLEL_EIG)
    blocks = [parts[start] for start in sorted(parts)]
    return np.concatenate([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks])


def poles(a: Array) -> Array:
    """Eigenvalues of ``A`` ``(N, nx, nx) -> (N, nx)`` (complex)."""
    return np.linalg.eigvals(np.asarray(a, dtype=float))


def damp(a_or_poles: Array) -> tuple[Array, Array, Array]:
    """Natural frequencies (rad/s), damping ratios and poles, as ``control.damp`` returns them.

    ``wn = |s|``, ``zeta = -Re(s) / |s|`` (zeta = -1 for a real unstable pole, 1 for a stable one).
    Accepts ``A`` matrices ``(N, nx, nx)`` or poles ``(N, nx)``.
    """
    values = np.asarray(a_or_poles)
    s = poles(values) if values.ndim == 3 else values.astype(complex)
    wn = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(wn > 0.0, -s.real / np.where(wn > 0.0, wn, 1.0), -1.0)
    return wn, zeta, s


def mode_kinds(s: Array, abs_tol: float = ABS_TOL, rel_tol: float = REL_TOL) -> Array:
    """Per-eigenvalue kind index into :data:`KINDS` (0 stable, 1 flutter, 2 divergence)."""
    tol = abs_tol + rel_tol * np.abs(s)
    unstable = s.real > tol
    oscillatory = np.abs(s.imag) > tol
    return np.where(unstable, np.where(oscillatory, 1, 2), 0)


def classify(s: Array, abs_tol: float = ABS_TOL, rel_tol: float = REL_TOL) -> Array:
    """System kind per row ``(N,)`` of strings: the kind of its least stable eigenvalue."""
    s = np.atleast_2d(s)
    kinds = mode_kinds(s, abs_tol, rel_tol)
    worst = np.argmax(s.real, axis=1)
    return np.array(KINDS, dtype=object)[kinds[np.arange(s.shape[0]), worst]]


def spectral_abscissa(s: Array) -> Array:
    """Largest real part per row (1/s): the growth rate of the least stable mode."""
    return np.max(np.atleast_2d(s).real, axis=1)


@dataclass(frozen=True)
class Mode:
    """One eigenvalue (one per complex-conjugate pair) and what moves in it."""

    eigenvalue: complex
    frequency_hz: float
    damping_ratio: float
    dominant: list[str]
    kind: str
    participation: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)],
            "frequency_hz": float(self.frequency_hz),
            "damping_ratio": float(self.damping_ratio),
            "dominant": list(self.dominant),
            "kind": self.kind,
            "participation": {k: float(v) for k, v in self.participation.items()},
        }


@dataclass(frozen=True)
class StabilityReport:
    """Eigen-analysis of one linearised operating point."""

    classification: str
    spectral_abscissa: float
    modes: list[Mode]
    eigenvalues: Array

    def to_dict(self) -> dict[str, Any]:
        return {
            "classification": self.classification,
            "spectral_abscissa": float(self.spectral_abscissa),
            "modes": [m.to_dict() for m in self.modes],
        }

    def table(self) -> str:
        """A readable table of the modes."""
        lines = [
            f"classification: {self.classification}   spectral abscissa: {self.spectral_abscissa:+.4f} 1/s",
            f"{'mode':>4}  {'Re(s) 1/s':>11}  {'Im(s) rad/s':>11}  {'f_n Hz':>8}  {'zeta':>8}  {'kind':<10}  dominant",
        ]
        for i, m in enumerate(self.modes, 1):
            lines.append(
                f"{i:>4}  {m.eigenvalue.real:>+11.4f}  {m.eigenvalue.imag:>11.4f}  {m.frequency_hz:>8.3f}  "
                f"{m.damping_ratio:>+8.4f}  {m.kind:<10}  {', '.join(m.dominant)}"
            )
        return "\n".join(lines)


def participation(vectors: Array, nq: int, scales: Array) -> Array:
    """Scaled coordinate amplitudes of eigenvectors, normalised to max 1: ``(N, nq, nx)``.

    ``vectors`` are ``(N, nx, nx)`` columns from ``numpy.linalg.eig``; positions are the first ``nq``
    entries, multiplied by ``scales (N, nq)`` (1 for translations, a radius for rotations).
    """
    amplitude = np.abs(vectors[:, :nq, :]) * scales[:, :, np.newaxis]
    return amplitude / np.maximum(amplitude.max(axis=1, keepdims=True), 1e-300)


def analyse(system: BatchedSystem, x0: Array | None = None) -> list[StabilityReport]:
    """Linearise at ``x0`` (default: the equilibrium) and report modes for every row."""
    x0 = find_equilibrium(system) if x0 is None else x0
    a = state_matrix(system, x0)
    return reports_from_matrices(a, system.dof_names, system.dof_scales)


def reports_from_matrices(a: Array, dof_names: tuple[str, ...], scales: Array) -> list[StabilityReport]:
    """Per-row :class:`StabilityReport` of state matrices ``A (N, nx, nx)``."""
    s, vectors = eig(a)
    nq = len(dof_names)
    share = participation(vectors, nq, scales)
    kinds = mode_kinds(s)
    wn, zeta, _ = damp(s)
    system_kind = classify(s)
    abscissa = spectral_abscissa(s)
    reports = []
    for n in range(a.shape[0]):
        tol = ABS_TOL + REL_TOL * np.abs(s[n])
        keep = [j for j in range(s.shape[1]) if s[n, j].imag >= -tol[j]]
        # Of a conjugate pair with |Im| below tol (rounding), keep one.
        chosen: list[int] = []
        for j in sorted(keep, key=lambda j: (wn[n, j], -s[n, j].real)):
            if any(abs(s[n, j] - s[n, k]) <= tol[j] and abs(s[n, j].imag) <= tol[j] for k in chosen):
                continue
            chosen.append(j)
        modes = [
            Mode(
                eigenvalue=complex(s[n, j]),
                frequency_hz=float(wn[n, j] / (2.0 * np.pi)),
                damping_ratio=float(zeta[n, j]),
                dominant=[dof_names[i] for i in range(nq) if share[n, i, j] >= DOMINANT_FRACTION],
                kind=KINDS[kinds[n, j]],
                participation={dof_names[i]: float(share[n, i, j]) for i in range(nq)},
            )
            for j in chosen
        ]
        reports.append(
            StabilityReport(
                classification=str(system_kind[n]),
                spectral_abscissa=float(abscissa[n]),
                modes=modes,
                eigenvalues=s[n],
            )
        )
    return reports
