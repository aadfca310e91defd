"""``maglev reproduce``: the paper's figures that the models cover, and the claims table.

Writes into the output folder: PNG figures in the style of Figs. 2-7 and 9-12, ``claims.json`` (each claim's
``id``, ``claim``, ``expected``, ``observed``, ``pass``, with the preset, version and git revision) and
``claims.md`` (the same as a Markdown table). Files are written atomically.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env import __version__
from maglev_env.analysis import claims_3dof, claims_5dof
from maglev_env.analysis.plots import _pyplot, plot_stability_map, plot_time_histories, save_atomic
from maglev_env.forces.registry import read_preset, resolve_force_model
from maglev_env.io import git_revision, write_text_atomic
from maglev_env.physics.equilibrium import find_equilibrium
from maglev_env.physics.linearize import state_matrix
from maglev_env.physics.vehicle_3dof import DEFAULT_PRESET_3DOF, build_vehicle_3dof
from maglev_env.physics.vehicle_5dof import DEFAULT_PRESET_5DOF
from maglev_env.state import DOF_3DOF, DOF_5DOF, display_unit
from maglev_env.units import MM

LINE_STYLES = ("-", "--", "-.", ":")
"""One line style per curve, so curves that coincide stay visible."""


def plot_fig3(model, path: Path, offsets_mm: np.ndarray) -> Path:
    """Fig. 3: divergence at h = 7 mm, four g0, against the vehicle's lateral offset (zeta = 0).

    (a) the lowest eigenvalue of M^-1 K (1/s^2; negative: no restoring stiffness in some direction, i.e.
    divergence), which separates the four gaps; (b) the largest real part of the eigenvalues (1/s), zero for
    the neutral undamped vehicles, positive where it diverges.
    """
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    neutral = []
    for g0, style in zip(claims_3dof.DIVERGENCE_GAPS_MM, LINE_STYLES, strict=False):
        params = [claims_3dof.operating_point(h0=7 * MM, g0=g0 * MM, zeta=0.0)] * len(offsets_mm)
        lowest = claims_3dof.lowest_stiffness_eigenvalue(model, params, offsets_mm * MM)
        vehicle = build_vehicle_3dof(params, model)
        x = find_equilibrium(vehicle)
        x[:, 1] += offsets_mm * MM
        growth = np.linalg.eigvals(state_matrix(vehicle, x)).real.max(axis=1)
        top.plot(offsets_mm, lowest, style, lw=1.4, label=f"g0 = {g0:.0f} mm")
        bottom.plot(offsets_mm, growth, style, lw=1.4, label=f"g0 = {g0:.0f} mm")
        if np.abs(growth).max() < 1e-3:
            neutral.append(f"{g0:.0f}")
    if neutral:
        bottom.text(
            0.02,
            0.06,
            f"g0 = {', '.join(neutral)} mm: max Re(s) = 0 (neutral, undamped), the curves coincide",
            transform=bottom.transAxes,
            fontsize=8,
        )
    for ax in (top, bottom):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.grid(alpha=0.3)
    top.set_ylabel("lowest eigenvalue of M^-1 K (1/s^2)")
    bottom.set_ylabel("max Re(s) (1/s)")
    bottom.set_xlabel("lateral offset y of the vehicle from its equilibrium (mm)")
    top.set_title(
        f"Fig. 3: divergence at h0 = 7 mm, zeta = 0, v = {params[0].speed:g} m/s, preset {model.name}\n"
        "(below zero: divergence)",
        fontsize=10,
    )
    top.legend(fontsize=8)
    fig.tight_layout()
    out = save_atomic(fig, path)
    plt.close(fig)
    return out


def kick_text(perturbation: dict[str, float]) -> str:
    """An initial offset (SI, by coordinate) as people read it: ``slip 0.001 mm, roll 0.0005 deg``."""
    parts = []
    for dof, value in perturbation.items():
        scale, unit = display_unit(dof)
        parts.append(f"{dof} {value / scale:.3g} {unit}")
    return "kick " + ", ".join(parts)


def claims_markdown(claims: list[dict[str, Any]], header: str) -> str:
    lines = [header, "", "| id | claim | expected | observed | pass |", "|---|---|---|---|---|"]
    for c in claims:
        mark = "yes" if c["pass"] else ("**no**" if c["required"] else "no (informational)")
        lines.append(f"| {c['id']} | {c['claim']} | {c['expected']} | {c['observed']} | {mark} |")
    passed = sum(c["pass"] for c in claims if c["required"])
    total = sum(c["required"] for c in claims)
    lines += ["", f"{passed} of {total} required claims pass."]
    return "\n".join(lines) + "\n"


def reproduce_3dof(out: Path, preset: str, quick: bool, steps) -> list[dict[str, Any]]:
    """Figs. 2-7 and the 3-DOF claims."""
    model = resolve_force_model(preset)
    steps.set_postfix_str("Fig. 2 flutter band")
    a1, smap = claims_3dof.check_a1(model, step_mm=0.5 if quick else 0.25)
    speed = claims_3dof.operating_point().speed
    point = f"v = {speed:g} m/s, preset {model.name}"
    plot_stability_map(
        smap, out / "fig2_flutter_band.png", f"Fig. 2: 3-DOF eigenvalues vs h0 (g0 = 12.7 mm, zeta = 0, {point})"
    )
    steps.update()
    steps.set_postfix_str("Figs. 3, 5, 7 eigen-analysis")
    linear = a1 + claims_3dof.check_a3(model) + claims_3dof.check_a4(model)
    plot_fig3(model, out / "fig3_divergence.png", np.linspace(-3, 3, 31 if quick else 121))
    steps.update()
    steps.set_postfix_str("Figs. 4-7 RK4 time histories")
    runs = claims_3dof.figure_runs(model)
    kick = kick_text(claims_3dof.FIGURE_PERTURBATION)
    titles = {
        "fig4": "Fig. 4: g0 = 12.7 mm, zeta = 0",
        "fig5": "Fig. 5: h0 = 25 mm, g0 = 12.7 mm",
        "fig6": "Fig. 6: h0 = 7 mm, zeta = 0",
        "fig7": "Fig. 7: h0 = 7 mm, g0 = 25 mm",
    }
    for name, fig in runs.items():
        plot_time_histories(
            fig.t,
            [(label, fig.q[:, i]) for i, label in enumerate(fig.labels)],
            DOF_3DOF,
            out / f"{name}_time_histories.png",
            f"{titles[name]}, {point}\n{kick}",
            event_times=list(fig.event_time),
            event_names=fig.events or None,
        )
    nonlinear = claims_3dof.nonlinear_claims(model, runs)
    steps.update()
    return [dict(c.to_dict(), vehicle="3dof", preset=model.name) for c in linear + nonlinear]


def reproduce_5dof(out: Path, preset: str, steps) -> list[dict[str, Any]]:
    """Figs. 9-12 and the 5-DOF claims."""
    model = resolve_force_model(preset)
    steps.set_postfix_str("Figs. 9-12 RK4 time histories")
    runs = claims_5dof.figure_runs(model)
    steps.update()
    point = f"v = {claims_5dof.operating_point().speed:g} m/s, y0 = 10 mm, preset {model.name}"
    titles = {
        "fig9": "Fig. 9: z0 = 10 mm, z_c = 3.175 mm",
        "fig10": "Fig. 10: z0 = 10 mm, z_c = 3.175 mm",
        "fig11": "Fig. 11: z_c = 3.175 mm, zeta = 0.05",
        "fig12": "Fig. 12: z0 = 10 mm, z_c = 0, zeta = 0.01, one motion kicked per run",
    }
    kicks = {
        "fig9": kick_text(claims_5dof.PERTURBATIONS["heave+roll"]),
        "fig10": kick_text(claims_5dof.PERTURBATIONS["slip"]),
        "fig11": kick_text(claims_5dof.PERTURBATIONS["slip"]),
        "fig12": "kicks: " + "; ".join(kick_text(claims_5dof.PERTURBATIONS[n])[5:] for n in ("heave", "slip", "roll")),
    }
    labels = {
        "fig9": ["zeta = 0.01", "zeta = 0.05"],
        "fig10": ["zeta = 0.01", "zeta = 0.05"],
        "fig11": ["z0 = 10 mm", "z0 = 25 mm"],
        "fig12": ["heave kicked", "slip kicked", "roll kicked"],
    }
    for name, fig in runs.items():
        plot_time_histories(
            fig.t,
            [(label, fig.q_si[:, i]) for i, label in enumerate(labels[name])],
            DOF_5DOF,
            out / f"{name}_time_histories.png",
            f"{titles[name]}, {point}\n{kicks[name]}",
            event_times=list(fig.event_time),
            event_names=fig.events or None,
        )
    claims = claims_5dof.all_claims(model, runs)
    steps.update()
    return [dict(c.to_dict(), vehicle="5dof", preset=model.name) for c in claims]


def reproduce(
    out: Path,
    *,
    preset_3dof: str = DEFAULT_PRESET_3DOF,
    preset_5dof: str = DEFAULT_PRESET_5DOF,
    vehicles: tuple[str, ...] = ("3dof", "5dof"),
    quick: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Regenerate the figures and claims of ``vehicles`` into ``out``; returns the ``claims.json`` document."""
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    steps = tqdm(
        total=3 * ("3dof" in vehicles) + 2 * ("5dof" in vehicles) + 1,
        desc="reproduce",
        unit="task",
        disable=not progress,
    )
    claims: list[dict[str, Any]] = []
    presets: dict[str, Any] = {}
    if "3dof" in vehicles:
        claims += reproduce_3dof(out, preset_3dof, quick, steps)
        presets["3dof"] = _preset_summary(preset_3dof)
    if "5dof" in vehicles:
        claims += reproduce_5dof(out, preset_5dof, steps)
        presets["5dof"] = _preset_summary(preset_5dof)
    summary = {
        "claims": claims,
        "presets": presets,
        "version": __version__,
        "git_revision": git_revision() or "unknown",
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "quick": quick,
        "seed": None,
        "seed_note": "deterministic: no random draws",
        "figures": sorted(p.name for p in out.glob("*.png") if p.stat().st_mtime >= started - 1.0),
        "elapsed_s": round(time.time() - started, 1),
    }
    write_text_atomic(out / "claims.json", json.dumps(summary, indent=2) + "\n")
    header = (
        "# Claims of Zhu, Cai, Chen et al. (1995)\n\n"
        f"maglev_env {__version__} ({summary['git_revision']}), {summary['date']}; presets: "
        + ", ".join(f"{v} `{p['name']}`" for v, p in presets.items())
        + "."
    )
    markdown = claims_markdown(claims, header)
    write_text_atomic(out / "claims.md", markdown)
    steps.update()
    steps.close()
    if progress:
        print(markdown)
        print(f"figures and claims written to {out}/")
    return summary


def _preset_summary(preset: str) -> dict[str, Any]:
    document = read_preset(preset)
    return {"name": document.get("name"), "model": document.get("model"), "terms": document.get("terms", {})}
