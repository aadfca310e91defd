"""Figures in the style of the paper (matplotlib, headless Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from maglev_env.diagnostics.sweeps import StabilityMap
from maglev_env.forces.base import Array
from maglev_env.state import display_unit
from maglev_env.units import MM

LENGTH_PARAMETERS = {"h0", "g0", "z0", "y0", "zc", "leg_length", "sheet_thickness"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def axis_label(parameter: str) -> tuple[float, str]:
    """Scale and label of a swept parameter for plots (gaps in mm)."""
    if parameter in LENGTH_PARAMETERS:
        return MM, f"{parameter} (mm)"
    if parameter == "speed":
        return 1.0, "speed v (m/s)"
    return 1.0, parameter


def save_atomic(fig, path: str | Path) -> Path:
    """Save a figure through a temporary file, so a crash never leaves half a PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=120, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    tmp.replace(path)
    return path


def plot_stability_map(smap: StabilityMap, path: str | Path, title: str = "") -> Path:
    """Real parts, frequencies and stiffness-eigenvalue imaginary parts vs the swept parameter.

    Panel (c) shows Im(lambda) of lambda = -s^2, the eigenvalues of M^-1 K at zero damping: nonzero inside a
    coupled-mode flutter band, as in the paper's Fig. 2.
    """
    plt = _pyplot()
    scale, label = axis_label(smap.parameter)
    x = smap.values / scale
    s = smap.eigenvalues
    upper = s.imag >= -1e-9
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for j in range(s.shape[1]):
        axes[0].plot(x, s[:, j].real, ".", ms=2, color="C0")
        axes[1].plot(x[upper[:, j]], s[upper[:, j], j].imag / (2 * np.pi), ".", ms=2, color="C1")
        axes[2].plot(x, (-(s[:, j] ** 2)).imag, ".", ms=2, color="C2")
    for ax in axes:
        ax.grid(alpha=0.3)
        for kind, color in (("flutter", "C3"), ("divergence", "C4")):
            mask = smap.classification == kind
            if mask.any():
                ax.fill_between(
                    x,
                    0,
                    1,
                    where=mask,
                    transform=ax.get_xaxis_transform(),
                    color=color,
                    alpha=0.12,
                    label=kind,
                    step="mid",
                )
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].set_ylabel("Re(s) (1/s)")
    axes[1].set_ylabel("Im(s) / 2 pi (Hz)")
    axes[2].set_ylabel("Im(-s^2) (1/s^2)")
    axes[2].set_xlabel(label)
    axes[0].set_title(title or f"eigenvalues vs {smap.parameter}")
    fig.tight_layout()
    out = save_atomic(fig, path)
    plt.close(fig)
    return out


def plot_time_histories(
    t: Array,
    runs: Sequence[tuple[str, Array]],
    dof_names: Sequence[str],
    path: str | Path,
    title: str = "",
) -> Path:
    """One panel per coordinate, one line per run (``runs``: (label, q (T, nq)) in SI), like Figs. 4-7."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(dof_names), 1, figsize=(7, 2.2 * len(dof_names)), sharex=True)
    axes = np.atleast_1d(axes)
    for i, (ax, dof) in enumerate(zip(axes, dof_names, strict=True)):
        scale, unit = display_unit(dof)
        for label, q in runs:
            ax.plot(t, q[:, i] / scale, lw=0.9, label=label)
        ax.set_ylabel(f"{dof} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left")
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    out = save_atomic(fig, path)
    plt.close(fig)
    return out
