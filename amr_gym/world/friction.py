"""Friction patches: regions of the floor where the tyres grip less (a wet, oily or
polished stretch of the hall floor).

A :class:`FrictionPatch` is a rectangle in world coordinates (centre, heading, length
along the heading, width across it) on which the tyre-floor friction coefficient is
multiplied by ``mu_scale`` in ``(0, 1]``; where patches overlap the most slippery one
counts (:func:`friction_scale`). Only a plant with tyre friction applies them (the
dynamic plant, :mod:`amr_gym.plants.dynamic`, looks up each wheel's contact point at every
physics sub-step); the others refuse them (:func:`amr_gym.plants.conditions.check_plant`).

:class:`FrictionPatchRanges` is their distribution, part of a condition
(``Conditions(friction_patches=...)``): a number of patches, each centred on the track's
reference line at an arc length drawn uniformly along it (``placement="uniform"``) or
with a density proportional to ``|curvature|`` (``"curves"``: only the curves), oriented
along the line there, with its length, width and ``mu_scale`` drawn uniformly from their
ranges.

This module imports no gymnasium and no plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from amr_gym.utils.checks import is_int, is_real

if TYPE_CHECKING:
    from amr_gym.world.track import Track

#: How :class:`FrictionPatchRanges` places patches along the track.
PLACEMENTS: tuple[str, ...] = ("uniform", "curves")
#: Largest side of a patch, m (a hall floor; beyond it a patch is a different floor).
MAX_PATCH_SIZE = 50.0
#: Most patches one condition draws.
MAX_PATCHES = 20
#: Where the ``"curves"`` placement samples the track's curvature, m.
_CURVATURE_SAMPLING = 0.05


def _check_number(name: str, value, lo: float, hi: float, open_lo: bool = False) -> None:
    ok = is_real(value) and math.isfinite(float(value))
    ok = ok and (float(value) > lo if open_lo else float(value) >= lo) and float(value) <= hi
    if not ok:
        bracket = "(" if open_lo else "["
        raise ValueError(f"{name} must be a number in {bracket}{lo}, {hi}], got {value!r}")


@dataclass(frozen=True)
class FrictionPatch:
    """A rectangle of the floor where the friction coefficient is ``mu_scale`` times the
    floor's (world coordinates, metres and radians).

    Args:
        x: centre, m.
        y: centre, m.
        heading: direction of the ``length`` side, rad.
        length: side along ``heading``, m, in ``(0, MAX_PATCH_SIZE]``.
        width: side across it, m, in ``(0, MAX_PATCH_SIZE]``.
        mu_scale: factor on the tyre-floor friction coefficient on the patch, ``(0, 1]``.
    """

    x: float
    y: float
    heading: float
    length: float
    width: float
    mu_scale: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "heading"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(float(value))):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        _check_number("length", self.length, 0.0, MAX_PATCH_SIZE, open_lo=True)
        _check_number("width", self.width, 0.0, MAX_PATCH_SIZE, open_lo=True)
        _check_number("mu_scale", self.mu_scale, 0.0, 1.0, open_lo=True)

    def contains(self, x: float, y: float) -> bool:
        """Whether the floor point ``(x, y)`` lies on the patch (edges included)."""
        dx, dy = x - self.x, y - self.y
        c, s = math.cos(self.heading), math.sin(self.heading)
        along, across = dx * c + dy * s, -dx * s + dy * c
        return abs(along) <= 0.5 * self.length and abs(across) <= 0.5 * self.width

    def corners(self) -> np.ndarray:
        """The rectangle's four corners, ``(4, 2)``, counter-clockwise (for drawing)."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        hl, hw = 0.5 * self.length, 0.5 * self.width
        local = np.array([(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)])
        return local @ np.array([[c, s], [-s, c]]) + (self.x, self.y)


def friction_scale(patches: tuple[FrictionPatch, ...], x: float, y: float) -> float:
    """The factor on the friction coefficient at ``(x, y)``: the smallest ``mu_scale`` of
    the patches that contain it, 1.0 on the bare floor.
    """
    scale = 1.0
    for patch in patches:
        if patch.mu_scale < scale and patch.contains(x, y):
            scale = patch.mu_scale
    return scale


def patch_on_track(
    track: Track, s: float, length: float, width: float, mu_scale: float
) -> FrictionPatch:
    """A patch centred on ``track``'s reference line at arc length ``s``, along it."""
    x, y, heading, _ = track.reference.sample(s)
    return FrictionPatch(float(x), float(y), float(heading), length, width, mu_scale)


def _check_pair(name: str, pair, lo: float, hi: float, open_lo: bool, integer: bool) -> None:
    ok = isinstance(pair, tuple) and len(pair) == 2
    ok = ok and all((is_int(v) if integer else is_real(v)) for v in pair)
    ok = ok and all(math.isfinite(float(v)) and float(v) <= hi for v in pair)
    ok = ok and all((float(v) > lo if open_lo else float(v) >= lo) for v in pair)
    if not (ok and float(pair[0]) <= float(pair[1])):
        kind = "integers" if integer else "numbers"
        low = f"{lo} < low" if open_lo else f"{lo} <= low"
        raise ValueError(
            f"{name} must be a (low, high) tuple of {kind} with {low} <= high <= {hi}, got {pair!r}"
        )


@dataclass(frozen=True)
class FrictionPatchRanges:
    """A distribution of friction patches along a track (module doc); each pair is a
    uniform ``(low, high)`` range (equal ends: a fixed value).

    Args:
        count: number of patches (integers, inclusive), at most :data:`MAX_PATCHES`.
        length: length along the track, m.
        width: width across it, m (the robot's wheels are 0.44 m apart: a patch narrower
            than that may catch one wheel only).
        mu_scale: factor on the friction coefficient, in ``(0, 1]``.
        placement: ``"uniform"`` along the track or ``"curves"`` (density ``|kappa|``).
    """

    count: tuple[int, int] = (1, 1)
    length: tuple[float, float] = (1.0, 2.0)
    width: tuple[float, float] = (1.0, 1.5)
    mu_scale: tuple[float, float] = (0.05, 0.1)
    placement: str = "uniform"

    def __post_init__(self) -> None:
        _check_pair("count", self.count, 0, MAX_PATCHES, open_lo=False, integer=True)
        _check_pair("length", self.length, 0.0, MAX_PATCH_SIZE, open_lo=True, integer=False)
        _check_pair("width", self.width, 0.0, MAX_PATCH_SIZE, open_lo=True, integer=False)
        _check_pair("mu_scale", self.mu_scale, 0.0, 1.0, open_lo=True, integer=False)
        if self.placement not in PLACEMENTS:
            raise ValueError(
                f"unknown placement {self.placement!r}: expected one of {', '.join(PLACEMENTS)}"
            )

    def draw(self, rng: np.random.Generator, track: Track) -> tuple[FrictionPatch, ...]:
        """The patches of one episode on ``track``, every number from ``rng``."""
        n = int(rng.integers(self.count[0], self.count[1] + 1))
        patches = []
        for _ in range(n):
            s = self._arc_length(rng, track)
            length = float(rng.uniform(*self.length))
            width = float(rng.uniform(*self.width))
            mu_scale = float(rng.uniform(*self.mu_scale))
            patches.append(patch_on_track(track, s, length, width, mu_scale))
        return tuple(patches)

    def check_track(self, track: Track) -> None:
        """Raise if the patches cannot be placed on ``track`` (``"curves"`` on a track
        without curves).
        """
        if self.placement == "curves" and self.count[1] > 0:
            _curve_cdf(track)

    def _arc_length(self, rng: np.random.Generator, track: Track) -> float:
        if self.placement == "uniform":
            return float(rng.uniform(0.0, track.length))
        s, cdf = _curve_cdf(track)
        return float(s[min(int(np.searchsorted(cdf, rng.uniform())), len(s) - 1)])


def _curve_cdf(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths along ``track`` and the cumulative distribution of ``|curvature|``."""
    n = max(int(track.length / _CURVATURE_SAMPLING), 2)
    s = (np.arange(n) + 0.5) * (track.length / n)
    weight = np.abs([track.curvature_at(x) for x in s])
    if not weight.sum() > 0.0:
        raise ValueError(
            f"friction patches with placement='curves' on {track.name!r}, which has no "
            "curves: use placement='uniform'"
        )
    return s, np.cumsum(weight) / weight.sum()
