"""Guideway irregularity: a seeded random profile of each floor and wall, passed over at the vehicle's speed.

Sinusoids with wavelengths 1-30 m and amplitudes proportional to the wavelength (a 1/k^2 displacement
spectrum); each magnet at longitudinal position ``x_i`` sees the profile at ``s = v t + x_i``. The offsets
close the magnets' gaps (``gap_offsets`` of the vehicles' ``rhs``).
"""

from __future__ import annotations

import numpy as np

from maglev_env._jit import kernel, row_kernel
from maglev_env.forces.base import Array

IRREGULARITY_WAVELENGTHS = np.geomspace(1.0, 30.0, 12)
"""Wavelengths (m) of the guideway-irregularity profile."""
WAVENUMBERS = 2.0 * np.pi / IRREGULARITY_WAVELENGTHS
"""Their wavenumbers (rad/m)."""


def irregularity_amplitudes(rms: float) -> Array:
    """Amplitudes ``(K,)`` proportional to the wavelength with sum(a^2) / 2 = rms^2."""
    shape = IRREGULARITY_WAVELENGTHS / np.sqrt(0.5 * np.sum(IRREGULARITY_WAVELENGTHS**2))
    return rms * shape


@row_kernel
def irregularity_row(
    phases: Array, amplitudes: Array, speed: float, time: float, magnet_x: Array, magnet_side: Array, out: Array
) -> None:
    """One row's profile under each magnet, ``out (4, n_magnets)``: floor rise, wall intrusion (m) and their
    rates (m/s); ``phases (2, 2, K)`` (floor/wall, left/right, component), ``magnet_side`` 0 left, 1 right."""
    for m in range(magnet_x.size):
        s = speed * time + magnet_x[m]
        side = magnet_side[m]
        for surface in range(2):
            offset = rate = 0.0
            for c in range(amplitudes.size):
                argument = WAVENUMBERS[c] * s + phases[surface, side, c]
                offset += amplitudes[c] * np.sin(argument)
                rate += amplitudes[c] * WAVENUMBERS[c] * np.cos(argument)
            out[surface, m] = offset
            out[2 + surface, m] = rate * speed


@kernel
def _irregularity_kernel(
    phases: Array, amplitudes: Array, speed: Array, time: Array, magnet_x: Array, magnet_side: Array, out: Array
) -> None:
    for n in range(phases.shape[0]):
        irregularity_row(phases[n], amplitudes, speed[n, 0], time[n], magnet_x[n], magnet_side, out[n])


def irregularity_offsets(
    phases: Array, amplitudes: Array, speed: Array, time: Array, magnet_x: Array, magnet_side: Array
) -> Array:
    """The profile under each magnet of every row, ``(N, 4, n_magnets)`` (see :func:`irregularity_row`):
    ``phases (N, 2, 2, K)`` drawn at reset, ``speed (N, 1)``, ``time (N,)``, ``magnet_x (N, n_magnets)``."""
    phases = np.ascontiguousarray(phases, dtype=float)
    magnet_x = np.ascontiguousarray(magnet_x, dtype=float)
    out = np.empty((phases.shape[0], 4, magnet_x.shape[1]))
    _irregularity_kernel(
        phases,
        np.ascontiguousarray(amplitudes, dtype=float),
        np.ascontiguousarray(speed, dtype=float),
        np.ascontiguousarray(np.broadcast_to(time, phases.shape[:1]), dtype=float),
        magnet_x,
        np.ascontiguousarray(magnet_side, dtype=np.int64),
        out,
    )
    return out
