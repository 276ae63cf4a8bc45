"""Planar curves with arc-length parametrisation, and projection onto them.

The per-step scalar paths (:meth:`Polyline.sample`, the local search of
:meth:`Polyline.local_coordinates`) are compiled (:mod:`amr_gym.world._kernels`); they do the
same floating-point operations as plain Python would, in the same order.

This module imports no gymnasium: controllers, identification and tests use it directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amr_gym.world import _kernels

#: Segments examined on each side of the predicted one by a local projection.
_LOCAL_HALF_WINDOW = 2
#: Upper bound on window shifts of one local projection (hill-climbing steps).
_MAX_WINDOW_SHIFTS = 64


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, init=False)
class Pose:
    """A planar pose: position in metres and heading in radians (CCW from +x)."""

    x: float
    y: float
    theta: float

    def __init__(self, x: float, y: float, theta: float) -> None:
        # The generated __init__ of a frozen dataclass sets each field through
        # object.__setattr__; filling the instance's dict does the same in half the time
        # (the env makes a pose every step). Still frozen: assignment raises.
        attrs = self.__dict__
        attrs["x"], attrs["y"], attrs["theta"] = x, y, theta


def pose_beside(
    x: float, y: float, heading: float, lateral: float = 0.0, heading_error: float = 0.0
) -> Pose:
    """The pose ``lateral`` metres to the left of the point ``(x, y)`` of a curve whose
    tangent there has ``heading``, turned by ``heading_error`` from it.
    """
    return Pose(
        x - lateral * math.sin(heading),
        y + lateral * math.cos(heading),
        wrap_angle(heading + heading_error),
    )


@dataclass(frozen=True, init=False)
class LocalCoordinates:
    """Where a pose lies relative to a curve.

    Attributes:
        s: arc length of the foot point along the curve, metres, in [0, length).
        lateral: signed distance from the curve, metres, positive to the left of the
            direction of travel.
        heading_error: pose heading minus curve heading, radians, in [-pi, pi).
        segment: index of the segment holding the foot point (a hint for the next call).
    """

    s: float
    lateral: float
    heading_error: float
    segment: int

    def __init__(self, s: float, lateral: float, heading_error: float, segment: int) -> None:
        # As Pose.__init__ (one per step, too).
        attrs = self.__dict__
        attrs["s"], attrs["lateral"] = s, lateral
        attrs["heading_error"], attrs["segment"] = heading_error, segment


class Polyline:
    """A densely sampled planar curve, open or closed, with arc length and curvature.

    The vertices are given once and never change: every array is read-only.

    Args:
        xy: vertices, shape (N, 2), metres. For a closed curve the last vertex is not
            repeated: the closing segment is implicit.
        closed: whether the curve is a loop.
        heading: tangent direction at each vertex, radians; estimated from the vertices
            when omitted.
        curvature: signed curvature at each vertex, 1/m (positive turning left);
            estimated from the vertices when omitted.
    """

    def __init__(
        self,
        xy: np.ndarray,
        *,
        closed: bool,
        heading: np.ndarray | None = None,
        curvature: np.ndarray | None = None,
    ) -> None:
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] < 3:
            raise ValueError(f"xy must have shape (N, 2) with N >= 3, got {xy.shape}")
        if not np.all(np.isfinite(xy)):
            raise ValueError("xy must be finite")
        self.closed = bool(closed)
        ends = np.vstack([xy, xy[:1]]) if closed else xy
        seg = np.diff(ends, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        if np.any(seg_len <= 0.0):
            raise ValueError("consecutive vertices must be distinct")
        self.xy = xy
        self.seg_start = ends[:-1]
        self.seg_vec = seg
        self.seg_len = seg_len
        self.seg_dir = seg / seg_len[:, None]
        self.s = np.concatenate([[0.0], np.cumsum(seg_len)])[: len(xy)]
        self.length = float(np.sum(seg_len))
        if heading is None:
            heading = self._estimate_heading()
        if curvature is None:
            curvature = self._estimate_curvature(np.asarray(heading))
        self.heading = np.asarray(heading, dtype=np.float64)
        self.curvature = np.asarray(curvature, dtype=np.float64)
        if self.heading.shape != (len(xy),) or self.curvature.shape != (len(xy),):
            raise ValueError("heading and curvature need one value per vertex")
        for array in (
            self.xy,
            self.seg_start,
            self.seg_vec,
            self.seg_len,
            self.seg_dir,
            self.s,
            self.heading,
            self.curvature,
        ):
            array.setflags(write=False)
        # The tables of the compiled per-step paths (amr_gym.world._kernels): one row per vertex
        # (arc length, heading, curvature) and one per segment (start, direction, length).
        # Private, and left writable: a copy (deepcopy, pickle) of a read-only array is
        # writable, and numba compiles once per kind of array.
        self._vertex_table = np.column_stack([self.s, self.heading, self.curvature])
        self._segment_table = np.column_stack([self.seg_start, self.seg_dir, self.seg_len])

    @property
    def n_segments(self) -> int:
        """Number of segments (N for a closed curve, N - 1 for an open one)."""
        return len(self.seg_len)

    def _estimate_heading(self) -> np.ndarray:
        if self.closed:
            prev_dir = np.roll(self.seg_dir, 1, axis=0)
            mean = prev_dir + self.seg_dir
        else:
            mean = np.vstack(
                [self.seg_dir[:1], self.seg_dir[:-1] + self.seg_dir[1:], self.seg_dir[-1:]]
            )
        return np.arctan2(mean[:, 1], mean[:, 0])

    def _estimate_curvature(self, heading: np.ndarray) -> np.ndarray:
        if self.closed:
            dtheta = np.angle(np.exp(1j * (np.roll(heading, -1) - np.roll(heading, 1))))
            ds = self.seg_len + np.roll(self.seg_len, 1)
            return dtheta / ds
        dtheta = np.angle(np.exp(1j * np.gradient(np.unwrap(heading))))
        return dtheta / np.gradient(self.s)

    def wrap_s(self, s: float) -> float:
        """Map an arc length onto the curve: modulo the length if closed, else clipped."""
        if self.closed:
            return float(s % self.length)
        return float(min(max(s, 0.0), self.length))

    def delta_s(self, s_new: float, s_old: float) -> float:
        """Signed arc length from ``s_old`` to ``s_new``, the short way round if closed."""
        d = s_new - s_old
        if self.closed:
            d = (d + 0.5 * self.length) % self.length - 0.5 * self.length
        return float(d)

    def sample(self, s: float) -> tuple[float, float, float, float]:
        """Point, heading and curvature at arc length ``s``: (x, y, heading, curvature)."""
        return _kernels.polyline_sample(
            self._vertex_table, self._segment_table, self.closed, self.length, float(s)
        )

    def pose_at(self, s: float, lateral: float = 0.0, heading_error: float = 0.0) -> Pose:
        """The pose at arc length ``s``, ``lateral`` metres to the left, turned by
        ``heading_error``: the inverse of :meth:`local_coordinates`.
        """
        x, y, heading, _ = self.sample(s)
        return pose_beside(x, y, heading, lateral, heading_error)

    def curvature_at(self, s: float) -> float:
        """Signed curvature at arc length ``s``, 1/m."""
        return self.sample(s)[3]

    def local_coordinates(self, pose: Pose, near_s: float | None = None) -> LocalCoordinates:
        """Project a pose onto the curve.

        With ``near_s`` (the arc length found at the previous call) the search is local:
        a guess from the tangent at ``near_s`` followed by a hill-climb over a few
        segments, O(log N) for N vertices and independent of the curve's length, so the
        foot point cannot jump to another branch of the curve (the crossing of a
        figure-8, a hairpin). Without it, every segment is examined.
        """
        px, py, theta = float(pose.x), float(pose.y), float(pose.theta)
        if near_s is None:
            rel = np.array([px, py]) - self.seg_start
            u = np.clip(np.einsum("ij,ij->i", rel, self.seg_dir), 0.0, self.seg_len)
            err = rel - u[:, None] * self.seg_dir
            seg = int(np.argmin(np.einsum("ij,ij->i", err, err)))
            s, lateral, heading_error = _kernels.polyline_foot(
                self._vertex_table,
                self._segment_table,
                self.closed,
                self.length,
                seg,
                float(u[seg]),
                px,
                py,
                theta,
            )
        else:
            s, lateral, heading_error, seg = _kernels.polyline_project(
                self._vertex_table,
                self._segment_table,
                self.closed,
                self.length,
                px,
                py,
                theta,
                float(near_s),
                _LOCAL_HALF_WINDOW,
                _MAX_WINDOW_SHIFTS,
            )
        return LocalCoordinates(s=s, lateral=lateral, heading_error=heading_error, segment=seg)

    def offset(self, distance: float) -> Polyline:
        """The parallel curve ``distance`` metres to the left (negative: to the right).

        Curvature transforms exactly: kappa / (1 - kappa * distance).
        """
        denom = 1.0 - self.curvature * distance
        if np.any(denom <= 0.0):
            worst = float(np.max(np.abs(self.curvature)))
            raise ValueError(
                f"offset {distance} m exceeds the radius of curvature (min {1 / worst:.3f} m)"
            )
        normal = np.stack([-np.sin(self.heading), np.cos(self.heading)], axis=1)
        return Polyline(
            self.xy + distance * normal,
            closed=self.closed,
            heading=self.heading.copy(),
            curvature=self.curvature / denom,
        )


def piece_end(
    x: float, y: float, h: float, length: float, kappa: float
) -> tuple[float, float, float]:
    """The pose ``(x, y, heading)`` after a straight (``|kappa| < 1e-12``) or a circular
    arc of ``length`` metres and curvature ``kappa`` from ``(x, y, h)``, exactly.
    """
    if abs(kappa) < 1e-12:
        return x + length * math.cos(h), y + length * math.sin(h), h
    h1 = h + kappa * length
    x += (math.sin(h1) - math.sin(h)) / kappa
    y -= (math.cos(h1) - math.cos(h)) / kappa
    return x, y, h1


def integrate_segments(
    pieces: list[tuple[float, float]],
    *,
    start: Pose,
    spacing: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample a curve made of straights and circular arcs, exactly.

    Args:
        pieces: (length in metres, curvature in 1/m) of each piece in order.
        start: pose at arc length 0.
        spacing: target distance between samples, metres.

    Returns:
        Vertices (N, 2), headings (N,) and curvatures (N,), the end point excluded.
    """
    xs, ys, hs, ks = [], [], [], []
    x, y, h = start.x, start.y, start.theta
    for length, kappa in pieces:
        n = max(1, int(math.ceil(length / spacing)))
        u = np.arange(n) * (length / n)
        if abs(kappa) < 1e-12:
            px, py, ph = x + u * math.cos(h), y + u * math.sin(h), np.full(n, h)
        else:
            ph = h + kappa * u
            px = x + (np.sin(ph) - math.sin(h)) / kappa
            py = y - (np.cos(ph) - math.cos(h)) / kappa
        xs.append(px)
        ys.append(py)
        hs.append(ph)
        ks.append(np.full(n, kappa))
        x, y, h = piece_end(x, y, h, length, kappa)
    xy = np.stack([np.concatenate(xs), np.concatenate(ys)], axis=1)
    heading = np.angle(np.exp(1j * np.concatenate(hs)))
    return xy, heading, np.concatenate(ks)
