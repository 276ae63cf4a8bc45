"""The ``amr-gym`` command line: one subcommand per module of this package.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``.

May import: every layer.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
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


class UsageError(Exception):
    """Bad command-line input found by a command's ``run``: exit status 2 with usage."""


def plain(text: str) -> str:
    """``text`` with Sphinx roles (``:mod:`x```) and double backquotes as plain text."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text)
    return text.replace("``", "")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from amr_gym import __version__

    parser = argparse.ArgumentParser(prog="amr-gym", description=plain(DESCRIPTION))
    parser.add_argument("--version", action="version", version=f"amr-gym {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for path in COMMANDS:
        module = importlib.import_module(path)
        cmd = sub.add_parser(module.NAME, help=plain(module.HELP), description=plain(module.HELP))
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run, _parser=cmd)
    return parser


class _TqdmHandler(logging.Handler):
    """Log records on stderr through ``tqdm.write``, so they do not break a bar."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm.auto import tqdm

        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:
            self.handleError(record)


def show_log() -> None:
    """Print amr-gym's INFO log (e.g. which loop ran each leaderboard entry) on stderr,
    once per process however often :func:`main` runs.
    """
    log = logging.getLogger("amr_gym")
    if not any(isinstance(h, _TqdmHandler) for h in log.handlers):
        log.addHandler(_TqdmHandler())
    if log.level == logging.NOTSET:
        log.setLevel(logging.INFO)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``amr-gym`` script."""
    args = build_parser().parse_args(argv)
    show_log()
    try:
        return int(args._run(args) or 0)
    except UsageError as exc:
        args._parser.error(str(exc))  # exits with status 2
        raise  # unreachable


if __name__ == "__main__":
    sys.exit(main())
