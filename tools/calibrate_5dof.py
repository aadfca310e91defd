"""Write the 5-DOF force preset with its claim record, and the evidence that one preset cannot serve both.

The 5-DOF results of Zhu, Cai, Chen et al. (1995) rest on motion-dependent (damping) effects. The preset
``cai1995_5dof`` takes the thin-sheet eddy-current lag at its formula value,
``tau = kappa mu0 sigma d / (2 k)`` with kappa = 1 (1.13 ms for lift, 2.26 ms for guidance), no
circulatory term and no edge term. No parameter is fitted: at these values b1 and b2 already hold, and
the b3 failures are structural (README, "Known gaps"), so a fit would only move margins around.

This script checks every 5-DOF claim with that preset, then cross-checks the two presets (3-DOF claims with
the 5-DOF preset and 5-DOF claims with the 3-DOF preset) and records everything in
``maglev_env/data/presets/cai1995_5dof.json``. Run: ``python tools/calibrate_5dof.py`` (about a minute and a half).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import scipy

import maglev_env
from maglev_env.analysis import claims_3dof, claims_5dof
from maglev_env.forces import MotionTerms, load_preset, make_force_model
from maglev_env.io import git_revision

PRESET_PATH = Path(__file__).resolve().parents[1] / "maglev_env" / "data" / "presets" / "cai1995_5dof.json"
TERMS = MotionTerms(lift_lag_factor=1.0, guidance_lag_factor=1.0)


def record(claims) -> list[dict]:
    for c in claims:
        print(f"{'PASS' if c.passed else 'FAIL'} {c.id:<24} {c.observed}")
    return [c.record() for c in claims]


def summary(claims) -> dict:
    required = [c for c in claims if c.required]
    return {
        "passed": int(sum(bool(c.passed) for c in required)),
        "required": len(required),
        "failed": [c.id for c in required if not c.passed],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=PRESET_PATH)
    args = parser.parse_args()

    model = make_force_model("image", terms=TERMS)
    print("5-DOF claims, 5-DOF preset:")
    own = claims_5dof.all_claims(model)
    print("3-DOF claims, 5-DOF preset (cross-check):")
    cross_3 = claims_3dof.linear_claims(model) + claims_3dof.nonlinear_claims(model, claims_3dof.figure_runs(model))
    print("5-DOF claims, 3-DOF preset (cross-check):")
    cross_5 = claims_5dof.all_claims(load_preset("cai1995_3dof"))

    document = {
        "name": "cai1995_5dof",
        "description": (
            "5-DOF surrogate for Argonne's unpublished force data (Zhu, Cai, Chen et al. 1995): magpylib "
            "L-corner image map x thin-sheet speed factor with the thin-sheet eddy-current lag at its "
            "formula value (kappa = 1), no circulatory or edge term. Not fitted."
        ),
        "model": "image",
        "terms": TERMS.to_dict(),
        "provenance": {
            "script": "tools/calibrate_5dof.py",
            "method": "formula values (tau = kappa mu0 sigma d / (2 k), kappa = 1), checked against the 5-DOF "
            "claims; no fit",
            "maglev_env_version": maglev_env.__version__,
            "git_revision": git_revision() or "unknown",
            "scipy_version": scipy.__version__,
            "python": platform.python_version(),
            "date": time.strftime("%Y-%m-%d"),
            "cross_check": {
                "3dof_claims_with_this_preset": summary(cross_3),
                "5dof_claims_with_cai1995_3dof": summary(cross_5),
            },
        },
        "calibration": {"claims": record(own)},
    }
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(document, indent=2) + "\n")
    tmp.replace(args.out)
    print(json.dumps(document["provenance"]["cross_check"], indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
