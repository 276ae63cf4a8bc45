"""The ``amr-gym`` command line: one subcommand per module of :mod:`amr_gym.commands`.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Command modules, in the order ``amr-gym --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "amr_gym.commands.evaluate",
    "amr_gym.commands.paper_check",
    "amr_gym.commands.leaderboard",
    "amr_gym.commands.paper_figures",
    "amr_gym.commands.record_video",
    "amr_gym.commands.calibrate",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="amr-gym", description=__doc__.splitlines()[0])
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
