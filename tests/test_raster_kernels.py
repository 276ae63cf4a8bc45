"""The compiled twins of OpenCV's fill, outline and 2x INTER_AREA
(:mod:`amr_gym.world._raster_kernels`) against cv2 itself: identical arrays on thousands
of random polygons of the shapes the raster camera draws."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from amr_gym.world import _raster_kernels as rk
from amr_gym.world.painted import FLOOR_GRAY, PAINT_GRAY
from amr_gym.world.polygons import clip_half_plane, fill_polygon


def _polygon(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A thin quad, a curved strip, a small random polygon or one with far-off vertices."""
    kind = rng.integers(0, 4)
    if kind == 0:
        c = rng.uniform(-0.2, 1.2, 2) * (w, h)
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        length, width = rng.uniform(1, 3 * max(h, w)), rng.uniform(0.2, 30)
        n = np.array([-d[1], d[0]])
        return np.array([c, c + length * d, c + length * d + width * n, c + width * n])
    if kind == 1:
        m = int(rng.integers(2, 40))
        s = np.linspace(0, 1, m)
        angle = rng.uniform(0, 6.3) + rng.uniform(-3, 3) * s
        step = rng.uniform(10, 4 * max(h, w)) / m
        xs = rng.uniform(-0.5, 1.5) * w + np.cumsum(np.cos(angle)) * step
        ys = rng.uniform(-0.5, 1.5) * h + np.cumsum(np.sin(angle)) * step
        half = rng.uniform(0.5, 40) * (1 + rng.uniform(-0.9, 3) * s)
        left = np.c_[xs - half * np.sin(angle), ys + half * np.cos(angle)]
        right = np.c_[xs + half * np.sin(angle), ys - half * np.cos(angle)]
        return np.concatenate([left, right[::-1]])
    if kind == 2:
        return rng.uniform(-0.3, 1.3, (int(rng.integers(3, 9)), 2)) * (w, h)
    return rng.normal(0, 3, (int(rng.integers(3, 7)), 2)) * (w, h) + (w / 2, h / 2)


def test_fill_outline_and_downscale_are_opencvs() -> None:
    rng = np.random.default_rng(2026)
    drawn = 0
    for _ in range(3000):
        h, w = 2 * int(rng.integers(2, 250)), 2 * int(rng.integers(2, 330))
        uv = _polygon(rng, h, w)
        if rng.random() < 0.3:  # vertices on whole, half and 1/256 pixels (rounding ties)
            scale = rng.choice([1.0, 2.0, 256.0])
            uv = np.round(uv * scale) / scale
        expected = np.full((h, w), FLOOR_GRAY, np.uint8)
        fill_polygon(expected, uv, PAINT_GRAY, erase_outline=True, background=FLOOR_GRAY)
        small = cv2.resize(expected, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        canvas, mine = rk.render(np.ascontiguousarray(uv), h, w, PAINT_GRAY, FLOOR_GRAY)
        np.testing.assert_array_equal(canvas, expected)
        np.testing.assert_array_equal(mine, small)
        drawn += bool((expected == PAINT_GRAY).any())
    assert drawn > 2000  # most polygons reach the canvas


def test_touched_columns_bound_every_changed_pixel() -> None:
    """The kernels' row bookkeeping (what the camera reads and resets) covers the paint."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        h, w = 2 * int(rng.integers(2, 120)), 2 * int(rng.integers(2, 160))
        uv = _polygon(rng, h, w)
        canvas = np.full((h, w), FLOOR_GRAY, np.uint8)
        rmin, rmax = np.full(h, w, np.int64), np.full(h, -1, np.int64)
        pts, n = rk.round_points(np.ascontiguousarray(uv), len(uv), h, w)
        rk.draw_paint(canvas, h, w, rmin, rmax, pts, n, PAINT_GRAY, FLOOR_GRAY)
        for r, c in np.argwhere(canvas != FLOOR_GRAY):
            assert rmin[r] <= c <= rmax[r]


@pytest.mark.parametrize("seed", range(3))
def test_clip_is_numpys(seed: int) -> None:
    """Half-plane clip: numpy's vertices, bit for bit (the cycle may start elsewhere)."""
    rng = np.random.default_rng(seed)
    for _ in range(500):
        poly = rng.normal(size=(int(rng.integers(3, 30)), 2))
        a, b, c = rng.normal(size=3)
        expected = clip_half_plane(poly, a, b, c)
        out, m = rk.clip_plane(np.ascontiguousarray(poly), len(poly), a, b, c)
        mine = out[:m]
        assert m == len(expected)
        if m:
            start = int(np.flatnonzero((mine == expected[0]).all(axis=1))[0])
            np.testing.assert_array_equal(np.roll(mine, -start, axis=0), expected)
