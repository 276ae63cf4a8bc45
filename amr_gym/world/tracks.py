"""Built-in tracks, a seeded generator of smooth closed tracks, and the track families.

Names :func:`make_track` accepts, exactly (no whitespace, ASCII digits, no leading zero):
``competition``, ``oval``, ``straight``, ``generated-<seed>`` and ``<family>-<seed>`` for
each family of :data:`FAMILIES` (:mod:`amr_gym.world.families`), ``<seed>`` an integer
``>= 0``.

``competition`` approximates the autonomous-driving road of the Portuguese Robotics Open
(Festival Nacional de Robótica), the paper's target competition: a figure-8 two-lane road,
white lines on a black floor of about 16.7 m x 6.95 m, lanes of about 0.75 m, a zebra
crossing at the centre, the robot starting in front of it. Approximations, since the paper
gives only a photograph (Fig. 8): the two loops are circular arcs of centre-line radius
2.5 m whose centres are 10 m apart, joined by straight diagonals crossing at the zebra
(no transition curves); the painted lines are 5 cm wide; the centre dashes are 0.3 m long.
The painted road then spans 16.55 m x 6.55 m, inside the stated floor.

This module imports no gymnasium.
"""

from __future__ import annotations

import functools
import math
import re

import numpy as np

from amr_gym.world.families import FAMILY_SPECS, family_track
from amr_gym.world.geometry import Polyline, Pose, integrate_segments
from amr_gym.world.track import SAMPLE_SPACING_M, Track

#: Names accepted by :func:`make_track` besides ``"generated-<seed>"``.
BUILTIN_TRACKS: tuple[str, ...] = ("competition", "oval", "straight")

#: Seeded track families (:mod:`amr_gym.world.families`): ``"<family>-<seed>"`` is a track.
FAMILIES: tuple[str, ...] = tuple(FAMILY_SPECS)

#: ``<name>-<seed>``: a lower-case name, then a seed of ASCII digits without a leading zero.
_SEEDED = re.compile(r"([a-z0-9]+)-(0|[1-9][0-9]*)", flags=re.ASCII)
#: Seeds are below 2**63 (NumPy's seed sequences take more; names stay short).
_MAX_SEED = 2**63


def competition_track(
    loop_radius: float = 2.5, centre_distance: float = 10.0, lane_width: float = 0.75
) -> Track:
    """The figure-8 road (see the module docstring for what is approximated)."""
    c = 0.5 * centre_distance
    alpha = math.asin(loop_radius / c)
    straight = math.sqrt(c * c - loop_radius * loop_radius)
    sweep = math.pi + 2.0 * alpha
    pieces = [
        (straight, 0.0),
        (loop_radius * sweep, 1.0 / loop_radius),
        (2.0 * straight, 0.0),
        (loop_radius * sweep, -1.0 / loop_radius),
        (straight, 0.0),
    ]
    xy, heading, kappa = integrate_segments(
        pieces, start=Pose(0.0, 0.0, -alpha), spacing=SAMPLE_SPACING_M
    )
    centre = Polyline(xy, closed=True, heading=heading, curvature=kappa)
    ref_length = centre.offset(-lane_width).length
    return Track(
        "competition", centre, lane_width=lane_width, start_s=ref_length - 1.0, zebra_s=0.0
    )


def oval_track(straight: float = 4.0, radius: float = 1.5, lane_width: float = 0.75) -> Track:
    """A stadium: two straights joined by half circles, driven anticlockwise."""
    pieces = [(straight, 0.0), (math.pi * radius, 1.0 / radius)] * 2
    xy, heading, kappa = integrate_segments(
        pieces, start=Pose(0.0, 0.0, 0.0), spacing=SAMPLE_SPACING_M
    )
    centre = Polyline(xy, closed=True, heading=heading, curvature=kappa)
    return Track("oval", centre, lane_width=lane_width, start_s=0.5)


def straight_track(length: float = 100.0, lane_width: float = 0.75) -> Track:
    """An open straight road, for step-response experiments (Fig. 12): 100 m, a minute
    and a half at the nominal speed.
    """
    n = int(math.ceil(length / SAMPLE_SPACING_M)) + 1
    x = np.linspace(0.0, length, n)
    centre = Polyline(
        np.stack([x, np.zeros(n)], axis=1), closed=False, heading=np.zeros(n), curvature=np.zeros(n)
    )
    return Track("straight", centre, lane_width=lane_width, start_s=1.0)


def generate_track(
    seed: int,
    *,
    mean_radius: float = 3.0,
    max_curvature: float = 0.5,
    harmonics: int = 4,
    amplitude: float = 0.35,
    lane_width: float = 0.75,
) -> Track:
    """A smooth closed track from a seed: ``r(phi) = R (1 + sum_k a_k cos(k phi + p_k))``.

    The radial function keeps the curve simple (star-shaped about the origin); amplitudes
    are shrunk until the centre line's |curvature| <= ``max_curvature`` everywhere. The
    direction of travel (clockwise or not) is drawn too. Same seed, same track.
    """
    if not 0.0 < max_curvature < 1.0 / lane_width:
        raise ValueError(
            f"max_curvature must be in (0, {1.0 / lane_width:.3f}) 1/m for lane width "
            f"{lane_width} m, got {max_curvature!r}"
        )
    if max_curvature * mean_radius <= 1.0:
        raise ValueError(
            f"a circle of mean_radius {mean_radius} m already has curvature "
            f"{1 / mean_radius:.3f} > max_curvature {max_curvature}"
        )
    rng = np.random.default_rng(seed)
    k = np.arange(2, harmonics + 2)
    a = rng.uniform(0.0, amplitude, size=k.size) / k
    p = rng.uniform(0.0, 2.0 * math.pi, size=k.size)
    clockwise = bool(rng.integers(2))
    phi = np.linspace(0.0, 2.0 * math.pi, 20000, endpoint=False)
    for _ in range(100):
        r, dr, ddr = _radial(phi, mean_radius, a, k, p)
        kappa = (r * r + 2 * dr * dr - r * ddr) / (r * r + dr * dr) ** 1.5
        if np.min(r) > 0 and np.max(np.abs(kappa)) <= max_curvature:
            break
        a = 0.8 * a
    # Resample uniformly in arc length.
    speed = np.sqrt(r * r + dr * dr)
    s = np.concatenate([[0.0], np.cumsum(speed) * (phi[1] - phi[0])])
    n = int(s[-1] // SAMPLE_SPACING_M)
    phi_u = np.interp(np.arange(n) * (s[-1] / n), s, np.append(phi, 2 * math.pi))
    r, dr, ddr = _radial(phi_u, mean_radius, a, k, p)
    x, y = r * np.cos(phi_u), r * np.sin(phi_u)
    dx, dy = dr * np.cos(phi_u) - r * np.sin(phi_u), dr * np.sin(phi_u) + r * np.cos(phi_u)
    heading = np.arctan2(dy, dx)
    kappa = (r * r + 2 * dr * dr - r * ddr) / (r * r + dr * dr) ** 1.5
    if clockwise:
        y, heading, kappa = -y, -heading, -kappa
    centre = Polyline(np.stack([x, y], axis=1), closed=True, heading=heading, curvature=kappa)
    return Track(f"generated-{seed}", centre, lane_width=lane_width, start_s=0.0)


def _radial(phi, mean_radius, a, k, p):
    arg = np.outer(phi, k) + p
    r = mean_radius * (1.0 + np.cos(arg) @ a)
    dr = mean_radius * (-(np.sin(arg) * k) @ a)
    ddr = mean_radius * (-(np.cos(arg) * k * k) @ a)
    return r, dr, ddr


@functools.lru_cache(maxsize=256)
def make_track(name: str) -> Track:
    """A track by name: one of :data:`BUILTIN_TRACKS`, ``"generated-<seed>"`` or
    ``"<family>-<seed>"`` for a family of :data:`FAMILIES` (e.g. ``"sbend-3"``).

    The name must match exactly: ``<seed>`` is ASCII digits without a leading zero,
    ``0 <= seed < 2**63``. Tracks are immutable, so the same object is shared by every
    caller.

    Raises:
        TypeError: if ``name`` is not a str.
        ValueError: for any other name, with the forms allowed.
    """
    if not isinstance(name, str):
        raise TypeError(f"track name must be a str, got {type(name).__name__}")
    if name == "competition":
        return competition_track()
    if name == "oval":
        return oval_track()
    if name == "straight":
        return straight_track()
    match = _SEEDED.fullmatch(name)
    if match and int(match.group(2)) < _MAX_SEED:
        family, seed = match.group(1), int(match.group(2))
        if family == "generated":
            return generate_track(seed)
        if family in FAMILY_SPECS:
            return family_track(family, seed)
    raise ValueError(f"unknown track {name!r}: {allowed_names()}")


def allowed_names() -> str:
    """The forms of track name :func:`make_track` accepts, as one sentence."""
    seeded = ", ".join(f"'{f}-<seed>'" for f in ("generated", *FAMILIES))
    return (
        f"expected one of {', '.join(BUILTIN_TRACKS)}, or one of {seeded} "
        f"with <seed> an integer in [0, 2**63) in ASCII digits without a leading zero "
        f"(e.g. 'generated-7', 'sbend-3')"
    )
