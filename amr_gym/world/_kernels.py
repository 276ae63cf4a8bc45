"""Compiled kernels of the world's per-step hot paths: the camera's fast centroid and the
local projection onto a polyline (the plant's physics kernel is
:mod:`amr_gym.plants._kernels`).

Each kernel is one ``numba.njit`` call doing the work of many small numpy or Python
calls, whose fixed cost (about a microsecond each, on arrays of a few dozen points) was
most of a step. The kernels take plain floats and the arrays their callers precompute once
per track or per camera; they keep nothing between calls. Their callers convert every
number to a Python float first, so that each kernel is compiled for one signature only.

- :func:`line_centroid` is the ``"fast"`` path of
  :meth:`amr_gym.world.camera.TrackCamera.measure` in one call: the frame's geometry
  (:meth:`TrackCamera.view`), the arc-length window (:meth:`TrackCamera.arc_window`), the
  followed line's polygon over that window (:meth:`TrackCamera.line_polygon`),
  Sutherland-Hodgman clipping to the footprint's four half-planes
  (:func:`amr_gym.world.camera.clip_half_plane`), the homography and the shoelace moments
  (:func:`amr_gym.world.camera.polygon_moments`). Those numpy steps stay (the raster path and the
  image clip with :func:`clip_half_plane` too) and are the kernel's reference in the
  tests: the same to 1e-9 px; the sums run in another order, so the last bits differ.
- :func:`polyline_sample`, :func:`polyline_project` and :func:`polyline_foot` are
  :meth:`Polyline.sample` and the two searches of :meth:`Polyline.local_coordinates`
  (:mod:`amr_gym.world.geometry`). They do the same floating-point operations in the same
  order as the plain Python they replaced (no fast-math: no reassociation, no fused
  multiply-adds), so their results are the same bit for bit; ``tests/test_kernels.py``
  spells that Python out and checks it.

Compilation: the first call of each kernel in a process compiles it (about 2 s for all of
them); ``cache=True`` keeps the machine code in ``__pycache__`` (or ``NUMBA_CACHE_DIR``),
from where a new process loads it in about 0.1 s. Importing this module compiles nothing.
Where numba finds no writable cache directory (a read-only install with no writable
``__pycache__``, user cache directory or ``NUMBA_CACHE_DIR``), :func:`njit` compiles without
caching instead of failing: every new process then compiles again.

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Columns of a polyline's vertex table (:attr:`Polyline._vertex_table`).
VERTEX_S, VERTEX_HEADING, VERTEX_CURVATURE = 0, 1, 2
#: Columns of a polyline's segment table: start point, unit direction, length.
SEGMENT_X, SEGMENT_Y, SEGMENT_DX, SEGMENT_DY, SEGMENT_LENGTH = 0, 1, 2, 3, 4

_TWO_PI = 2.0 * math.pi


def njit(func=None, **options):
    """``numba.njit(cache=True, **options)(func)``, or without ``cache`` where numba can
    cache nowhere; ``@njit`` or ``@njit(parallel=True)``.

    numba looks for a cache directory when the function is decorated: ``NUMBA_CACHE_DIR``,
    then ``__pycache__`` beside the module, then the user's cache directory, each tried by
    creating a file in it; if none works it raises ``RuntimeError("cannot cache function
    ...: no locator available ...")``. That is a read-only install, not a reason to fail:
    the kernel is then compiled in each process (about 2 s for all of them).
    """
    if func is None:
        return lambda f: njit(f, **options)
    try:
        return numba.njit(cache=True, **options)(func)
    except RuntimeError as exc:
        if "no locator available" not in str(exc):
            raise
        return numba.njit(**options)(func)


# ----------------------------------------------------------------------------------------
# scalar helpers, with Python's semantics
@njit
def _py_max(a: float, b: float) -> float:
    """``max(a, b)`` as Python's builtin does it (``a`` unless ``b > a``, NaN included)."""
    return b if b > a else a


@njit
def _py_min(a: float, b: float) -> float:
    """``min(a, b)`` as Python's builtin does it (``a`` unless ``b < a``, NaN included)."""
    return b if b < a else a


@njit
def _wrap_angle(angle: float) -> float:
    """:func:`amr_gym.world.geometry.wrap_angle` (numba's float ``%`` is Python's)."""
    return (angle + math.pi) % _TWO_PI - math.pi


# ----------------------------------------------------------------------------------------
# polylines
@njit
def _wrap_s(s: float, length: float, closed: bool) -> float:
    """:meth:`Polyline.wrap_s`."""
    if closed:
        return s % length
    return _py_min(_py_max(s, 0.0), length)


@njit
def _segment_at(vertices: np.ndarray, n_segments: int, s: float) -> int:
    """Index of the segment holding arc length ``s`` (``bisect_right`` over the vertices'
    arc lengths, clipped to the segments).
    """
    lo, hi = 0, vertices.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if s < vertices[mid, VERTEX_S]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    if i < 0:
        return 0
    return n_segments - 1 if i > n_segments - 1 else i


@njit
def polyline_sample(
    vertices: np.ndarray, segments: np.ndarray, closed: bool, length: float, s: float
) -> tuple[float, float, float, float]:
    """Point, heading and curvature at arc length ``s``: :meth:`Polyline.sample`.

    Args:
        vertices: (N, 3) arc length, heading and curvature of each vertex.
        segments: (N or N - 1, 5) start x, start y, unit direction x, y and length of
            each segment.
        closed: whether the curve is a loop.
        length: the curve's length, metres.
        s: the arc length, metres (wrapped onto the curve).
    """
    s = _wrap_s(s, length, closed)
    i = _segment_at(vertices, segments.shape[0], s)
    u = s - vertices[i, VERTEX_S]
    t = u / segments[i, SEGMENT_LENGTH]
    j = i + 1 if i + 1 < vertices.shape[0] else 0
    h0 = vertices[i, VERTEX_HEADING]
    heading = _wrap_angle(h0 + t * _wrap_angle(vertices[j, VERTEX_HEADING] - h0))
    curvature = (1.0 - t) * vertices[i, VERTEX_CURVATURE] + t * vertices[j, VERTEX_CURVATURE]
    x = segments[i, SEGMENT_X] + u * segments[i, SEGMENT_DX]
    y = segments[i, SEGMENT_Y] + u * segments[i, SEGMENT_DY]
    return x, y, heading, curvature


@njit
def _foot(segments: np.ndarray, i: int, px: float, py: float) -> tuple[float, float]:
    """Squared distance from ``(px, py)`` to segment ``i`` and the foot's arc length
    along it (metres from the segment's start).
    """
    x0, y0 = segments[i, SEGMENT_X], segments[i, SEGMENT_Y]
    dx, dy, length = segments[i, SEGMENT_DX], segments[i, SEGMENT_DY], segments[i, SEGMENT_LENGTH]
    u = (px - x0) * dx + (py - y0) * dy
    u = 0.0 if u < 0.0 else (length if u > length else u)
    ex, ey = px - x0 - u * dx, py - y0 - u * dy
    return ex * ex + ey * ey, u


@njit
def polyline_project(
    vertices: np.ndarray,
    segments: np.ndarray,
    closed: bool,
    length: float,
    px: float,
    py: float,
    theta: float,
    near_s: float,
    half_window: int,
    max_shifts: int,
) -> tuple[float, float, float, int]:
    """The local projection of :meth:`Polyline.local_coordinates` (``near_s`` given).

    The nearest segment to ``(px, py)`` around the tangent's guess from ``near_s``: the
    best of ``2 half_window + 1`` segments, the window moved (at most ``max_shifts``
    times) while its best is at an edge. Arguments as in :func:`polyline_sample`.

    Returns:
        ``(s, lateral, heading_error, segment)`` of the pose ``(px, py, theta)``.
    """
    x0, y0, h0, _ = polyline_sample(vertices, segments, closed, length, near_s)
    guess = near_s + (px - x0) * math.cos(h0) + (py - y0) * math.sin(h0)
    n = segments.shape[0]
    centre = _segment_at(vertices, n, _wrap_s(guess, length, closed))
    seg, along = centre, 0.0
    for _ in range(max_shifts):
        best_d2, along, seg = math.inf, 0.0, centre
        lo_edge = hi_edge = -1
        for k in range(-half_window, half_window + 1):
            i = centre + k
            if closed:
                i %= n
            elif not 0 <= i < n:
                continue
            if lo_edge < 0:
                lo_edge = i
            hi_edge = i
            d2, u = _foot(segments, i, px, py)
            if d2 < best_d2:
                best_d2, along, seg = d2, u, i
        if seg == centre or (seg != lo_edge and seg != hi_edge):
            break
        centre = seg
    s, lateral, heading_error = polyline_foot(
        vertices, segments, closed, length, seg, along, px, py, theta
    )
    return s, lateral, heading_error, seg


@njit
def polyline_foot(
    vertices: np.ndarray,
    segments: np.ndarray,
    closed: bool,
    length: float,
    seg: int,
    along: float,
    px: float,
    py: float,
    theta: float,
) -> tuple[float, float, float]:
    """Local coordinates ``(s, lateral, heading_error)`` of the pose ``(px, py, theta)``
    whose foot point is ``along`` metres into segment ``seg`` (the tangent's heading is
    interpolated as in :func:`polyline_sample`). Arguments as in :func:`polyline_sample`.
    """
    s = vertices[seg, VERTEX_S] + along
    fx = segments[seg, SEGMENT_X] + along * segments[seg, SEGMENT_DX]
    fy = segments[seg, SEGMENT_Y] + along * segments[seg, SEGMENT_DY]
    h0 = vertices[seg, VERTEX_HEADING]
    h1 = vertices[seg + 1 if seg + 1 < vertices.shape[0] else 0, VERTEX_HEADING]
    heading = _wrap_angle(h0 + along / segments[seg, SEGMENT_LENGTH] * _wrap_angle(h1 - h0))
    lateral = -(px - fx) * math.sin(heading) + (py - fy) * math.cos(heading)
    return _wrap_s(s, length, closed), lateral, _wrap_angle(theta - heading)


# ----------------------------------------------------------------------------------------
# the camera
@njit
def _clip(poly: np.ndarray, m: int, a: float, b: float, c: float) -> tuple[np.ndarray, int]:
    """Sutherland-Hodgman on the first ``m`` vertices of ``poly``: the part where
    ``a x + b y + c >= 0``, as :func:`amr_gym.world.camera.clip_half_plane` (the same vertices,
    the same intersection formula). Returns the new polygon's buffer and its length.
    """
    out = np.empty((2 * m, 2))
    k = 0
    prev = m - 1
    d_prev = poly[prev, 0] * a + poly[prev, 1] * b + c
    for i in range(m):
        d = poly[i, 0] * a + poly[i, 1] * b + c
        if (d_prev >= 0.0) != (d >= 0.0):  # the edge prev -> i crosses the line
            t = d_prev / (d_prev - d)
            out[k, 0] = poly[prev, 0] + t * (poly[i, 0] - poly[prev, 0])
            out[k, 1] = poly[prev, 1] + t * (poly[i, 1] - poly[prev, 1])
            k += 1
        if d >= 0.0:
            out[k, 0], out[k, 1] = poly[i, 0], poly[i, 1]
            k += 1
        prev, d_prev = i, d
    return out, k


@njit
def line_centroid(
    edges: np.ndarray,
    frames: np.ndarray,
    closed: bool,
    s0: float,
    ds: float,
    footprint: np.ndarray,
    planes: np.ndarray,
    homography: np.ndarray,
    max_curvature: float,
    margin: float,
    footprint_radius: float,
    x: float,
    y: float,
    theta: float,
    s: float,
) -> tuple[float, float, float]:
    """Area and centroid ``(area, u, v)`` in the image of the followed line, seen from
    the pose ``(x, y, theta)`` whose foot point is at arc length ``s``: the ``"fast"``
    path of :meth:`TrackCamera.measure` (``(0, nan, nan)`` when nothing is in view).

    Args:
        edges: (K, 4) the line's left edge (x, y) and right edge (x, y) at the camera's
            resampled arc lengths ``s0 + k ds``.
        frames: (K, 4) the line's point (x, y) and tangent (cos, sin) at the same
            arc lengths.
        closed: whether the line is a loop (indices wrap) or open (they are clipped).
        s0: arc length of the first sample, metres.
        ds: spacing of the samples, metres.
        footprint: (4, 2) the image corners on the floor, robot frame.
        planes: (4, 3) the footprint's inner half-planes ``a X + b Y + c >= 0``, robot
            frame, in the order of its edges (the bottom one is the near edge).
        homography: (3, 3) robot-frame floor ``(X, Y, 1)`` to ``(u w, v w, w)``.
        max_curvature: the line's largest |curvature|, 1/m.
        margin: the window's margin past the footprint's reach, metres.
        footprint_radius: the farthest footprint corner from the axle, metres.
        x: the robot's position, metres.
        y: the robot's position, metres.
        theta: the robot's heading, radians.
        s: arc length of the robot's foot point.
    """
    n = edges.shape[0]
    ct, st = math.cos(theta), math.sin(theta)
    # The frame (TrackCamera.view): corners, half-planes and homography in the world.
    corners = np.empty((4, 2))
    world_planes = np.empty((4, 3))
    for k in range(4):
        fx, fy = footprint[k, 0], footprint[k, 1]
        corners[k, 0] = x + ct * fx - st * fy
        corners[k, 1] = y + st * fx + ct * fy
        a, b = planes[k, 0], planes[k, 1]
        aw, bw = a * ct - b * st, a * st + b * ct
        world_planes[k, 0], world_planes[k, 1] = aw, bw
        world_planes[k, 2] = planes[k, 2] - aw * x - bw * y
    tx, ty = -(ct * x + st * y), st * x - ct * y
    hom = np.empty((3, 3))
    for r in range(3):
        h0, h1, h2 = homography[r, 0], homography[r, 1], homography[r, 2]
        hom[r, 0] = h0 * ct - h1 * st
        hom[r, 1] = h0 * st + h1 * ct
        hom[r, 2] = h0 * tx + h1 * ty + h2
    # The arc-length window (TrackCamera.arc_window).
    i = min(max(round((s - s0) / ds), 0), n - 1)
    px, py, ch, sh = frames[i, 0], frames[i, 1], frames[i, 2], frames[i, 3]
    lo, hi, far = math.inf, -math.inf, 0.0
    for k in range(4):
        dx, dy = corners[k, 0] - px, corners[k, 1] - py
        along = dx * ch + dy * sh
        lo, hi = _py_min(lo, along), _py_max(hi, along)
        far = _py_max(far, abs(dy * ch - dx * sh))
    bend = max_curvature * far
    if bend >= 0.8:
        reach = 1.25 * (footprint_radius + math.hypot(x - px, y - py))
        s_lo, s_hi = s - reach - margin, s + reach + margin
    else:
        stretch = 1.0 / (1.0 - bend)
        lo = lo * stretch if lo < 0.0 else lo
        hi = hi * stretch if hi > 0.0 else hi
        s_lo, s_hi = s + lo - margin, s + hi + margin
    # The line's polygon over the window (TrackCamera.line_polygon): left edge forward,
    # right edge back.
    half_window, ahead = s - s_lo, s_hi - s
    i0 = int(math.floor((s - half_window - s0) / ds))
    i1 = int(math.ceil((s + ahead - s0) / ds))
    if closed:
        i1 = min(i1, i0 + n - 1)
    else:
        i0, i1 = max(i0, 0), min(i1, n - 1)
    m = i1 - i0 + 1
    if m < 2:
        return 0.0, math.nan, math.nan
    poly = np.empty((2 * m, 2))
    for k in range(m):
        j = (i0 + k) % n
        poly[k, 0], poly[k, 1] = edges[j, 0], edges[j, 1]
        poly[2 * m - 1 - k, 0], poly[2 * m - 1 - k, 1] = edges[j, 2], edges[j, 3]
    # Clip to the footprint.
    count = 2 * m
    for k in range(4):
        poly, count = _clip(poly, count, world_planes[k, 0], world_planes[k, 1], world_planes[k, 2])
        if count < 3:
            return 0.0, math.nan, math.nan
    # Project, shoelace moments (polygon_moments).
    u = np.empty(count)
    v = np.empty(count)
    for k in range(count):
        qx, qy = poly[k, 0], poly[k, 1]
        w = qx * hom[2, 0] + qy * hom[2, 1] + hom[2, 2]
        u[k] = (qx * hom[0, 0] + qy * hom[0, 1] + hom[0, 2]) / w
        v[k] = (qx * hom[1, 0] + qy * hom[1, 1] + hom[1, 2]) / w
    a2 = mu = mv = 0.0
    for k in range(count):
        nxt = k + 1 if k + 1 < count else 0
        cross = u[k] * v[nxt] - u[nxt] * v[k]
        a2 += cross
        mu += (u[k] + u[nxt]) * cross
        mv += (v[k] + v[nxt]) * cross
    if a2 == 0.0:
        return 0.0, math.nan, math.nan
    return abs(0.5 * a2), mu / (3.0 * a2), mv / (3.0 * a2)
