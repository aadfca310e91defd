"""Domain randomisation: draw the damping and the speed per episode, and see who survives.

Every draw comes from the env's seed; the reset's ``info`` carries the drawn values (``param/<name>``)
and the equilibrium they move the vehicle to (the vehicle keeps its mass).

    python examples/domain_randomisation.py [--episodes 8] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np

import maglev_env  # noqa: F401 (registers the ids)
from maglev_env.evaluation.rollout import evaluate, make_vector_env

RANDOMIZE = {"zeta": (0.0, 0.02), "speed": (30.0, 42.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    kwargs = {"randomize": RANDOMIZE, "observation_noise": 0.01}

    env = make_vector_env("Maglev5DOF-v0", args.episodes, kwargs)
    _, info = env.reset(seed=args.seed)
    print("episode  zeta     speed (m/s)  front-left vertical gap (mm)  open loop")
    for i in range(args.episodes):
        print(
            f"{i:>7}  {info['param/zeta'][i]:.4f}   {info['param/speed'][i]:6.2f}       "
            f"{info['equilibrium_gap_vertical'][i][0] * 1e3:6.3f}                   "
            f"{info['classification'][i]} ({info['spectral_abscissa'][i]:+.2f} 1/s)"
        )
    env.close()
    for policy in ("zero", "lqr"):
        summary = evaluate(policy, "Maglev5DOF-v0", episodes=args.episodes, seed=args.seed, env_kwargs=kwargs).summary()
        rms = np.round(list(summary["rms"].values()), 4)
        print(f"{policy:>5}: failure rate {summary['failure_rate']:.0%}, RMS per dof (mm / deg) {rms}")


if __name__ == "__main__":
    main()
