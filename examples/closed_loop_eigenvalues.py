"""The closed-loop poles of your own policy: any object with stable-baselines3's ``predict``.

The sampled plant (the env's own RK4 substeps with the actuator lag) is linearised at the equilibrium and
closed with the policy's Jacobian at the zero observation (central differences of ``predict``).

    python examples/closed_loop_eigenvalues.py [--env Maglev3DOF-v0] [--gain 2.0]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import maglev_env  # noqa: F401 (registers the ids)
from maglev_env.control.closed_loop import closed_loop


class DampingInjection:
    """A hand-made policy in ``action_mode="generalized"`` (one force or moment per degree of freedom): each
    actuator opposes the velocity of its own coordinate, ``a = -gain * obs_velocity``, saturated at +-1."""

    def __init__(self, env: gym.Env, gain: float) -> None:
        self.nq, self.gain = env.unwrapped.vehicle.nq, gain

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        velocity = np.asarray(observation, dtype=float)[..., self.nq :]
        return np.clip(-self.gain * velocity, -1.0, 1.0).astype(np.float32), state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Maglev3DOF-v0")
    parser.add_argument("--gain", type=float, default=2.0)
    args = parser.parse_args()

    env = gym.make(args.env, action_mode="generalized")
    loop = closed_loop(env.unwrapped.task, DampingInjection(env, args.gain))
    report = loop.to_dict()
    print(f"{args.env}, damping injection with gain {args.gain:g}")
    print(f"open loop   largest Re(s) {report['open_loop_spectral_abscissa']:+.3f} 1/s")
    print(f"closed loop largest Re(s) {report['closed_loop_spectral_abscissa']:+.3f} 1/s, stable: {report['stable']}")
    low, high = report["gain_margin"]["low"], report["gain_margin"]["high"]
    if report["stable"]:
        print(f"gain margin: stable for factors {low:.3g} to {high:.3g} on the policy's Jacobian")
    print("least damped closed-loop modes:")
    for mode in sorted(report["closed_loop"], key=lambda m: m["damping_ratio"])[:4]:
        print(f"  {mode['frequency_hz']:8.3f} Hz   damping ratio {mode['damping_ratio']:+.4f}")


if __name__ == "__main__":
    main()
