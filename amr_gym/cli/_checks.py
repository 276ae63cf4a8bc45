"""Checks of command-line values shared by the commands (errors as argparse errors)."""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

#: Help of ``--unsafe-load`` (the same words wherever a model zip is loaded).
UNSAFE_LOAD_HELP = (
    "load SB3 model zips with stable-baselines3's full loader, which unpickles and so "
    "EXECUTES CODE stored in the file: only for zips you trust (default: a zip is read as "
    "data, nothing in it is run)"
)


def writable_dir(value: str) -> Path:
    """An argparse type: a directory that exists or can be made, and can be written."""
    path = Path(value)
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise argparse.ArgumentTypeError(f"{value}: {probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{value}: {probe} is not writable")
    try:  # access() can be wrong (root, read-only mounts, ACLs): try a file
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(
            f"{value}: cannot write in {probe}: {exc.strerror or exc}"
        ) from exc
    return path


def _parse(value: str, cast, expected: str):
    """``cast(value)``, or an argparse error saying what was ``expected``."""
    try:
        return cast(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {value!r}") from None


def positive_int(value: str) -> int:
    """An argparse type: an integer >= 1."""
    number = _parse(value, int, "an integer >= 1")
    if number < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {number}")
    return number


def positive_float(value: str) -> float:
    """An argparse type: a finite number > 0."""
    number = _parse(value, float, "a number > 0")
    if not (number > 0 and number != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {value!r}")
    return number


def track_name(value: str) -> str:
    """An argparse type: a track :func:`amr_gym.world.tracks.make_track` knows."""
    from amr_gym.world.tracks import make_track

    try:
        make_track(value)
    except (ValueError, KeyError) as exc:
        raise argparse.ArgumentTypeError(str(exc).strip("'\"")) from None
    return value


def plant_name(value: str) -> str:
    """An argparse type: a plant of :data:`amr_gym.plants.PLANTS`."""
    from amr_gym.plants import PLANTS

    if value not in PLANTS:
        raise argparse.ArgumentTypeError(
            f"unknown plant {value!r}: expected one of {', '.join(PLANTS)}"
        )
    return value
