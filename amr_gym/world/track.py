"""Tracks: a road's centre line, its painted markings, and the line the robot follows.

The paper's robot follows the *outer limit line* of a two-lane road (Sec. V). Here every
track is a road of two lanes; its reference line is the right-hand limit line, offset one
lane width to the right of the centre line. On the figure-8 ``competition`` track that
line is the outer one in the first (left-hand) loop and the inner one in the second.

:meth:`Track.local_coordinates` is the one source of arc length, lateral offset and
heading error for the env, scoring and plots. :class:`LapCounter` turns successive arc
lengths into signed progress and lap times.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amr_gym.world.geometry import LocalCoordinates, Polyline, Pose

#: Sample spacing of built-in and generated tracks, metres.
SAMPLE_SPACING_M = 0.02


@dataclass(frozen=True)
class Marking:
    """One painted shape on the floor: a polygon (M, 2) in metres, and its kind.

    Kinds: ``"left_line"``, ``"right_line"`` (the reference), ``"centre_dash"``,
    ``"zebra"``.
    """

    kind: str
    polygon: np.ndarray


class Track:
    """A two-lane road with painted lines.

    Args:
        name: a short identifier, used in result rows.
        centre: the road's centre line (its direction is the direction of travel).
        lane_width: width of one lane, metres (the PRO rules: about 0.75 m).
        line_width: width of the painted lines, metres.
        start_s: arc length on the reference line where the robot starts, metres.
        zebra_s: arc length on the centre line of the zebra crossing's middle, or None.
        dash_length: length of the dashes of the centre line (and of the gaps), metres.
    """

    def __init__(
        self,
        name: str,
        centre: Polyline,
        *,
        lane_width: float = 0.75,
        line_width: float = 0.05,
        start_s: float = 0.0,
        zebra_s: float | None = None,
        dash_length: float = 0.3,
    ) -> None:
        for label, value in (
            ("lane_width", lane_width),
            ("line_width", line_width),
            ("dash_length", dash_length),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{label} must be a positive finite number, got {value!r}")
        self.name = name
        self.centre = centre
        self.lane_width = float(lane_width)
        self.line_width = float(line_width)
        self.dash_length = float(dash_length)
        self.zebra_s = zebra_s
        self.reference = centre.offset(-lane_width)
        self.left_line = centre.offset(lane_width)
        self.start_s = self.reference.wrap_s(start_s)

    @property
    def closed(self) -> bool:
        """Whether the road is a loop (the laps are then counted modulo its length)."""
        return self.reference.closed

    @property
    def length(self) -> float:
        """Length of the reference line, metres."""
        return self.reference.length

    @property
    def lap_length(self) -> float:
        """Distance that counts as one lap: the loop, or start to end of an open road."""
        return self.length if self.closed else self.length - self.start_s

    @property
    def max_abs_curvature(self) -> float:
        """Largest |curvature| of the reference line, 1/m."""
        return float(np.max(np.abs(self.reference.curvature)))

    def start_pose(self, lateral: float = 0.0, heading_error: float = 0.0) -> Pose:
        """The robot's starting pose on the reference line (optionally displaced)."""
        return self.reference.pose_at(self.start_s, lateral, heading_error)

    def local_coordinates(self, pose: Pose, near_s: float | None = None) -> LocalCoordinates:
        """Arc length, lateral offset (left positive) and heading error of ``pose``
        relative to the reference line. Pass the previous ``s`` as ``near_s`` for the
        O(1) local search (see :meth:`Polyline.local_coordinates`).
        """
        return self.reference.local_coordinates(pose, near_s)

    def curvature_at(self, s: float) -> float:
        """Curvature of the reference line at arc length ``s``, 1/m."""
        return self.reference.curvature_at(s)

    def markings(self) -> list[Marking]:
        """The painted shapes: both limit lines, the centre dashes and the zebra stripes.

        Continuous lines are cut into short strips so that each polygon is simple.
        """
        out: list[Marking] = []
        half = 0.5 * self.line_width
        for kind, line in (("left_line", self.left_line), ("right_line", self.reference)):
            out += [Marking(kind, p) for p in _strips(line, half, 0.5, 0.5)]
        out += [
            Marking("centre_dash", p)
            for p in _strips(self.centre, half, self.dash_length, 2 * self.dash_length)
        ]
        if self.zebra_s is not None:
            out += [Marking("zebra", p) for p in self._zebra()]
        return out

    def _zebra(self, stripes: int = 6, depth: float = 0.5) -> list[np.ndarray]:
        assert self.zebra_s is not None
        x, y, h, _ = self.centre.sample(self.zebra_s)
        t = np.array([math.cos(h), math.sin(h)])
        n = np.array([-math.sin(h), math.cos(h)])
        road = 2 * self.lane_width - 2 * self.line_width
        width = road / (2 * stripes - 1)
        polys = []
        for k in range(stripes):
            a = -0.5 * road + 2 * k * width
            c = np.array([x, y])
            corners = [
                c + a * n - 0.5 * depth * t,
                c + (a + width) * n - 0.5 * depth * t,
                c + (a + width) * n + 0.5 * depth * t,
                c + a * n + 0.5 * depth * t,
            ]
            polys.append(np.array(corners))
        return polys

    def __repr__(self) -> str:
        return f"Track({self.name!r}, length={self.length:.2f} m, closed={self.closed})"


def _strips(line: Polyline, half_width: float, piece: float, period: float) -> list[np.ndarray]:
    """Quadrilateral-chain polygons of width 2*half_width along ``line``: pieces of
    ``piece`` metres every ``period`` metres.
    """
    polys = []
    for k in range(max(int(math.ceil(line.length / period - 1e-9)), 1)):
        s0 = k * period
        s1 = min(s0 + piece, line.length)
        if s1 <= s0:
            continue
        ss = np.linspace(s0, s1, max(2, int(math.ceil((s1 - s0) / 0.05)) + 1))
        left, right = [], []
        for s in ss:
            x, y, h, _ = line.sample(s)
            nx, ny = -math.sin(h), math.cos(h)
            left.append((x + half_width * nx, y + half_width * ny))
            right.append((x - half_width * nx, y - half_width * ny))
        polys.append(np.array(left + right[::-1]))
    return polys


class LapCounter:
    """Signed progress along a track and per-lap times.

    Progress is the sum of signed arc-length increments of the foot point, the short way
    round on a loop: driving backwards undoes progress, and a lap counts only when the net
    distance driven along the line reaches one more lap length. Combined with the local
    projection of :meth:`Track.local_coordinates`, cutting across the infield is not
    progress either (the foot point cannot jump to another branch).

    Args:
        track: the track being driven.
        laps: laps that complete the episode.
    """

    def __init__(self, track: Track, laps: int) -> None:
        self.track = track
        self.laps = laps
        self.reset()

    def reset(self) -> None:
        """Start at the track's start line, at time 0."""
        self._lap_length = self.track.lap_length
        self.s = self.track.start_s
        self.progress = 0.0
        self.lap_times: list[float] = []
        self._lap_start_time = 0.0

    def update(self, s: float, time: float) -> float:
        """Account a new foot point ``s`` reached at ``time`` seconds; returns the signed
        progress of this update, metres.
        """
        ds = self.track.reference.delta_s(s, self.s)
        self.s = s
        self.progress += ds
        while len(self.lap_times) < self.laps and self.progress >= (
            (len(self.lap_times) + 1) * self._lap_length - 1e-9
        ):
            self.lap_times.append(time - self._lap_start_time)
            self._lap_start_time = time
        return ds

    @property
    def laps_completed(self) -> int:
        """Laps completed so far."""
        return len(self.lap_times)

    @property
    def done(self) -> bool:
        """True once ``laps`` laps are completed."""
        return len(self.lap_times) >= self.laps

    @property
    def lap_progress(self) -> float:
        """Fraction of the current lap driven, in [0, 1] (1 once all laps are done)."""
        completed = len(self.lap_times)
        if completed >= self.laps:
            return 1.0
        frac = self.progress / self._lap_length - completed
        return min(max(frac, 0.0), 1.0)

    @property
    def total_progress(self) -> float:
        """Fraction of all ``laps`` driven, in [0, 1]."""
        return min(max(self.progress / (self.laps * self._lap_length), 0.0), 1.0)
