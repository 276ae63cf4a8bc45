"""The paint on the floor, indexed for the camera: the followed line's edges resampled at
a fixed spacing (:class:`SampledLine`), and a grid over every painted marking
(:class:`MarkingIndex`), so that the work of a frame does not depend on how many points
the track has.

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import numpy as np

#: Spacing of the resampled edges of the followed line, metres. Fixed, so that the work per
#: frame does not depend on how densely the track itself is sampled.
LINE_SAMPLE_SPACING_M = 0.05
#: On an open road the followed line is taken as continuing straight this far past its
#: ends, metres, so that a robot can reach the end (the lap) with the line in view.
OPEN_END_EXTENSION_M = 2.0
#: Grid cell of the spatial index of the painted markings, metres.
GRID_CELL_M = 1.0
#: Gray levels of the floor and of the paint in the camera image, and the threshold
#: between them (the camera's segmentation).
FLOOR_GRAY, PAINT_GRAY, THRESHOLD_GRAY = 40, 220, 128


def sample_line(line, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 2) and headings (K,) of a Polyline at the arc lengths ``s`` (vectorised
    :meth:`Polyline.sample`).
    """
    i = np.clip(np.searchsorted(line.s, s, side="right") - 1, 0, line.n_segments - 1)
    t = (s - line.s[i]) / line.seg_len[i]
    xy = line.seg_start[i] + t[:, None] * line.seg_vec[i]
    j = (i + 1) % len(line.xy)
    dh = np.angle(np.exp(1j * (line.heading[j] - line.heading[i])))
    return xy, line.heading[i] + t * dh


class SampledLine:
    """The followed line's two edges resampled every :data:`LINE_SAMPLE_SPACING_M`, indexed
    by arc length, so that a frame takes a window of them in O(1). On an open road the
    line is extended straight for :data:`OPEN_END_EXTENSION_M` past both ends.

    Args:
        line: the reference line (:class:`~amr_gym.world.geometry.Polyline`).
        line_width: width of the paint, metres.

    Attributes:
        closed: whether the line is a loop.
        s0, ds, n: arc length of the first sample, spacing, number of samples.
        left, right: the edges' points (n, 2).
        frames: per sample ``[x, y, cos(heading), sin(heading)]``, (n, 4).
    """

    def __init__(self, line, line_width: float) -> None:
        self.closed = line.closed
        n = max(int(math.ceil(line.length / LINE_SAMPLE_SPACING_M)), 2)
        self.ds = line.length / n
        if self.closed:
            self.s0 = 0.0
            s = np.arange(n) * self.ds
        else:  # an open road's line is extended straight past both ends (see measure)
            extra = int(math.ceil(OPEN_END_EXTENSION_M / self.ds))
            self.s0 = -extra * self.ds
            s = self.s0 + np.arange(n + 1 + 2 * extra) * self.ds
        xy, heading = sample_line(line, np.clip(s, 0.0, line.length))
        beyond = s - np.clip(s, 0.0, line.length)
        xy = xy + beyond[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
        normal = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
        half = 0.5 * line_width
        self.left = xy + half * normal
        self.right = xy - half * normal
        self.n = len(s)
        self.frames = np.column_stack([xy, np.cos(heading), np.sin(heading)])

    def polygon(self, s: float, half_window: float, ahead: float | None = None) -> np.ndarray:
        """The followed line from ``s - half_window`` to ``s + half_window`` (or to
        ``s + ahead``) as one polygon in world coordinates (left edge forward, right edge
        back).
        """
        ahead = half_window if ahead is None else ahead
        i0 = int(math.floor((s - half_window - self.s0) / self.ds))
        i1 = int(math.ceil((s + ahead - self.s0) / self.ds))
        if self.closed:
            i1 = min(i1, i0 + self.n - 1)
            if i0 < 0 or i1 >= self.n:  # across the start of the loop
                idx = np.arange(i0, i1 + 1) % self.n
                return np.concatenate([self.left[idx], self.right[idx[::-1]]])
        else:
            i0, i1 = max(i0, 0), min(i1, self.n - 1)
        return np.concatenate([self.left[i0 : i1 + 1], self.right[i0 : i1 + 1][::-1]])


class MarkingIndex:
    """Every painted marking (:class:`~amr_gym.world.track.Marking`) of a track, in a
    uniform grid of :data:`GRID_CELL_M`.
    """

    def __init__(self, markings) -> None:
        self._markings = [m.polygon for m in markings]
        self._grid: dict[tuple[int, int], list[int]] = {}
        for k, poly in enumerate(self._markings):
            lo = np.floor(poly.min(axis=0) / GRID_CELL_M).astype(int)
            hi = np.floor(poly.max(axis=0) / GRID_CELL_M).astype(int)
            for gx in range(lo[0], hi[0] + 1):
                for gy in range(lo[1], hi[1] + 1):
                    self._grid.setdefault((gx, gy), []).append(k)

    def near(self, footprint: np.ndarray) -> list[np.ndarray]:
        """The painted polygons whose grid cells meet the bounding box of ``footprint``
        (a world polygon (K, 2)).
        """
        fp = footprint
        lo = np.floor(fp.min(axis=0) / GRID_CELL_M).astype(int)
        hi = np.floor(fp.max(axis=0) / GRID_CELL_M).astype(int)
        ids: set[int] = set()
        for gx in range(lo[0], hi[0] + 1):
            for gy in range(lo[1], hi[1] + 1):
                ids.update(self._grid.get((gx, gy), ()))
        return [self._markings[k] for k in sorted(ids)]
