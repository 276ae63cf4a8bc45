"""The options several commands share, each defined once: the same flag, type, help and
errors wherever a command offers it (``--out``, ``--no-progress``, ``--plant``,
``--timeout``, ``--unsafe-load``, ``--ray``, ``--workers``, the leaderboard's entries),
and the
``python -m amr_gym.cli.<command>`` entry point of a command module.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from types import ModuleType

from amr_gym.cli import _checks


def add_out(
    parser: argparse.ArgumentParser, default: str, help: str, *, checked: bool = True
) -> None:
    """``--out DIR``: where the command writes; ``checked``: the directory must exist or be
    makeable and be writable (:func:`amr_gym.cli._checks.writable_dir`), else any path.
    """
    kind = _checks.writable_dir if checked else Path
    parser.add_argument("--out", type=kind, default=Path(default), help=help)


def add_no_progress(parser: argparse.ArgumentParser, *, bars: bool = False) -> None:
    """``--no-progress``: no tqdm bar (``bars``: the command shows several)."""
    parser.add_argument(
        "--no-progress", action="store_true", help="no progress bars" if bars else "no progress bar"
    )


def add_plant(parser: argparse.ArgumentParser, default: str | None, help: str) -> None:
    """``--plant NAME``, one of :data:`amr_gym.plants.PLANTS`."""
    parser.add_argument("--plant", type=_checks.plant_name, default=default, help=help)


def add_timeout(parser: argparse.ArgumentParser, what: str) -> None:
    """``--timeout SECONDS`` of a file or zip entry in its own process; ``what``: what
    befalls it then (the help's words).
    """
    parser.add_argument(
        "--timeout",
        type=_checks.positive_float,
        default=None,
        help=f"seconds {what} (default: 1800)",
    )


def add_unsafe_load(parser: argparse.ArgumentParser) -> None:
    """``--unsafe-load``: SB3's full (code-running) loader for model zips."""
    parser.add_argument("--unsafe-load", action="store_true", help=_checks.UNSAFE_LOAD_HELP)


def add_entries(parser: argparse.ArgumentParser) -> None:
    """The positional entries of a leaderboard (files, zips, ``NAME=SPEC``)."""
    parser.add_argument(
        "entries",
        nargs="*",
        metavar="ENTRY",
        help="extra entries: path/to/file.py:callable, path/to/model.zip, or NAME=SPEC to name one",
    )


#: ``--ray``'s help in the leaderboards and ``evaluate``.
RAY_HELP = (
    "score the entries as Ray tasks (needs amr-gym[ray]): on Ray started here, or on "
    "the cluster at ADDRESS (HOST:PORT of `ray start --head`; put --ray after the entries "
    "or write --ray=ADDRESS); the same results as without"
)


def add_ray(parser: argparse.ArgumentParser, help: str = RAY_HELP) -> None:
    """``--ray [ADDRESS]``: run the jobs as Ray tasks, here or on a cluster."""
    parser.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS", help=help)


def workers_count(value: str) -> int:
    """``--workers``' value: an integer >= 1, or ``auto`` (the machine's CPU count)."""
    if value.strip().lower() == "auto":
        import os

        return os.cpu_count() or 1
    try:
        return _checks.positive_int(value)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (or 'auto': one per CPU)") from None


def add_workers(parser: argparse.ArgumentParser) -> None:
    """``--workers N``: run the work on N local processes (same results as 1)."""
    parser.add_argument(
        "--workers",
        type=workers_count,
        default=1,
        metavar="N",
        help="run the screen and the entries on N local processes, or 'auto' for one per "
        "CPU (default: 1); every file written is the same as with 1",
    )


def standalone(module: ModuleType, argv: list[str] | None = None) -> int:
    """Run a command module as ``python -m <module>`` (the entry point of a command
    module that has one): its own parser (its ``add_arguments``, its ``HELP`` as
    description), then its ``run``.
    """
    spec = getattr(module, "__spec__", None)
    prog = f"python -m {spec.name if spec is not None else module.__name__}"
    parser = argparse.ArgumentParser(prog=prog, description=module.HELP)
    module.add_arguments(parser)
    return module.run(parser.parse_args(argv))
