"""Calibrate the 3-DOF force preset against the paper's claims (a1-a4) and write it as a data file.

Argonne's measured force coefficients are not public, so the package's force model is a surrogate: the
magpylib L-corner image map (``maglev_env/data/image_l_corner.csv``) with a thin-sheet speed factor, edge decentering
and a circulatory cross-stiffness (``maglev_env/forces/model.py``). This script chooses the few free
parameters with scipy's differential evolution, minimising the total shortfall of the normalised claim
margins below a target (a hinge loss) over the eigen-analysis claims, then checks every claim (including
the nonlinear RK4 ones) and writes ``maglev_env/data/presets/cai1995_3dof.json`` with the values, the margins and the
provenance. ``--recheck`` keeps the parameters and only re-records the claims (after a change to the code).

Read top to bottom; run with ``make calibrate`` or ``python tools/calibrate_3dof.py [--quick | --recheck]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.optimize import differential_evolution

import maglev_env
from maglev_env.analysis.claims_3dof import figure_runs, linear_claims, nonlinear_claims, operating_point
from maglev_env.forces import MotionTerms, make_force_model
from maglev_env.io import git_revision
from maglev_env.units import MM

PRESET_PATH = Path(__file__).resolve().parents[1] / "maglev_env" / "data" / "presets" / "cai1995_3dof.json"

# The free parameters and their search ranges (SI). Everything else is fixed: sigma = 3.5e7 S/m,
# d = 6.35 mm, v = 36 m/s, the geometry of the paper and the box inertia with factor 1.
FREE = {
    "circulation": (0.8, 1.3),  # eta_c, in units of |dF_G/dg| (forces/model.py, term 3)
    "edge_fraction": (0.0, 0.08),  # eps at g_e (forces/model.py, term 2)
    "edge_gap": (18 * MM, 32 * MM),  # g_e
    "edge_length": (3 * MM, 10 * MM),  # l: not sharper than about half the magnet's height above the sheet
}


def model_for(theta: np.ndarray):
    terms = MotionTerms(**dict(zip(FREE, (float(v) for v in theta), strict=True)))
    return make_force_model("image", terms=terms)


TARGET_MARGIN = 0.25
"""Each claim is asked to hold by a quarter of its margin scale (0.75 mm on a band edge, 0.05 1/s on a
growth rate, 5 1/s^2 on a stiffness eigenvalue), so that no claim passes by a hair."""


def objective(theta: np.ndarray, step_mm: float) -> float:
    """Total shortfall of the normalised margins below the target (a hinge loss).

    A max-min objective spreads an infeasible claim's failure over every other claim; the hinge instead
    lets claims that cannot hold in this model family (see README, "Known gaps") fail alone.
    """
    try:
        claims = linear_claims(model_for(theta), step_mm=step_mm)
    except ValueError:
        return 1e3
    margins = np.array([c.normalised_margin for c in claims])
    return float(np.sum(np.maximum(0.0, TARGET_MARGIN - margins)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small population and few generations (smoke test)")
    parser.add_argument("--seed", type=int, default=1995)
    parser.add_argument("--out", type=Path, default=PRESET_PATH)
    parser.add_argument(
        "--recheck", action="store_true", help="keep the preset's parameters; recompute and rewrite its claim record"
    )
    args = parser.parse_args()

    if args.recheck:
        document = json.loads(args.out.read_text())
        model = make_force_model("image", terms=MotionTerms.from_dict(document["terms"]))
        document["calibration"] = {"claims": claim_record(model)}
        document["provenance"]["rechecked"] = {
            "date": time.strftime("%Y-%m-%d"),
            "git_revision": git_revision() or "unknown",
            "maglev_env_version": maglev_env.__version__,
        }
        write_atomic(args.out, document)
        return

    step_mm = 0.5 if args.quick else 0.25
    started = time.time()
    generation = [0]

    def progress(intermediate_result) -> None:
        generation[0] += 1
        print(f"generation {generation[0]:3d}: total shortfall {intermediate_result.fun:.4f}", flush=True)

    result = differential_evolution(
        objective,
        bounds=list(FREE.values()),
        args=(step_mm,),
        seed=args.seed,
        popsize=6 if args.quick else 15,
        maxiter=3 if args.quick else 60,
        tol=1e-6,
        polish=False,
        callback=progress,
    )
    theta = result.x
    model = model_for(theta)
    print(f"total shortfall {result.fun:.4f} after {result.nfev} evaluations, {time.time() - started:.0f} s")

    document = {
        "name": "cai1995_3dof",
        "description": (
            "3-DOF surrogate for Argonne's unpublished force data (Zhu, Cai, Chen et al. 1995): magpylib "
            "L-corner image map x thin-sheet speed factor, edge decentering and a circulatory "
            "cross-stiffness, calibrated against the paper's 3-DOF claims; no eddy-current lag."
        ),
        "model": "image",
        "terms": model.terms.to_dict(),
        "provenance": {
            "script": "tools/calibrate_3dof.py",
            "method": "scipy.optimize.differential_evolution minimising the total shortfall of the normalised "
            f"claim margins below {TARGET_MARGIN} over the eigen-analysis claims (a1, a3, a4)",
            "free_parameters": {k: [lo, hi] for k, (lo, hi) in FREE.items()},
            "seed": args.seed,
            "evaluations": int(result.nfev),
            "total_shortfall": float(result.fun),
            "target_margin": TARGET_MARGIN,
            "maglev_env_version": maglev_env.__version__,
            "git_revision": git_revision() or "unknown",
            "scipy_version": scipy.__version__,
            "python": platform.python_version(),
            "date": time.strftime("%Y-%m-%d"),
            "operating_point": dataclasses.asdict(operating_point()),
            "quick": bool(args.quick),
        },
        "calibration": {"claims": claim_record(model)},
    }
    write_atomic(args.out, document)


def claim_record(model) -> list[dict]:
    """Check every claim, eigen-analysis and RK4, and return the rows the preset records."""
    claims = linear_claims(model) + nonlinear_claims(model, figure_runs(model))
    for c in claims:
        print(f"{'PASS' if c.passed else 'FAIL'} {c.id:<22} {c.observed}")
    return [c.record() for c in claims]


def write_atomic(path: Path, document: dict) -> None:
    """Write JSON through a temporary file, so an interrupted run never leaves half a preset."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(document, indent=2) + "\n")
    tmp.replace(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
