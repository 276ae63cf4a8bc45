"""The raster centroid of :meth:`amr_gym.world.camera.TrackCamera.measure` (``"raster"``,
nominal floor) as one compiled function of a robot's pose, and the per-frame geometry it
shares with the drawn floor's path (:mod:`amr_gym.world._raster_floor`).

Each step is the scalar camera's, with the same floating-point operations in the same
order: :meth:`TrackCamera.view` (the homography's product with numpy's fused multiply-adds,
:func:`matmul3`), :meth:`TrackCamera.arc_window`, :meth:`SampledLine.polygon`,
:func:`~amr_gym.world.polygons.clip_half_plane`,
:func:`~amr_gym.world.polygons.apply_homography` (:func:`project`), the crop of
:meth:`TrackCamera._raster`, then the drawing of :mod:`amr_gym.world._raster_kernels` on a
scratch canvas that stays at the floor's gray between calls. Only the canvas rows and
columns the paint touched are averaged down, thresholded and reset: every other pixel of
the crop is floor, which never passes the threshold.

A camera's constants travel as one float64 vector (:data:`P_SIZE` entries, the ``P_*``
offsets) and its line as one (n, 8) table (:func:`line_table`).

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import numpy as np

from amr_gym.world import _raster_kernels as rk
from amr_gym.world._kernels import _py_max, _py_min, njit
from amr_gym.world.painted import FLOOR_GRAY, PAINT_GRAY, THRESHOLD_GRAY

# The camera's constants vector.
P_CLOSED, P_S0, P_DS, P_N, P_CURVATURE, P_MARGIN, P_RADIUS = 0, 1, 2, 3, 4, 5, 6
P_FOOTPRINT = 7  # 4 corners (x, y), robot frame
P_PLANES = 15  # 4 half-planes (a, b, c), robot frame
P_HOMOGRAPHY = 27  # 3x3, row major
P_WIDTH, P_HEIGHT, P_PAD, P_K, P_MIN_PIXELS, P_BOTTOM = 36, 37, 38, 39, 40, 41
P_NEAR = 42  # the near plane (a, b, c), robot frame
P_SIZE = 45
#: Columns of a line table: left edge, right edge, frame (point, cos, sin).
L_LEFT, L_RIGHT, L_FRAME = 0, 2, 4
#: "No column touched yet" in a canvas row's bookkeeping.
UNTOUCHED = 1 << 30


def camera_vector(camera, pad: int, k: int, bottom: int) -> np.ndarray:
    """The constants of ``camera`` (a :class:`TrackCamera`) as a :data:`P_SIZE` vector."""
    par = np.zeros(P_SIZE)
    line = camera.line
    par[P_CLOSED], par[P_S0], par[P_DS], par[P_N] = line.closed, line.s0, line.ds, line.n
    par[P_CURVATURE] = camera._max_curvature
    par[P_MARGIN] = 0.1 + camera.track.line_width
    par[P_RADIUS] = camera.footprint_radius
    par[P_FOOTPRINT : P_FOOTPRINT + 8] = np.ravel(camera._footprint_list)
    par[P_PLANES : P_PLANES + 12] = np.ravel(camera._footprint_planes)
    par[P_HOMOGRAPHY : P_HOMOGRAPHY + 9] = np.ravel(camera.homography)
    par[P_WIDTH], par[P_HEIGHT] = camera.params.width_px, camera.params.height_px
    par[P_PAD], par[P_K], par[P_BOTTOM] = pad, k, bottom
    par[P_MIN_PIXELS] = camera.params.min_line_pixels
    par[P_NEAR : P_NEAR + 3] = camera.near_plane
    return par


def line_table(line) -> np.ndarray:
    """A :class:`~amr_gym.world.painted.SampledLine` as one (n, 8) table: left edge,
    right edge, frame.
    """
    return np.ascontiguousarray(np.column_stack([line.left, line.right, line.frames]))


@njit
def matmul3(a, b):
    """``a @ b`` of 3x3 matrices as numpy's BLAS computes it here (fused multiply-adds,
    left to right).
    """
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = rk.fma(a[i, 2], b[2, j], rk.fma(a[i, 1], b[1, j], a[i, 0] * b[0, j]))
    return out


@njit
def plane_to_world(a, b, c, ct, st, x, y):
    """:func:`amr_gym.world.polygons.plane_to_world`."""
    aw, bw = a * ct - b * st, a * st + b * ct
    return aw, bw, c - aw * x - bw * y


@njit
def frame_view(par, x, y, theta):
    """:meth:`TrackCamera.view`: the footprint's world corners (4, 2), the homography
    from world floor points to pixels, and ``(cos, sin)`` of the heading.
    """
    ct, st = math.cos(theta), math.sin(theta)
    corners = np.empty((4, 2))
    for k in range(4):
        cx, cy = par[P_FOOTPRINT + 2 * k], par[P_FOOTPRINT + 2 * k + 1]
        corners[k, 0] = x + ct * cx - st * cy
        corners[k, 1] = y + st * cx + ct * cy
    to_robot = np.array([[ct, st, -(ct * x + st * y)], [-st, ct, st * x - ct * y], [0.0, 0.0, 1.0]])
    hom = par[P_HOMOGRAPHY : P_HOMOGRAPHY + 9].copy().reshape((3, 3))
    return corners, matmul3(hom, to_robot), ct, st


@njit
def robot_plane(par, offset, ct, st, x, y):
    """A robot-frame half-plane of ``par`` (at ``offset``) in the world."""
    return plane_to_world(par[offset], par[offset + 1], par[offset + 2], ct, st, x, y)


@njit
def arc_window(par, table, x, y, s, corners):
    """:meth:`TrackCamera.arc_window`."""
    n = int(par[P_N])
    i = min(max(int(round((s - par[P_S0]) / par[P_DS])), 0), n - 1)
    fx, fy = table[i, L_FRAME], table[i, L_FRAME + 1]
    ch, sh = table[i, L_FRAME + 2], table[i, L_FRAME + 3]
    lo, hi, far = math.inf, -math.inf, 0.0
    for k in range(4):
        dx, dy = corners[k, 0] - fx, corners[k, 1] - fy
        along = dx * ch + dy * sh
        lo, hi = _py_min(lo, along), _py_max(hi, along)
        far = _py_max(far, abs(dy * ch - dx * sh))
    bend = par[P_CURVATURE] * far
    margin = par[P_MARGIN]
    if bend >= 0.8:
        reach = 1.25 * (par[P_RADIUS] + math.hypot(x - fx, y - fy))
        return s - reach - margin, s + reach + margin
    stretch = 1.0 / (1.0 - bend)
    lo = lo * stretch if lo < 0.0 else lo
    hi = hi * stretch if hi > 0.0 else hi
    return s + lo - margin, s + hi + margin


@njit
def line_polygon(par, table, column, s, half_window, ahead):
    """:meth:`SampledLine.polygon` of the line whose left and right edges are columns
    ``column .. column + 3`` of ``table``: ``(poly, m)``.
    """
    n, s0, ds = int(par[P_N]), par[P_S0], par[P_DS]
    i0 = int(math.floor((s - half_window - s0) / ds))
    i1 = int(math.ceil((s + ahead - s0) / ds))
    if par[P_CLOSED] != 0.0:
        i1 = min(i1, i0 + n - 1)
    else:
        i0, i1 = max(i0, 0), min(i1, n - 1)
    m = max(i1 - i0 + 1, 0)
    poly = np.empty((2 * m + 2, 2))
    for k in range(m):
        j = (i0 + k) % n
        poly[k, 0], poly[k, 1] = table[j, column], table[j, column + 1]
        poly[2 * m - 1 - k, 0] = table[j, column + 2]
        poly[2 * m - 1 - k, 1] = table[j, column + 3]
    return poly, 2 * m


@njit
def project(hom, poly, m):
    """:func:`~amr_gym.world.polygons.apply_homography` of ``poly[:m]`` (numpy's fused
    multiply-adds): (m, 2).
    """
    uv = np.empty((m, 2))
    for k in range(m):
        px, py = poly[k, 0], poly[k, 1]
        p0 = rk.fma(py, hom[0, 1], px * hom[0, 0]) + hom[0, 2]
        p1 = rk.fma(py, hom[1, 1], px * hom[1, 0]) + hom[1, 2]
        p2 = rk.fma(py, hom[2, 1], px * hom[2, 0]) + hom[2, 2]
        uv[k, 0], uv[k, 1] = p0 / p2, p1 / p2
    return uv


@njit
def crop_box(uv, m, w, h, pad):
    """The drawn region of :meth:`TrackCamera._raster`: ``(x0, x1, y0, y1)``."""
    umin, umax, vmin, vmax = uv[0, 0], uv[0, 0], uv[0, 1], uv[0, 1]
    for k in range(1, m):
        umin, umax = min(umin, uv[k, 0]), max(umax, uv[k, 0])
        vmin, vmax = min(vmin, uv[k, 1]), max(vmax, uv[k, 1])
    x0 = min(max(int(math.floor(umin)) - 1, -pad), w)
    x1 = min(max(int(math.ceil(umax)) + 1, 0), w + pad)
    y0 = min(max(int(math.floor(vmin)) - 1, -pad), h)
    y1 = min(max(int(math.ceil(vmax)) + 1, 0), h + pad)
    return x0, x1, y0, y1


@njit
def draw_world(canvas, h, w, rmin, rmax, uv, m, x0, y0, k, value, background):
    """Image points ``uv[:m]`` drawn on ``canvas`` (whose pixel 0 is image pixel
    ``(x0, y0)``, at ``k`` times the resolution; its first ``h`` rows and ``w`` columns)
    as ``fill_polygon(erase_outline)`` does.
    """
    scaled = np.empty((m, 2))
    for i in range(m):
        scaled[i, 0] = (uv[i, 0] - x0) * k
        scaled[i, 1] = (uv[i, 1] - y0) * k
    pts, n = rk.round_points(scaled, m, h, w)
    rk.draw_paint(canvas, h, w, rmin, rmax, pts, n, value, background)


@njit
def reset(canvas, rmin, rmax, rows, value):
    """Every touched pixel of the first ``rows`` rows back to ``value``."""
    for r in range(rows):
        if rmax[r] >= rmin[r]:
            canvas[r, rmin[r] : rmax[r] + 1] = value
        rmin[r], rmax[r] = UNTOUCHED, -1


@njit
def nominal(par, table, x, y, theta, s, scratch, rmin, rmax):
    """``(area, u, v)`` of :meth:`TrackCamera._raster` at the pose ``(x, y, theta)`` with
    foot point ``s``; ``scratch`` a canvas at :data:`FLOOR_GRAY` (left so), at least
    ``2 (h + 2 pad)`` by ``2 (w + 2 pad)``, ``rmin``/``rmax`` its rows' bookkeeping.
    """
    corners, hom, ct, st = frame_view(par, x, y, theta)
    lo, hi = arc_window(par, table, x, y, s, corners)
    poly, m = line_polygon(par, table, L_LEFT, s, s - lo, hi - s)
    a, b, c = robot_plane(par, P_PLANES + 3 * int(par[P_BOTTOM]), ct, st, x, y)
    poly, m = rk.clip_plane(poly, m, a, b, c)
    if m < 3:
        return 0.0, math.nan, math.nan
    uv = project(hom, poly, m)
    w, h, pad, k = int(par[P_WIDTH]), int(par[P_HEIGHT]), int(par[P_PAD]), int(par[P_K])
    x0, x1, y0, y1 = crop_box(uv, m, w, h, pad)
    if x1 <= max(x0, 0) or y1 <= max(y0, 0):
        return 0.0, math.nan, math.nan
    rows = (y1 - y0) * k
    canvas = scratch
    draw_world(canvas, rows, (x1 - x0) * k, rmin, rmax, uv, m, x0, y0, k, PAINT_GRAY, FLOOR_GRAY)
    cx0, cy0 = max(x0, 0), max(y0, 0)
    count, sum_u, sum_v = rk.threshold_moments_2x(
        canvas, rmin, rmax, cy0 - y0, min(y1, h) - y0, cx0 - x0, min(x1, w) - x0, THRESHOLD_GRAY
    )
    reset(canvas, rmin, rmax, rows, FLOOR_GRAY)
    if count <= 0:
        return 0.0, math.nan, math.nan
    area = float(count)
    return area, sum_u / area + 0.5 + cx0, sum_v / area + 0.5 + cy0
