"""Planar curves with arc-length parametrisation, and projection onto them.

This module imports no gymnasium: controllers, identification and tests use it directly.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

#: Segments examined on each side of the predicted one by a local projection.
_LOCAL_HALF_WINDOW = 2
#: Upper bound on window shifts of one local projection (hill-climbing steps).
_MAX_WINDOW_SHIFTS = 64


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose:
    """A planar pose: position in metres and heading in radians (CCW from +x)."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True)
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
        # Plain-float copies for the per-step scalar paths (sample, local search): on a
        # handful of segments, Python floats are several times faster than numpy calls.
        self._s_list = self.s.tolist()
        self._segs = list(
            zip(
                self.seg_start[:, 0].tolist(),
                self.seg_start[:, 1].tolist(),
                self.seg_dir[:, 0].tolist(),
                self.seg_dir[:, 1].tolist(),
                self.seg_len.tolist(),
                strict=True,
            )
        )
        self._heading_list = self.heading.tolist()
        self._curvature_list = self.curvature.tolist()
        self._n_seg, self._n_vert = len(self._segs), len(self._s_list)

    @property
    def n_segments(self) -> int:
        """Number of segments (N for a closed curve, N - 1 for an open one)."""
        return self._n_seg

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

    def _segment_at(self, s: float) -> int:
        i = bisect.bisect_right(self._s_list, s) - 1
        last = self._n_seg - 1
        return 0 if i < 0 else (last if i > last else i)

    def sample(self, s: float) -> tuple[float, float, float, float]:
        """Point, heading and curvature at arc length ``s``: (x, y, heading, curvature)."""
        s = self.wrap_s(s)
        i = self._segment_at(s)
        x0, y0, dx, dy, length = self._segs[i]
        u = s - self._s_list[i]
        t = u / length
        j = i + 1 if i + 1 < self._n_vert else 0
        h0 = self._heading_list[i]
        heading = wrap_angle(h0 + t * wrap_angle(self._heading_list[j] - h0))
        curvature = (1.0 - t) * self._curvature_list[i] + t * self._curvature_list[j]
        return x0 + u * dx, y0 + u * dy, heading, curvature

    def pose_at(self, s: float, lateral: float = 0.0, heading_error: float = 0.0) -> Pose:
        """The pose at arc length ``s``, ``lateral`` metres to the left, turned by
        ``heading_error``: the inverse of :meth:`local_coordinates`.
        """
        x, y, heading, _ = self.sample(s)
        return Pose(
            x - lateral * math.sin(heading),
            y + lateral * math.cos(heading),
            wrap_angle(heading + heading_error),
        )

    def curvature_at(self, s: float) -> float:
        """Signed curvature at arc length ``s``, 1/m."""
        return self.sample(s)[3]

    def _foot(self, i: int, px: float, py: float) -> tuple[float, float]:
        """Squared distance from (px, py) to segment ``i`` and the foot's arc length along
        it (metres from the segment's start).
        """
        x0, y0, dx, dy, length = self._segs[i]
        u = (px - x0) * dx + (py - y0) * dy
        u = 0.0 if u < 0.0 else (length if u > length else u)
        ex, ey = px - x0 - u * dx, py - y0 - u * dy
        return ex * ex + ey * ey, u

    def _local_search(self, px: float, py: float, near_s: float) -> tuple[int, float]:
        """Nearest segment to (px, py) around the tangent's guess from ``near_s``: the
        best of a window of segments, the window moved while its best is at an edge.
        """
        x0, y0, h0, _ = self.sample(near_s)
        guess = near_s + (px - x0) * math.cos(h0) + (py - y0) * math.sin(h0)
        centre = self._segment_at(self.wrap_s(guess))
        n, closed = self._n_seg, self.closed
        for _ in range(_MAX_WINDOW_SHIFTS):
            best = (math.inf, 0.0, centre)
            lo_edge = hi_edge = None
            for k in range(-_LOCAL_HALF_WINDOW, _LOCAL_HALF_WINDOW + 1):
                i = centre + k
                if closed:
                    i %= n
                elif not 0 <= i < n:
                    continue
                if lo_edge is None:
                    lo_edge = i
                hi_edge = i
                d2, u = self._foot(i, px, py)
                if d2 < best[0]:
                    best = (d2, u, i)
            seg = best[2]
            if seg == centre or seg not in (lo_edge, hi_edge):
                return seg, best[1]
            centre = seg
        return seg, best[1]

    def local_coordinates(self, pose: Pose, near_s: float | None = None) -> LocalCoordinates:
        """Project a pose onto the curve.

        With ``near_s`` (the arc length found at the previous call) the search is local:
        a guess from the tangent at ``near_s`` followed by a hill-climb over a few
        segments, O(log N) for N vertices and independent of the curve's length, so the
        foot point cannot jump to another branch of the curve (the crossing of a
        figure-8, a hairpin). Without it, every segment is examined.
        """
        px, py = pose.x, pose.y
        if near_s is None:
            rel = np.array([px, py]) - self.seg_start
            u = np.clip(np.einsum("ij,ij->i", rel, self.seg_dir), 0.0, self.seg_len)
            err = rel - u[:, None] * self.seg_dir
            seg = int(np.argmin(np.einsum("ij,ij->i", err, err)))
            along = float(u[seg])
        else:
            seg, along = self._local_search(px, py, near_s)
        s = self._s_list[seg] + along
        x0, y0, dx, dy, length = self._segs[seg]
        fx, fy = x0 + along * dx, y0 + along * dy
        h0 = self._heading_list[seg]
        h1 = self._heading_list[seg + 1 if seg + 1 < self._n_vert else 0]
        heading = wrap_angle(h0 + along / length * wrap_angle(h1 - h0))  # as in sample()
        lateral = -(px - fx) * math.sin(heading) + (py - fy) * math.cos(heading)
        return LocalCoordinates(
            s=self.wrap_s(s),
            lateral=lateral,
            heading_error=wrap_angle(pose.theta - heading),
            segment=seg,
        )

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
        if abs(kappa) < 1e-12:
            x, y = x + length * math.cos(h), y + length * math.sin(h)
        else:
            h1 = h + kappa * length
            x += (math.sin(h1) - math.sin(h)) / kappa
            y -= (math.cos(h1) - math.cos(h)) / kappa
            h = h1
    xy = np.stack([np.concatenate(xs), np.concatenate(ys)], axis=1)
    heading = np.angle(np.exp(1j * np.concatenate(hs)))
    return xy, heading, np.concatenate(ks)
