"""Hidden evaluation: what the grade is measured on, drawn from an instructor's secret.

Every hidden draw is a seed derived by HMAC-SHA-256 of the secret with a label
(``assignment/purpose/index``): :func:`derive_seed`. Without the secret nobody can tell
which tracks, seeds, noise levels and robot the grader uses, and every secret gives
other ones; with the same secret the grader is deterministic (a regrade gives the same
verdict). The secret comes from a file (``--secret-file``) or a file descriptor
(``--secret-fd``), never from an environment (:func:`load_secret`): the variable
:data:`SECRET_ENV` is still read, with a loud warning, and removed from the grader's
environment at once, but the shell that set it keeps it where the grading user's other
processes can read it. It never enters the repository; without one the grader runs in
*practice mode* on the public test tracks (:data:`PRACTICE_TRACKS`).

The draws:

- tracks: a track family of :data:`amr_gym.world.tracks.FAMILIES` and a seed, both
  secret-derived, the seed beyond every public split (:data:`HIDDEN_SEED_BASE`): S-bends,
  hairpins, straights into sharp corners, clothoids, figure-8s, open roads, PRO-style
  roads, none of which the public protocol tracks are;
- conditions: the episode's reset seed (hence its start offset and camera noise sample),
  a camera-noise level in :data:`NOISE_RANGE_PX`;
- the robot: a member of the calibration ensemble (:mod:`amr_gym.plants.ensemble`): a
  physically plausible robot whose linearisation fits the paper's ``G_ol``, not the
  default one (:func:`perturbed_robot`, within :data:`ROBOT_BOUNDS`, stays for callers
  that want a nearby robot).

This module imports no gymnasium.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from amr_gym.plants.base import RobotParameters
from amr_gym.plants.ensemble import load_ensemble
from amr_gym.world.camera import CameraParameters
from amr_gym.world.tracks import FAMILIES

#: Environment variable that may hold the instructor's secret.
SECRET_ENV = "AMR_GYM_GRADER_SECRET"
#: Fewest characters of a secret (a short one could be guessed from the verdicts).
MIN_SECRET_CHARS = 16
#: Hidden generated tracks are ``generated-<HIDDEN_SEED_BASE + n>``, n < 2**40: beyond
#: every public split (train 0-199, validation 500-503, test 1000-1007).
HIDDEN_SEED_BASE = 10**6
#: Practice mode: the public held-out tracks (the leaderboard's first two).
PRACTICE_TRACKS: tuple[str, ...] = ("competition", "generated-1000")
#: Range of the hidden camera-noise standard deviation, pixels (the protocol's 1 px
#: within a factor 1.5: a webcam in a lit or dim room).
NOISE_RANGE_PX: tuple[float, float] = (0.7, 1.5)

#: Plausible bounds of the hidden robot, as (low, high) factors of the default, or
#: absolute ranges where marked. The defaults are estimates or calibrated values
#: (:class:`RobotParameters`): a wheel base measured within 10 %, a speed that varies
#: with the battery by 5 %, a motor lag within a factor 1.4, a dead-zone between 0.05
#: and 0.15 V, a webcam mounted 2 cm higher or lower and tilted by up to 2 degrees.
ROBOT_BOUNDS: dict[str, tuple[float, float]] = {
    "wheel_base": (0.9, 1.1),
    "nominal_speed": (0.95, 1.05),
    "motor_time_constant": (0.7, 1.4),
    "dead_zone": (0.05, 0.15),  # volts, absolute
    "camera_height": (0.95, 1.05),
    "camera_tilt": (-0.035, 0.035),  # radians, added
}


#: Most characters of a secret (a longer file is probably not the secret file).
MAX_SECRET_CHARS = 4096


class SecretError(ValueError):
    """The secret given is malformed (empty, too short, binary, several lines...)."""


@dataclass(frozen=True)
class Secret:
    """The instructor's secret (its text never appears in a report or a repr).

    ``path``: the file it was read from, if any (to check the sandbox cannot read it).
    """

    key: bytes
    path: str | None = field(default=None, compare=False)

    def __repr__(self) -> str:
        return "Secret(<hidden>)"


def parse_secret(raw: bytes, source: str) -> Secret:
    """The secret in ``raw`` (one line of printable text, surrounding blanks stripped).

    Raises:
        SecretError: naming ``source`` and what is wrong with it.
    """
    hint = "make one with: python -c 'import secrets; print(secrets.token_hex(16))'"
    if len(raw) > MAX_SECRET_CHARS:
        raise SecretError(f"the {source} holds {len(raw)} bytes: a secret is one short line")
    try:
        text = raw.decode("utf-8").strip()
    except UnicodeDecodeError:
        raise SecretError(f"the {source} is not UTF-8 text (a binary file?); {hint}") from None
    if not text:
        raise SecretError(f"the {source} is empty; {hint}")
    if "\n" in text or "\r" in text:
        raise SecretError(f"the {source} holds several lines: a secret is one line; {hint}")
    if not text.isprintable():
        raise SecretError(f"the {source} holds control characters; {hint}")
    if len(text) < MIN_SECRET_CHARS:
        raise SecretError(
            f"the {source} holds {len(text)} characters: use at least {MIN_SECRET_CHARS}; {hint}"
        )
    return Secret(text.encode("utf-8"))


def _warn(message: str) -> None:
    bar = "!" * 78
    print(f"{bar}\nWARNING: {message}\n{bar}", file=sys.stderr, flush=True)


def load_secret(
    path: str | os.PathLike | None = None, *, fd: int | None = None, use_env: bool = True
) -> Secret | None:
    """The secret from the file ``path``, else the file descriptor ``fd`` (read to its end
    and closed), else (``use_env``) from :data:`SECRET_ENV`, else None.

    The variable is accepted with a loud warning on stderr and removed from this
    process's environment at once (the process that set it still holds it).

    Raises:
        SecretError: if the secret is malformed (:func:`parse_secret`), or both ``path``
            and ``fd`` are given, or ``fd`` is not an open descriptor.
        FileNotFoundError: if ``path`` is given and does not exist.
    """
    if path is not None and fd is not None:
        raise SecretError("give the secret as a file or a file descriptor, not both")
    if path is not None:
        secret = parse_secret(Path(path).read_bytes(), f"secret file {path}")
        mode = os.stat(path).st_mode
        if mode & 0o077:
            _warn(
                f"the secret file {path} is readable by other users (mode {mode & 0o777:o}): "
                f"chmod 600 {path}"
            )
        return Secret(secret.key, path=os.path.realpath(path))
    if fd is not None:
        try:
            with os.fdopen(fd, "rb", closefd=True) as stream:
                raw = stream.read(MAX_SECRET_CHARS + 1)
        except OSError as exc:
            raise SecretError(f"cannot read the secret from file descriptor {fd}: {exc}") from None
        return parse_secret(raw, f"secret on file descriptor {fd}")
    if not use_env or SECRET_ENV not in os.environ:
        return None
    raw = os.environ.pop(SECRET_ENV).encode("utf-8", "surrogateescape")
    _warn(
        f"the secret came from ${SECRET_ENV}: every process of the shell that set it (and "
        "their parents) holds it in /proc/<pid>/environ. Use --secret-file or --secret-fd; "
        "the variable is now removed from the grader's environment."
    )
    if not raw.strip():
        return None
    return parse_secret(raw, f"${SECRET_ENV}")


def derive_seed(secret: Secret, label: str) -> int:
    """A 63-bit seed from HMAC-SHA-256(secret, label).

    >>> s = Secret(b"a test secret, not a real one")
    >>> derive_seed(s, "beat_lead/track/0") == derive_seed(s, "beat_lead/track/0")
    True
    >>> derive_seed(s, "beat_lead/track/0") == derive_seed(s, "beat_lead/track/1")
    False
    """
    digest = hmac.new(secret.key, label.encode("utf-8"), hashlib.sha256).digest()
    return int.from_bytes(digest[:8], "big") >> 1


def rng(secret: Secret, label: str) -> np.random.Generator:
    """A generator seeded by :func:`derive_seed`."""
    return np.random.default_rng(derive_seed(secret, label))


def hidden_tracks(secret: Secret, assignment: str, n: int) -> tuple[str, ...]:
    """``n`` hidden track names, ``<family>-<seed>``: family and seed secret-derived."""
    names = []
    for i in range(n):
        family = FAMILIES[derive_seed(secret, f"{assignment}/family/{i}") % len(FAMILIES)]
        seed = HIDDEN_SEED_BASE + derive_seed(secret, f"{assignment}/track/{i}") % 2**40
        names.append(f"{family}-{seed}")
    return tuple(names)


def hidden_seeds(secret: Secret, assignment: str, n: int) -> tuple[int, ...]:
    """``n`` reset seeds of the env (start offset, noise samples)."""
    return tuple(derive_seed(secret, f"{assignment}/seed/{i}") % 2**32 for i in range(n))


def hidden_noise_px(secret: Secret, assignment: str, index: int) -> float:
    """The camera-noise level of hidden episode ``index``, in :data:`NOISE_RANGE_PX`."""
    return float(rng(secret, f"{assignment}/noise/{index}").uniform(*NOISE_RANGE_PX))


def perturbed_robot(
    generator: np.random.Generator, scale: float = 1.0
) -> tuple[RobotParameters, CameraParameters]:
    """A robot drawn uniformly within :data:`ROBOT_BOUNDS` shrunk by ``scale`` about the
    defaults (``scale = 0`` is the default robot).
    """
    if not 0.0 <= scale <= 1.0:
        raise ValueError(f"scale must be in [0, 1], got {scale!r}")
    robot, camera = RobotParameters(), CameraParameters()

    def factor(key: str) -> float:
        lo, hi = ROBOT_BOUNDS[key]
        return 1.0 + scale * (generator.uniform(lo, hi) - 1.0)

    def absolute(key: str, default: float) -> float:
        lo, hi = ROBOT_BOUNDS[key]
        return default + scale * (generator.uniform(lo, hi) - default)

    robot = replace(
        robot,
        wheel_base=robot.wheel_base * factor("wheel_base"),
        nominal_speed=robot.nominal_speed * factor("nominal_speed"),
        motor_time_constant=robot.motor_time_constant * factor("motor_time_constant"),
        dead_zone=absolute("dead_zone", robot.dead_zone),
    )
    camera = replace(
        camera,
        height=camera.height * factor("camera_height"),
        tilt=absolute("camera_tilt", 0.0) + camera.tilt,
    )
    return robot, camera


def hidden_robot(
    secret: Secret, assignment: str, attempt: int = 0
) -> tuple[RobotParameters, CameraParameters]:
    """The hidden robot of ``assignment``: a secret-chosen member of the calibration
    ensemble (``attempt`` > 0: the next draw, for a caller that rejects one).
    """
    members = load_ensemble()
    member = members[derive_seed(secret, f"{assignment}/robot/{attempt}") % len(members)]
    return member.robot, member.camera
