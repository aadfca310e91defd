"""The ``maglev`` command line: stability, simulate, map, reproduce, train, tune, evaluate, robustness, compare,
bench.

Gaps are in millimetres and angles in degrees here (the paper's units); everything is converted to SI at
this boundary (:mod:`maglev_env.units`). Bad arguments exit with status 2 and a one-line message naming
the argument. Contracts (names of flags and JSON fields) are relied on by other tools: keep them.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from maglev_env import __version__
from maglev_env.cli import bench, compare, evaluate, maps, reproduce, robustness, simulate, stability, train, tune
from maglev_env.cli.common import CliError


def build_parser() -> argparse.ArgumentParser:
    """The ``maglev`` parser: one subcommand per module of this package."""
    parser = argparse.ArgumentParser(prog="maglev", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"maglev_env {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (stability, simulate, maps, reproduce, train, tune, evaluate, robustness, compare, bench):
        command.add_parser(sub)
    return parser


OPTIONAL_MODULES = {
    "matplotlib": "plot",
    "tqdm": "plot",
    "PIL": "plot",
    "imageio": "plot",
    "yaml": "train",
    "pydantic": "train",
    "stable_baselines3": "train",
    "torch": "train",
    "ray": "ray",
    "optuna": "ray",
}
"""The optional dependencies, each with the extra that installs it (a command missing one exits 2 naming it)."""


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except CliError as exc:
        flag, message = exc.args
        # A message that already leads with its flag ("--h0 -5 mm is out of range ...") is not prefixed again.
        parser.error(message if message.startswith(f"{flag} ") else f"argument {flag}: {message}")
    except ValueError as exc:
        parser.error(str(exc))
    except ModuleNotFoundError as exc:
        extra = OPTIONAL_MODULES.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        parser.error(f'{args.command} needs {exc.name}, which is not installed: pip install -e ".[{extra}]"')
    return 2
