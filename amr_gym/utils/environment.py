"""The software environment a result was made with, and the lock file that pins it.

Rollouts are bit-for-bit reproducible only in the same environment: numpy, numba and
gymnasium releases have changed v0's digests before, with no change of our code. So

- every result set's ``MANIFEST.json`` records :func:`describe` (Python, platform and the
  version of every installed distribution; :mod:`amr_gym.utils.atomic`);
- ``constraints.txt`` at the checkout's root pins every distribution of the environment
  ``./run.sh`` installs (the base install, every extra, the CPU build of torch); ``run.sh``
  (and so CI) installs with ``pip install -c constraints.txt``;
- ``./run.sh lock`` regenerates it: a fresh virtual environment, the unpinned install,
  then ``python -m amr_gym.utils.environment`` in it (the lock on stdout; run.sh writes it
  to a temporary file and renames it over ``constraints.txt``).

This module imports nothing of amr_gym (:mod:`amr_gym.utils.atomic` imports it).
"""

from __future__ import annotations

import argparse
import platform
import re
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

#: Distributions a lock file leaves out: the project itself and the installers.
UNLOCKED = frozenset({"amr-gym", "pip", "setuptools", "wheel"})
#: The lock file of a checkout.
LOCK_FILE = Path(__file__).resolve().parents[2] / "constraints.txt"


def normalize(name: str) -> str:
    """A distribution's name as PEP 503 compares them (``Foo_bar`` is ``foo-bar``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def installed() -> dict[str, str]:
    """Every installed distribution's normalized name and version, sorted by name."""
    out: dict[str, str] = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if name:
            out.setdefault(normalize(name), dist.version)
    return dict(sorted(out.items()))


def describe() -> dict[str, Any]:
    """The environment of this process: Python, the platform and every distribution."""
    return {
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "packages": installed(),
    }


def read_lock(path: str | Path = LOCK_FILE) -> dict[str, str]:
    """The pins ``name==version`` of a constraints file (comments and blanks skipped).

    Raises:
        ValueError: a line that is not ``name==version``.
    """
    pins: dict[str, str] = {}
    for number, raw in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        match = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", line)
        if match is None:
            raise ValueError(f"{path}:{number}: expected 'name==version', got {raw!r}")
        pins[normalize(match.group(1))] = match.group(2)
    return pins


def lock_differences(path: str | Path = LOCK_FILE) -> list[str]:
    """How this environment differs from the lock file: one line per distribution whose
    version is not the pinned one (or that is missing); empty when it is the locked one.
    Distributions the lock does not name (a developer's extra tools) are not counted.
    """
    have = installed()
    out = []
    for name, pinned in read_lock(path).items():
        version = have.get(name)
        if version != pinned:
            out.append(f"{name} {version or 'not installed'} (locked: {pinned})")
    return out


def lock_text() -> str:
    """The constraints file of this environment."""
    pins = [f"{n}=={v}" for n, v in installed().items() if n not in UNLOCKED]
    header = [
        "# Every distribution of the environment ./run.sh installs, pinned (run.sh and CI",
        "# install with -c constraints.txt). Regenerate: ./run.sh lock",
        f"# Made on {platform.platform()}, Python {platform.python_version()}.",
    ]
    return "\n".join(header + pins) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m amr_gym.utils.environment``: print this environment's lock file, or
    (``--check PATH``) exit 1 naming each package that is not at its pinned version.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", type=Path, help="exit 1 if the environment is not this lock")
    args = parser.parse_args(argv)
    if args.check is not None:
        diff = lock_differences(args.check)
        print("\n".join(diff) if diff else f"the environment is {args.check}'s")
        return 1 if diff else 0
    sys.stdout.write(lock_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
