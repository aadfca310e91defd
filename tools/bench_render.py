"""Frames per second of a rendered episode, the env's step included (``render_mode="rgb_array"``).

For each env id: the step alone; the step and ``env.render()``; the step and a frame with the gap and actuator
bars and the failure banner fed from the env (what :func:`indicators` reads). ``--compare PATH`` times another
renderer module with the same interface (e.g. an older ``maglev_env/envs/render.py``) on the same episodes, in
the same run. Prints one line per measurement; ``--json`` also writes the figures with the configuration.

Run: ``python tools/bench_render.py [--frames 300] [--compare old_render.py --compare-frames 30]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import maglev_env
from maglev_env.io import git_revision, to_json, write_text_atomic

IDS = ("Maglev3DOF-v0", "Maglev5DOF-v0")


def indicators(env: Any, failure: str | None) -> dict[str, Any]:
    """The optional ``Renderer.frame`` keywords, from the env: each magnet's gaps, the actuator forces as
    fractions of their full scale, and the last step's ``info["failure"]``."""
    h, g, _, _ = env.vehicle.gaps(env._buffers.x)
    return {"gaps": np.vstack([h, g]), "forces": env._buffers.force[0] / env.task.force_scale[0], "failure": failure}


def _frame_with_indicators(env: Any, failure: str | None) -> Any:
    """``env.render()`` with the indicator keywords (the env's own call, plus :func:`indicators`)."""
    from maglev_env.envs.render import Renderer

    if env._renderer is None:
        env._renderer = Renderer(env.render_mode, env.vehicle_name, env.params, env.vehicle.dof_names)
    trace = env._trace
    t = np.array([r[0] for r in trace])
    history_q, scaled = np.array([r[1] for r in trace]), np.array([r[2] for r in trace])
    return env._renderer.frame(trace[-1][1], t, history_q, scaled, t[-1], **indicators(env, failure))


def frames_per_second(env_id: str, frames: int, draw: str, renderer_class: Any = None, seed: int = 0) -> float:
    """Agent steps per second, each with a seeded random action and ``draw``: "none", "render" (``env.render()``)
    or "indicators" (a frame with the indicator keywords)."""
    env = gym.make(env_id, render_mode="rgb_array")
    base = env.unwrapped
    if renderer_class is not None:
        base._renderer = renderer_class("rgb_array", base.vehicle_name, base.params, base.vehicle.dof_names)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    failure = None

    def one() -> None:
        nonlocal failure
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        failure = info["failure"]
        if draw == "render":
            env.render()
        elif draw == "indicators":
            _frame_with_indicators(base, failure)
        if terminated or truncated:
            env.reset()
            failure = None

    one()  # (first frame: figure or background made)
    start = time.perf_counter()
    for _ in range(frames):
        one()
    elapsed = time.perf_counter() - start
    env.close()
    return frames / elapsed


def _load_renderer(path: Path) -> Any:
    spec = importlib.util.spec_from_file_location("compared_render", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot import a renderer from {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.Renderer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per measurement (default 300)")
    parser.add_argument("--compare", type=Path, help="a render.py with the same Renderer interface, timed too")
    parser.add_argument("--compare-frames", type=int, default=30, help="frames for --compare (default 30)")
    parser.add_argument("--json", type=Path, help="also write the figures here (JSON)")
    args = parser.parse_args()
    if args.frames < 1 or args.compare_frames < 1:
        parser.error("--frames and --compare-frames must be positive")
    if args.compare is not None and not args.compare.is_file():
        parser.error(f"--compare {args.compare}: no such file")
    compared = _load_renderer(args.compare) if args.compare else None
    rows = []
    for env_id in IDS:
        runs = [("step only", "none", None, args.frames), ("step + render()", "render", None, args.frames)]
        runs.append(("step + frame with indicators", "indicators", None, args.frames))
        if compared is not None:
            runs.append((f"step + render() [{args.compare.name}]", "render", compared, args.compare_frames))
        for label, draw, renderer_class, frames in runs:
            fps = frames_per_second(env_id, frames, draw, renderer_class)
            rows.append({"env_id": env_id, "measurement": label, "frames": frames, "frames_per_second": fps})
            print(f"{env_id:16s} {label:42s} {fps:9.1f} frames/s  ({1e3 / fps:7.2f} ms a frame)", flush=True)
    if args.json:
        record = {
            "version": maglev_env.__version__,
            "git_revision": git_revision(),
            "config": {"frames": args.frames, "compare": str(args.compare), "compare_frames": args.compare_frames},
            "seed": 0,
            "machine": platform.platform(),
            "results": rows,
        }
        write_text_atomic(args.json, to_json(record))


if __name__ == "__main__":
    main()
