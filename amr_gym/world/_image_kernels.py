"""The geometry of the camera image's polygons in one compiled call per image.

:meth:`amr_gym.world.camera.TrackCamera.image` (and the floor's gap overlay) draws each
painted polygon near the robot by :func:`~amr_gym.world.polygons.clip_half_plane` (the
camera's near plane), :func:`~amr_gym.world.polygons.apply_homography`, a scale, and
:func:`~amr_gym.world.polygons.fill_polygon` (a guard-band clip, rounding to 1/256 px,
then OpenCV's anti-aliased fill). :func:`polygon_points` does everything but the fill for
all of an image's polygons at once, with the same floating-point operations in the same
order (numpy's fused multiply-adds in the matrix products, as
:mod:`amr_gym.world._raster_kernels` has them, and the raster path's own projection,
:func:`amr_gym.world._raster_camera.project`; no fast-math), and keeps each clipped
polygon's vertices in :func:`clip_half_plane`'s own order, not merely the same cycle: the
anti-aliased fill blends its outline edge by edge, so where the outline starts changes
pixels. :func:`amr_gym.world.polygons.fill_polygons` then calls ``cv2.fillPoly`` on each,
as :func:`fill_polygon` does; ``tests/test_image_kernels.py`` checks the points and the
images against the numpy path, bit for bit.

This module imports no gymnasium.
"""

from __future__ import annotations

import numpy as np

from amr_gym.world._kernels import njit
from amr_gym.world._raster_camera import project
from amr_gym.world._raster_kernels import fma


@njit
def clip_ordered(poly, a, b, c):
    """:func:`amr_gym.world.polygons.clip_half_plane`: the same vertices in the same
    order (the first crossing's point first), the same operations.
    """
    n = poly.shape[0]
    d = np.empty(n)
    inside = np.empty(n, np.bool_)
    count = 0
    for i in range(n):
        d[i] = fma(poly[i, 0], a, poly[i, 1] * b) + c
        inside[i] = d[i] >= 0.0
        if inside[i]:
            count += 1
    if count == n:
        return poly
    if count == 0:
        return poly[:0]
    crossings = np.empty(n, np.int64)
    nc = 0
    for i in range(n - 1):
        if inside[i] != inside[i + 1]:
            crossings[nc] = i
            nc += 1
    if inside[n - 1] != inside[0]:
        crossings[nc] = n - 1
        nc += 1
    out = np.empty((nc + n, 2))
    k = 0
    for j in range(nc):
        i = crossings[j]
        q = (i + 1) % n
        t = d[i] / (d[i] - d[q])
        out[k, 0] = poly[i, 0] + t * (poly[q, 0] - poly[i, 0])
        out[k, 1] = poly[i, 1] + t * (poly[q, 1] - poly[i, 1])
        k += 1
        if not inside[i]:  # entering: the inside run up to the next crossing
            stop = crossings[(j + 1) % nc]
            if stop >= i + 1:
                for r in range(i + 1, stop + 1):
                    out[k, 0], out[k, 1] = poly[r, 0], poly[r, 1]
                    k += 1
            else:
                for r in range(i + 1, n):
                    out[k, 0], out[k, 1] = poly[r, 0], poly[r, 1]
                    k += 1
                for r in range(stop + 1):
                    out[k, 0], out[k, 1] = poly[r, 0], poly[r, 1]
                    k += 1
    return out[:k]


@njit
def _image_points(poly, hom, sx, sy, w, h):
    """One polygon after the near-plane clip: ``apply_homography(hom, poly) * scale``,
    then :func:`fill_polygon`'s guard band and rounding; int32 ``(k, 2)`` (``k = 0``:
    nothing to draw).
    """
    uv = project(hom, poly, poly.shape[0])
    inside = True
    for k in range(uv.shape[0]):
        u, v = uv[k, 0] * sx, uv[k, 1] * sy
        uv[k, 0], uv[k, 1] = u, v
        if not (u + w >= 0.0 and -u + 2.0 * w >= 0.0 and v + h >= 0.0 and -v + 2.0 * h >= 0.0):
            inside = False
    if not inside:
        planes = ((1.0, 0.0, w), (-1.0, 0.0, 2.0 * w), (0.0, 1.0, h), (0.0, -1.0, 2.0 * h))
        for a, b, c in planes:
            uv = clip_ordered(uv, a, b, c)
            if uv.shape[0] < 3:
                return np.empty((0, 2), np.int32)
    pts = np.empty((uv.shape[0], 2), np.int32)
    for k in range(uv.shape[0]):
        pts[k, 0] = np.int32(np.rint((uv[k, 0] - 0.5) * 256.0))
        pts[k, 1] = np.int32(np.rint((uv[k, 1] - 0.5) * 256.0))
    return pts


@njit
def polygon_points(flat, offsets, fa, fb, fc, hom, sx, sy, w, h):
    """The fill points of every polygon ``flat[offsets[i]:offsets[i + 1]]`` (world
    floor points): clipped to the half-plane ``fa x + fb y + fc >= 0``, through ``hom``,
    scaled by ``(sx, sy)``, in the guard band of a ``w`` x ``h`` image and rounded to
    1/256 px. Returns ``(points int32 (K, 2), starts (P + 1,))``: polygon ``p``'s points
    are ``points[starts[p]:starts[p + 1]]``, those with fewer than 3 left out.
    """
    n = offsets.shape[0] - 1
    pieces = []
    starts = np.zeros(n + 1, np.int64)
    kept = 0
    for i in range(n):
        poly = clip_ordered(flat[offsets[i] : offsets[i + 1]], fa, fb, fc)
        if poly.shape[0] >= 3:
            pts = _image_points(poly, hom, sx, sy, w, h)
            if pts.shape[0] >= 3:
                pieces.append(pts)
                starts[kept + 1] = starts[kept] + pts.shape[0]
                kept += 1
    points = np.empty((starts[kept], 2), np.int32)
    for p in range(kept):
        points[starts[p] : starts[p + 1]] = pieces[p]
    return points, starts[: kept + 1]
