"""The ``amr-gym`` command line: one subcommand per module of this package.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``.

May import: every layer.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: The one-line description ``amr-gym --help`` prints.
DESCRIPTION = "AMRTrack-v0: the paper's robot as a Gymnasium benchmark; one subcommand per task."

#: Command modules, in the order ``amr-gym --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "amr_gym.cli.evaluate",
    "amr_gym.cli.paper_check",
    "amr_gym.cli.leaderboard",
    "amr_gym.cli.paper_figures",
    "amr_gym.cli.record_video",
    "amr_gym.cli.calibrate",
    "amr_gym.cli.conditions",
    "amr_gym.cli.calibrate_dynamic",
    "amr_gym.cli.tracks",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="amr-gym", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    for path in COMMANDS:
        module = importlib.import_module(path)
        cmd = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``amr-gym`` script."""
    args = build_parser().parse_args(argv)
    return int(args._run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
