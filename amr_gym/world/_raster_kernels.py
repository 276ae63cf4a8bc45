"""Compiled twins of the OpenCV calls of the raster centroid, the same pixels bit for bit.

The raster centroid (:meth:`amr_gym.world.camera.TrackCamera._raster`) draws the followed
line with :func:`amr_gym.world.polygons.fill_polygon` (``erase_outline``): ``cv2.fillPoly``
with ``LINE_8`` and ``shift=8``, then ``cv2.polylines`` of the same points in the floor's
gray, on a canvas at twice the camera's resolution, averaged down by ``cv2.resize`` with
``INTER_AREA``. This module does the same integer arithmetic (written from the rules of
OpenCV's ``drawing.cpp``, not copied):

- :func:`_clip_line`: the Cohen-Sutherland clip OpenCV applies to a segment (its
  intersections computed in double precision and truncated to integers).
- :func:`_line8`: the 8-connected Bresenham line of ``LineIterator`` (left to right),
  which ``fillPoly`` draws along each edge at the vertices rounded to whole pixels.
- the outline of ``polylines`` (``LINE_8``, thickness 1, ``shift=8``): the OpenCV
  installed here draws it with the same 8-connected line between the vertices rounded
  to whole pixels (not the fixed-point ``Line2`` of older releases; the fuzz test pins
  which).
- :func:`_fill`: ``fillPoly``'s edge collection and scanline fill: each edge from its
  rounded vertices (clipped to the canvas where a vertex lies outside), spans from the
  ceiling to the floor of each pair of edge crossings, sorted by x, on every row.
- the 2x ``INTER_AREA`` of a uint8 image: ``(a + b + c + d + 2) >> 2`` per 2x2 block.

Every write records, per canvas row, the columns touched
(``rmin``, ``rmax``), so that the caller reads and resets only those: the canvas is a
scratch buffer kept at the floor's gray between calls, and a frame costs the pixels of the
line, not of the crop.

``tests/test_raster_kernels.py`` fuzzes all of it against cv2 (identical arrays).

The floating-point steps before the rounding (the homography, the half-plane clip) are
numpy's, whose BLAS fuses the multiply-adds of ``@``; :func:`fma` gives the kernels the same
fused operation, so that their vertices are numpy's bit for bit (the tests compare them).

This module imports no gymnasium.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import intrinsic

from amr_gym.world._kernels import njit

#: OpenCV's fixed-point precision of line and edge coordinates.
XY_SHIFT = 16
XY_ONE = 1 << XY_SHIFT
#: The drawing shift the camera passes to OpenCV (vertices in 1/256 px).
SHIFT = 8


@intrinsic
def _fma_intrinsic(typingctx, a, b, c):
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@njit
def fma(a: float, b: float, c: float) -> float:
    """``a * b + c`` rounded once (a fused multiply-add)."""
    return _fma_intrinsic(a, b, c)  # type: ignore[call-arg]


@njit(inline="always")
def _tdiv(a: int, b: int) -> int:
    """C's integer division (truncated toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b >= 0) else -q


@njit
def _clip_line(width: int, height: int, x1: int, y1: int, x2: int, y2: int):
    """OpenCV's ``clipLine`` to ``[0, width) x [0, height)``: ``(inside, x1, y1, x2, y2)``
    (the points as OpenCV leaves them, also when it returns False).
    """
    if width <= 0 or height <= 0:
        return False, x1, y1, x2, y2
    right, bottom = width - 1, height - 1
    c1 = (x1 < 0) + (x1 > right) * 2 + (y1 < 0) * 4 + (y1 > bottom) * 8
    c2 = (x2 < 0) + (x2 > right) * 2 + (y2 < 0) * 4 + (y2 > bottom) * 8
    if (c1 & c2) == 0 and (c1 | c2) != 0:
        if c1 & 12:
            a = 0 if c1 < 8 else bottom
            x1 += int(float(a - y1) * float(x2 - x1) / float(y2 - y1))
            y1 = a
            c1 = (x1 < 0) + (x1 > right) * 2
        if c2 & 12:
            a = 0 if c2 < 8 else bottom
            x2 += int(float(a - y2) * float(x2 - x1) / float(y2 - y1))
            y2 = a
            c2 = (x2 < 0) + (x2 > right) * 2
        if (c1 & c2) == 0 and (c1 | c2) != 0:
            if c1:
                a = 0 if c1 == 1 else right
                y1 += int(float(a - x1) * float(y2 - y1) / float(x2 - x1))
                x1 = a
                c1 = 0
            if c2:
                a = 0 if c2 == 1 else right
                y2 += int(float(a - x2) * float(y2 - y1) / float(x2 - x1))
                x2 = a
                c2 = 0
    return (c1 | c2) == 0, x1, y1, x2, y2


@njit
def _line8(
    canvas, h: int, w: int, rmin, rmax, x1: int, y1: int, x2: int, y2: int, value: int
) -> None:
    """The 8-connected line of OpenCV's ``LineIterator`` (left to right) between two
    whole-pixel points, clipped to the canvas' first ``h`` rows and ``w`` columns.
    """
    if not (0 <= x1 < w and 0 <= x2 < w and 0 <= y1 < h and 0 <= y2 < h):
        inside, x1, y1, x2, y2 = _clip_line(w, h, x1, y1, x2, y2)
        if not inside:
            return
    dx, dy = x2 - x1, y2 - y1
    if dx < 0:
        dx, dy = -dx, -dy
        x1, y1 = x2, y2
    step_y = 1
    if dy < 0:
        dy, step_y = -dy, -1
    vertical = dy > dx
    if vertical:
        dx, dy = dy, dx
    err = dx - (dy + dy)
    plus, minus = dx + dx, -(dy + dy)
    x, y = x1, y1
    for _ in range(dx + 1):
        # (no helper call per pixel: numba would count references to the arrays at each)
        if 0 <= x < w and 0 <= y < h:  # always, once clipped
            uy = np.uint64(y)  # (unsigned indices: no wraparound test)
            canvas[uy, np.uint64(x)] = value
            if x < rmin[uy]:
                rmin[uy] = x
            if x > rmax[uy]:
                rmax[uy] = x
        more = err < 0
        err += minus + (plus if more else 0)
        if vertical:
            y += step_y
            if more:
                x += 1
        else:
            x += 1
            if more:
                y += step_y


@njit
def _fill(canvas, h: int, w: int, rmin, rmax, pts, n: int, value: int) -> None:
    """``cv2.fillPoly(canvas, [pts[:n]], value, LINE_8, shift=8)`` (``pts`` int64 (n, 2)
    in 1/256 px) on the canvas' first ``h`` rows and ``w`` columns.
    """
    delta = (1 << SHIFT) >> 1
    ey0 = np.empty(n, np.int64)
    ey1 = np.empty(n, np.int64)
    ex = np.empty(n, np.int64)
    edx = np.empty(n, np.int64)
    m = 0
    p0x = pts[n - 1, 0] << (XY_SHIFT - SHIFT)
    p0y = (pts[n - 1, 1] + delta) >> SHIFT
    for i in range(n):
        p1x = pts[i, 0] << (XY_SHIFT - SHIFT)
        p1y = (pts[i, 1] + delta) >> SHIFT
        t0x = (p0x + (XY_ONE >> 1)) >> XY_SHIFT
        t1x = (p1x + (XY_ONE >> 1)) >> XY_SHIFT
        t0y, t1y = p0y, p1y
        _line8(canvas, h, w, rmin, rmax, t0x, t0y, t1x, t1y, value)
        c0y, c1y = p0y, p1y
        if not (0 <= t0x < w and 0 <= t1x < w and 0 <= t0y < h and 0 <= t1y < h):
            _, t0x, t0y, t1x, t1y = _clip_line(w, h, t0x, t0y, t1x, t1y)
            if t0y != t1y:
                c0y, c1y = t0y, t1y
        c0x, c1x = t0x << XY_SHIFT, t1x << XY_SHIFT
        if p0y != p1y:
            dx = _tdiv(c1x - c0x, c1y - c0y)
            if p0y < p1y:
                ey0[m], ey1[m], ex[m] = p0y, p1y, c0x + (p0y - c0y) * dx
            else:
                ey0[m], ey1[m], ex[m] = p1y, p0y, c1x + (p1y - c1y) * dx
            edx[m] = dx
            m += 1
        p0x, p0y = p1x, p1y
    if m < 2:
        return
    y_min, y_max = ey0[0], ey1[0]
    x_min = x_max = ex[0]
    for k in range(m):
        x_end = ex[k] + (ey1[k] - ey0[k]) * edx[k]
        y_min, y_max = min(y_min, ey0[k]), max(y_max, ey1[k])
        x_min = min(x_min, ex[k], x_end)
        x_max = max(x_max, ex[k], x_end)
    if y_max < 0 or y_min >= h or x_max < 0 or x_min >= (w << XY_SHIFT):
        return
    order = np.argsort(ey0[:m])
    active = np.empty(m, np.int64)
    xs = np.empty(m, np.int64)
    n_active, ptr = 0, 0
    for y in range(max(y_min, 0), min(y_max, h)):
        while ptr < m and ey0[order[ptr]] <= y:  # the edges that start by row y
            if ey1[order[ptr]] > y:
                active[n_active] = order[ptr]
                n_active += 1
            ptr += 1
        count = 0
        for q in range(n_active):  # drop the edges that ended; the rest sorted by x
            k = active[q]
            if ey1[k] <= y:
                continue
            active[count] = k
            x = ex[k] + (y - ey0[k]) * edx[k]
            j = count
            while j > 0 and xs[j - 1] > x:
                xs[j] = xs[j - 1]
                j -= 1
            xs[j] = x
            count += 1
        n_active = count
        for k in range(0, count - 1, 2):
            x1 = (xs[k] + XY_ONE - 1) >> XY_SHIFT
            x2 = xs[k + 1] >> XY_SHIFT
            if x1 < w and x2 >= 0:
                x1, x2 = max(x1, 0), min(x2, w - 1)
                canvas[y, x1 : x2 + 1] = value  # (a slice: numba makes it a memset)
                uy = np.uint64(y)
                rmin[uy], rmax[uy] = min(rmin[uy], x1), max(rmax[uy], x2)


@njit
def draw_paint(
    canvas, h: int, w: int, rmin, rmax, pts, n: int, value: int, background: int
) -> None:
    """:func:`amr_gym.world.polygons.fill_polygon` with ``erase_outline`` after its
    rounding: fill ``pts[:n]`` (int64, 1/256 px) with ``value``, then redraw the closed
    outline in ``background``, on the first ``h`` rows and ``w`` columns of ``canvas`` (a
    C-contiguous buffer: its rows' stores then vectorise).
    """
    if n <= 0:
        return
    _fill(canvas, h, w, rmin, rmax, pts, n, value)
    # polylines (LINE_8, thickness 1): each edge between its vertices rounded to pixels.
    half = (1 << SHIFT) >> 1
    p0x, p0y = (pts[n - 1, 0] + half) >> SHIFT, (pts[n - 1, 1] + half) >> SHIFT
    for i in range(n):
        p1x, p1y = (pts[i, 0] + half) >> SHIFT, (pts[i, 1] + half) >> SHIFT
        _line8(canvas, h, w, rmin, rmax, p0x, p0y, p1x, p1y, background)
        p0x, p0y = p1x, p1y


@njit
def clip_plane(poly, m: int, a: float, b: float, c: float):
    """:func:`amr_gym.world.polygons.clip_half_plane` of ``poly[:m]``: the same vertices
    (up to where the cycle starts), the same floating-point operations (``d`` with numpy's
    fused multiply-add). Returns the new buffer and its length.
    """
    d = np.empty(m)
    inside = 0
    for i in range(m):
        d[i] = fma(poly[i, 0], a, poly[i, 1] * b) + c
        if d[i] >= 0.0:
            inside += 1
    if inside == m:
        return poly, m
    out = np.empty((2 * m + 2, 2))
    if inside == 0:
        return out, 0
    k = 0
    for i in range(m):
        prev = i - 1 if i > 0 else m - 1
        if (d[prev] >= 0.0) != (d[i] >= 0.0):
            t = d[prev] / (d[prev] - d[i])
            out[k, 0] = poly[prev, 0] + t * (poly[i, 0] - poly[prev, 0])
            out[k, 1] = poly[prev, 1] + t * (poly[i, 1] - poly[prev, 1])
            k += 1
        if d[i] >= 0.0:
            out[k, 0], out[k, 1] = poly[i, 0], poly[i, 1]
            k += 1
    return out, k


@njit
def round_points(uv, m: int, h: int, w: int):
    """:func:`amr_gym.world.polygons.fill_polygon`'s guard band (the polygon clipped to
    ``[-w, 2w] x [-h, 2h]``) and rounding to 1/256 px: ``(pts int64 (k, 2), k)``, ``k = 0``
    when nothing is left to draw.
    """
    poly = uv
    planes = np.array([[1.0, 0.0, w], [-1.0, 0.0, 2.0 * w], [0.0, 1.0, h], [0.0, -1.0, 2.0 * h]])
    for k in range(4):
        poly, m = clip_plane(poly, m, planes[k, 0], planes[k, 1], planes[k, 2])
        if m < 3:
            return np.empty((0, 2), np.int64), 0
    pts = np.empty((m, 2), np.int64)
    for i in range(m):
        pts[i, 0] = int(np.rint((poly[i, 0] - 0.5) * 256.0))
        pts[i, 1] = int(np.rint((poly[i, 1] - 0.5) * 256.0))
    return pts, m


@njit(inline="always")
def downscale_pixel(canvas, r: int, c: int) -> int:
    """``cv2.resize(..., INTER_AREA)`` at 2x of a uint8 canvas: output pixel ``(r, c)``."""
    total = (
        np.int64(canvas[2 * r, 2 * c])
        + canvas[2 * r, 2 * c + 1]
        + canvas[2 * r + 1, 2 * c]
        + canvas[2 * r + 1, 2 * c + 1]
    )
    return (total + 2) >> 2


@njit
def render(uv, h: int, w: int, value: int, background: int):
    """The whole pipeline on a fresh ``(h, w)`` canvas of ``background``: the drawn canvas
    and its 2x ``INTER_AREA`` (``h``, ``w`` even); for the tests.
    """
    canvas = np.full((h, w), background, np.uint8)
    rmin = np.full(h, w, np.int64)
    rmax = np.full(h, -1, np.int64)
    pts, n = round_points(uv, uv.shape[0], h, w)
    draw_paint(canvas, h, w, rmin, rmax, pts, n, value, background)
    small = np.empty((h // 2, w // 2), np.uint8)
    for r in range(h // 2):
        for c in range(w // 2):
            small[r, c] = downscale_pixel(canvas, r, c)
    return canvas, small


@njit
def threshold_moments_2x(canvas, rmin, rmax, r0: int, r1: int, c0: int, c1: int, threshold: int):
    """``cv2.moments`` of ``cv2.threshold(cv2.resize(canvas, INTER_AREA), threshold)``
    (the 2x average of ``canvas``) over output rows ``r0 .. r1 - 1`` and columns
    ``c0 .. c1 - 1``: ``(count, sum of columns - c0, sum of rows - r0)``, reading only the
    columns ``rmin``/``rmax`` say were touched (the rest must not pass).
    """
    u = np.uint64  # unsigned indices: no wraparound test, the loop vectorises
    count, sum_u, sum_v = 0, 0, 0
    for r in range(r0, r1):
        lo = max(min(rmin[2 * r], rmin[2 * r + 1]) // 2, c0)
        hi = min(max(rmax[2 * r], rmax[2 * r + 1]) // 2 + 1, c1)
        row = 0
        n = 0
        top, bottom = u(2 * r), u(2 * r + 1)
        for c in range(lo, hi):  # (c signed: numba makes int64 + uint64 a float)
            pc = u(2 * c)
            total = (
                np.int32(canvas[top, pc])
                + np.int32(canvas[top, pc + u(1)])
                + np.int32(canvas[bottom, pc])
                + np.int32(canvas[bottom, pc + u(1)])
            )
            passes = np.int64(((total + 2) >> 2) > threshold)  # branch-free: it vectorises
            n += passes
            row += passes * (c - c0)
        count += n
        sum_u += row
        sum_v += n * (r - r0)
    return count, sum_u, sum_v
