"""Planar curves with arc-length parametrisation, and projection onto them.

This module imports no gymnasium: controllers, identification and tests use it directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Segments examined on each side of the predicted one by a local projection.
_LOCAL_HALF_WINDOW = 3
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
        for array in (self.xy, self.seg_start, self.seg_vec, self.seg_len, self.seg_dir,
                      self.s, self.heading, self.curvature):
            array.setflags(write=False)

    @property
    def n_segments(self) -> int:
        """Number of segments (N for a closed curve, N - 1 for an open one)."""
        return len(self.seg_len)

    def _estimate_heading(self) -> np.ndarray:
        if self.closed:
            prev_dir = np.roll(self.seg_dir, 1, axis=0)
            mean = prev_dir + self.seg_dir
        else:
            mean = np.vstack([self.seg_dir[:1], self.seg_dir[:-1] + self.seg_dir[1:],
                              self.seg_dir[-1:]])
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
        i = int(np.searchsorted(self.s, s, side="right")) - 1
        return min(max(i, 0), self.n_segments - 1)

    def sample(self, s: float) -> tuple[float, float, float, float]:
        """Point, heading and curvature at arc length ``s``: (x, y, heading, curvature)."""
        s = self.wrap_s(s)
        i = self._segment_at(s)
        t = (s - self.s[i]) / self.seg_len[i]
        x, y = self.seg_start[i] + t * self.seg_vec[i]
        j = (i + 1) % len(self.xy)
        dh = wrap_angle(self.heading[j] - self.heading[i])
        heading = wrap_angle(self.heading[i] + t * dh)
        curvature = (1.0 - t) * self.curvature[i] + t * self.curvature[j]
        return float(x), float(y), float(heading), float(curvature)

    def pose_at(self, s: float, lateral: float = 0.0, heading_error: float = 0.0) -> Pose:
        """The pose at arc length ``s``, ``lateral`` metres to the left, turned by
        ``heading_error``: the inverse of :meth:`local_coordinates`.
        """
        x, y, heading, _ = self.sample(s)
        return Pose(x - lateral * math.sin(heading), y + lateral * math.cos(heading),
                    wrap_angle(heading + heading_error))

    def curvature_at(self, s: float) -> float:
        """Signed curvature at arc length ``s``, 1/m."""
        return self.sample(s)[3]

    def _project_on(self, idx: np.ndarray, px: float, py: float):
        rel_x = px - self.seg_start[idx, 0]
        rel_y = py - self.seg_start[idx, 1]
        t = (rel_x * self.seg_dir[idx, 0] + rel_y * self.seg_dir[idx, 1]) / self.seg_len[idx]
        t = np.clip(t, 0.0, 1.0)
        fx = self.seg_start[idx, 0] + t * self.seg_vec[idx, 0]
        fy = self.seg_start[idx, 1] + t * self.seg_vec[idx, 1]
        d2 = (px - fx) ** 2 + (py - fy) ** 2
        return t, d2

    def _window(self, centre: int) -> np.ndarray:
        idx = np.arange(centre - _LOCAL_HALF_WINDOW, centre + _LOCAL_HALF_WINDOW + 1)
        if self.closed:
            return idx % self.n_segments
        return np.unique(np.clip(idx, 0, self.n_segments - 1))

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
            idx = np.arange(self.n_segments)
            t, d2 = self._project_on(idx, px, py)
            k = int(np.argmin(d2))
            seg, tk = int(idx[k]), float(t[k])
        else:
            x0, y0, h0, _ = self.sample(near_s)
            guess = near_s + (px - x0) * math.cos(h0) + (py - y0) * math.sin(h0)
            centre = self._segment_at(self.wrap_s(guess))
            for _ in range(_MAX_WINDOW_SHIFTS):
                idx = self._window(centre)
                t, d2 = self._project_on(idx, px, py)
                k = int(np.argmin(d2))
                seg, tk = int(idx[k]), float(t[k])
                at_edge = k in (0, len(idx) - 1) and seg != centre
                if not at_edge:
                    break
                centre = seg
        s = self.s[seg] + tk * self.seg_len[seg]
        fx, fy = self.seg_start[seg] + tk * self.seg_vec[seg]
        x, y, heading, _ = self.sample(s)
        lateral = -(px - fx) * math.sin(heading) + (py - fy) * math.cos(heading)
        return LocalCoordinates(
            s=self.wrap_s(s),
            lateral=float(lateral),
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
        return Polyline(self.xy + distance * normal, closed=self.closed,
                        heading=self.heading.copy(), curvature=self.curvature / denom)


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
