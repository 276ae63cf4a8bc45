"""Polygons on the floor and in the image: half-plane clipping, area moments,
homographies, OpenCV fills and binary-image moments. The camera (:mod:`amr_gym.world.camera`)
and the disturbances draw with these.

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def clip_half_plane(poly: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of polygon ``poly`` (M, 2) where ``a x + b y + c >= 0``.

    A concave polygon may come out with zero-width bridges along the clip line; they carry
    no area and leave the moments exact.
    """
    d = poly @ np.array([a, b]) + c
    inside = d >= 0.0
    n_inside = int(np.count_nonzero(inside))
    if n_inside == len(poly):
        return poly
    if n_inside == 0:
        return poly[:0]
    change = inside[:-1] != inside[1:]
    crossings = np.flatnonzero(change).tolist()
    if inside[-1] != inside[0]:
        crossings.append(len(poly) - 1)
    pieces = []
    n = len(poly)
    for j, i in enumerate(crossings):
        k = (i + 1) % n
        t = d[i] / (d[i] - d[k])
        pieces.append((poly[i] + t * (poly[k] - poly[i]))[None])
        if not inside[i]:  # entering: the inside run up to the next crossing
            stop = crossings[(j + 1) % len(crossings)]
            if stop >= i + 1:
                pieces.append(poly[i + 1 : stop + 1])
            else:
                pieces += [poly[i + 1 :], poly[: stop + 1]]
    return np.concatenate(pieces)


def polygon_moments(poly: np.ndarray) -> tuple[float, float, float]:
    """Area and centroid (area, cx, cy) of a simple polygon (M, 2), either orientation."""
    if len(poly) < 3:
        return 0.0, math.nan, math.nan
    x, y = poly[:, 0], poly[:, 1]
    x0, x1, y0, y1 = x[:-1], x[1:], y[:-1], y[1:]
    cross = x0 * y1 - x1 * y0
    close = float(x[-1] * y[0] - x[0] * y[-1])
    a2 = float(cross.sum()) + close
    if a2 == 0.0:
        return 0.0, math.nan, math.nan
    cx = (float((x0 + x1) @ cross) + float(x[-1] + x[0]) * close) / (3.0 * a2)
    cy = (float((y0 + y1) @ cross) + float(y[-1] + y[0]) * close) / (3.0 * a2)
    return abs(0.5 * a2), cx, cy


def apply_homography(hom: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Points (K, 2) through the homography ``hom``: (K, 2)."""
    p = xy @ hom[:, :2].T + hom[:, 2]
    return p[:, :2] / p[:, 2:]


def plane_to_world(
    plane: tuple[float, float, float], ct: float, st: float, x: float, y: float
) -> tuple[float, float, float]:
    """A robot-frame half-plane ``a X + b Y + c >= 0`` in world coordinates, for a robot
    at ``(x, y)`` with heading cosine ``ct`` and sine ``st``.
    """
    a, b, c = plane
    aw, bw = a * ct - b * st, a * st + b * ct
    return aw, bw, c - aw * x - bw * y


def inner_half_planes(quad: np.ndarray) -> list[tuple[float, float, float]]:
    """The half-planes ``a x + b y + c >= 0`` whose intersection is the convex ``quad``."""
    centre = quad.mean(axis=0)
    planes = []
    for p, q in zip(quad, np.roll(quad, -1, axis=0), strict=True):
        a, b = float(q[1] - p[1]), float(p[0] - q[0])
        c = -(a * p[0] + b * p[1])
        if a * centre[0] + b * centre[1] + c < 0.0:
            a, b, c = -a, -b, -c
        planes.append((a, b, c))
    return planes


def fill_polygon(
    image: np.ndarray,
    uv: np.ndarray,
    value: int,
    antialias: bool = False,
    erase_outline: bool = False,
    background: int = 0,
) -> None:
    """Fill a polygon given in continuous (corner-convention) coordinates: OpenCV's
    integer coordinates are pixel centres, hence the -0.5 (sub-pixel positions count only
    for the anti-aliased fill).
    The polygon is first clipped to a guard band around the image (exact: no pixel
    changes). ``erase_outline`` redraws the outline in ``background``.
    """
    h, w = image.shape[:2]
    u, v = uv[:, 0], uv[:, 1]
    # Inside the band already (the clips' own tests, which would return uv unchanged)?
    inside = (u + w >= 0.0) & (-u + 2.0 * w >= 0.0) & (v + h >= 0.0) & (-v + 2.0 * h >= 0.0)
    if not inside.all():
        planes = ((1.0, 0.0, w), (-1.0, 0.0, 2.0 * w), (0.0, 1.0, h), (0.0, -1.0, 2.0 * h))
        for a, b, c in planes:
            uv = clip_half_plane(uv, a, b, c)  # a guard band: far-off vertices fit in int32
            if len(uv) < 3:
                return
    elif len(uv) < 3:
        return
    pts = np.round((uv - 0.5) * 256.0).astype(np.int32)
    cv2.fillPoly(image, [pts], int(value), cv2.LINE_AA if antialias else cv2.LINE_8, 8)
    if erase_outline:
        # OpenCV's fill takes every pixel its outline touches, i.e. it grows the polygon by
        # up to a pixel, unevenly; erasing the outline leaves the pixels whose centres are
        # inside (up to the outline's own half pixel, the same on every edge).
        cv2.polylines(image, [pts], True, int(background), 1, cv2.LINE_8, 8)


def fill_polygons(
    image: np.ndarray,
    polygons: list[np.ndarray],
    plane: tuple[float, float, float],
    hom: np.ndarray,
    scale: tuple[float, float],
    value: int,
) -> None:
    """Each world polygon clipped to the half-plane ``plane``, through ``hom`` and times
    ``scale``, filled anti-aliased in ``value``: the loop of
    ``clip_half_plane``, ``apply_homography(hom, poly) * scale`` and
    ``fill_polygon(..., antialias=True)`` over ``polygons``, its geometry in one compiled
    call (:mod:`amr_gym.world._image_kernels`, bit for bit), then OpenCV's fill per
    polygon in the same order.
    """
    if not polygons:
        return
    from amr_gym.world._image_kernels import polygon_points

    flat = np.ascontiguousarray(np.concatenate(polygons), dtype=np.float64)
    offsets = np.zeros(len(polygons) + 1, dtype=np.int64)
    np.cumsum([len(p) for p in polygons], out=offsets[1:])
    h, w = image.shape[:2]
    a, b, c = (float(x) for x in plane)
    points, starts = polygon_points(
        flat, offsets, a, b, c, np.ascontiguousarray(hom, dtype=np.float64),
        float(scale[0]), float(scale[1]), float(w), float(h),
    )  # fmt: skip
    value = int(value)
    for i in range(len(starts) - 1):
        cv2.fillPoly(image, [points[starts[i] : starts[i + 1]]], value, cv2.LINE_AA, 8)


def binary_moments(binary: np.ndarray) -> tuple[float, float, float]:
    """Area and centroid (area, u, v) of a 0/1 image, continuous pixel coordinates."""
    m = cv2.moments(binary, binaryImage=True)
    if m["m00"] <= 0.0:
        return 0.0, math.nan, math.nan
    return float(m["m00"]), m["m10"] / m["m00"] + 0.5, m["m01"] / m["m00"] + 0.5
