"""``maglev evaluate``: seeded episodes of one policy, with motion and control metrics."""

from __future__ import annotations

import argparse
from typing import Any

from maglev_env.cli.common import POLICY_HELP, CliError, add_scale_flags, emit, non_negative_int, positive_int, scale_of


def cmd_evaluate(args: argparse.Namespace) -> int:
    if args.video is not None:
        from maglev_env.evaluation.video import check_video_path

        try:
            check_video_path(args.video)
        except ValueError as exc:
            raise CliError("--video", str(exc)) from exc
    from maglev_env.evaluation.rollout import resolve_policy

    handle = resolve_policy(args.policy, args.env)  # (once: the episodes and the video share the design or model)
    evaluation = _run_episodes(args, handle)
    summary = evaluation.summary()
    if args.video is not None:
        from maglev_env.evaluation.video import record_episode

        summary["video"] = record_episode(handle, args.env, args.video, args.seed)
        if not args.json:
            video = summary["video"]
            print(f"video: {video['video']} ({video['frames']} frames at {video['fps']} frames/s, seed {args.seed})")
    if args.json:
        emit(summary)
        return 0
    print(evaluation_text(summary))
    return 0


def _run_episodes(args: argparse.Namespace, handle: Any) -> Any:
    """The policy's (a resolved handle) seeded episodes on ``args.env``, in this process or in chunks on
    ``--backend``."""
    from maglev_env.scale import BackendError
    from maglev_env.scale.episodes import evaluate_chunked

    scale = scale_of(args)
    try:
        return evaluate_chunked(handle, args.env, args.episodes, args.seed, scale=scale, progress=not args.json)
    except BackendError as exc:
        raise CliError("--backend", str(exc)) from exc


def evaluation_text(summary: dict[str, Any]) -> str:
    """``maglev evaluate``'s summary for people: percentages, ``never settled``, sensible digits."""
    from maglev_env.evaluation.text import format_number, format_percent, format_settling

    episodes, seed = summary["episodes"], summary["seed"]
    failed = round(summary["failure_rate"] * episodes)
    reasons = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sorted(summary.get("failures", {}).items()))
    lines = [
        f"{summary['policy']} on {summary['env']}: {episodes} episodes (seeds {seed}..{seed + episodes - 1})",
        f"failures: {format_percent(summary['failure_rate'])} ({failed} of {episodes}"
        f"{': ' + reasons if reasons else ''})"
        f"   mean return {format_number(summary['mean_return'], 4)} (std {format_number(summary['std_return'], 3)})"
        f"   mean length {format_number(summary['mean_length_s'])} s",
        f"settling: {format_settling(summary['settling_time_s'], summary['settled_fraction'], episodes)}"
        f"   control energy {format_number(summary['control_energy'])} s per episode",
    ]
    if summary.get("mean_episode_cost") is not None:
        lines.append(
            f"constraint cost: {format_number(summary['mean_episode_cost'], 4)} per episode"
            f"   steps in violation {format_percent(summary['violation_fraction'])}"
        )
    for dof, rms in summary["rms"].items():
        unit = summary["units"][dof]
        peak = format_number(summary["peak"][dof], 4)
        lines.append(f"  {dof:<6} rms {format_number(rms, 4):>9} {unit:<3}  peak {peak:>9} {unit}")
    return "\n".join(lines)


def add_parser(sub: Any) -> None:
    """``maglev evaluate``'s arguments."""
    p = sub.add_parser("evaluate", help="seeded episodes of one policy, with motion and control metrics")
    p.add_argument("--policy", required=True, help=POLICY_HELP)
    p.add_argument("--env", default="Maglev5DOF-v0", help="registered env id (default Maglev5DOF-v0)")
    p.add_argument("--episodes", type=positive_int, default=20, help="number of episodes (default 20)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="episode i uses seed + i (default 0)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("--video", default=None, help="also record the first episode to this .mp4 or .gif")
    add_scale_flags(p, "episode")
    p.set_defaults(func=cmd_evaluate)
