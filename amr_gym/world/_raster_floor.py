"""The raster centroid on a drawn floor (:meth:`amr_gym.world.floor.FloorView.raster`) as
one compiled function of a robot's pose: the same steps and floating-point operations.

- the followed line in pieces between the paint gaps (:meth:`FloorView._paint_pieces`,
  :func:`~amr_gym.world.floor.line_piece`, each cut on the reference's normal);
- the flaws (added, saturating) and the shadows (gains multiplied in order) drawn on the
  crop at twice its resolution and averaged down (``_coverage``), the light's
  coefficients (``FloorView._light``), the segmentation mask (the window polygon at the
  crop's resolution), the noise field of the frame;
- the per-pixel composition and threshold of :func:`amr_gym.world.floor._threshold_moments`
  (the same expression), on the pixels that can pass: where the paint or a flaw was drawn,
  or, when the crop's light and the noise can lift the bare floor over the threshold,
  every pixel of the crop. Most of them are decided by their base gray alone (certain to
  pass or to fail whatever the row's light, the noise and the shadows, :func:`_compose`);
  only the undecided (the line's edges, shadows) take the expression and read the noise.

Each drawing goes to a scratch canvas kept at its background between calls (only the
touched rows' columns are read and reset). A floor's constants travel as one float64
vector (:data:`F_SIZE`, the ``F_*`` offsets) and a few arrays (:func:`floor_arrays`).

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import numpy as np

from amr_gym.world import _raster_camera as rc
from amr_gym.world import _raster_kernels as rk
from amr_gym.world._kernels import _py_max, _py_min, njit, polyline_sample
from amr_gym.world.disturbances import MIN_ILLUMINATION
from amr_gym.world.floor import _PASS, NOISE_FIELDS, NOISE_OFFSETS, _row_light
from amr_gym.world.painted import FLOOR_GRAY, PAINT_GRAY

# The floor's constants vector.
F_CLOSED_LENGTH, F_UNIFORM, F_ILLUMINATION, F_PLANE = 0, 1, 2, 3  # plane: p, q, r
F_INVERSE = 6  # the camera's inverse homography, 3x3 row major (its [2, 0] zeroed)
F_NOISE, F_NOISE_MAX, F_BRIGHT, F_REF_CLOSED, F_REF_LENGTH = 15, 16, 17, 18, 19
F_SIZE = 20
#: Patch kinds.
SHADOW, FLAW = 1, 2


def floor_arrays(view):
    """The constants of ``view`` (a :class:`~amr_gym.world.floor.FloorView`): the
    :data:`F_SIZE` vector and the arrays :func:`floor_raster` takes.
    """
    floor, camera = view.floor, view.camera
    fpar = np.zeros(F_SIZE)
    fpar[F_CLOSED_LENGTH] = -1.0 if floor.closed_length is None else floor.closed_length
    fpar[F_UNIFORM] = view._uniform_light
    fpar[F_ILLUMINATION] = floor.illumination
    fpar[F_PLANE : F_PLANE + 3] = view._plane
    fpar[F_INVERSE : F_INVERSE + 9] = np.ravel(view._camera_inverse)
    fpar[F_NOISE] = view._noise is not None
    fpar[F_NOISE_MAX] = view._noise_max
    fpar[F_BRIGHT] = view._bright_floor
    reference = camera.track.reference
    fpar[F_REF_CLOSED], fpar[F_REF_LENGTH] = reference.closed, reference.length
    polygons = view._polygons
    starts = np.cumsum([0] + [len(p) for p in polygons]).astype(np.int64)
    xy = np.concatenate(polygons) if polygons else np.zeros((0, 2))
    kinds, values = [], []
    for patch in view._patches:
        if patch.kind == "shadow":
            kinds.append(SHADOW)
            values.append(int(round(255.0 * patch.gain)))
        else:
            kinds.append(FLAW)
            values.append(int(round(patch.offset)))
    noise = view._noise if view._noise is not None else np.zeros((2, 1, 1), np.float32)
    offsets = view._offsets if view._noise is not None else np.zeros((NOISE_OFFSETS, 2))
    return (
        fpar,
        rc.line_table(view.window),
        np.ascontiguousarray(np.reshape(floor.gaps, (-1, 2)), dtype=np.float64),
        np.ascontiguousarray(xy, dtype=np.float64),
        starts,
        np.array(kinds, np.int64),
        np.array(values, np.int64),
        np.ascontiguousarray(view._boxes[: len(polygons)], dtype=np.float64),
        np.ascontiguousarray(noise, dtype=np.float32),
        np.ascontiguousarray(offsets, dtype=np.int64),
        np.ascontiguousarray(reference._vertex_table),
        np.ascontiguousarray(reference._segment_table),
    )


@njit
def _gaps_between(gaps, closed_length, lo, hi):
    """:meth:`FloorDisturbances.gaps_between`: (k, 2), sorted."""
    g = gaps.shape[0]
    first, last = 0, 0
    if closed_length > 0.0:
        first = int(math.floor(lo / closed_length)) - 1
        last = int(hi // closed_length) + 1
    else:
        last = 1
    out = np.empty((max(last - first, 0) * g, 2))
    k = 0
    for shift_index in range(first, last):
        shift = shift_index * closed_length if closed_length > 0.0 else 0.0
        for j in range(g):
            a, b = gaps[j, 0] + shift, gaps[j, 1] + shift
            if b > lo and a < hi:
                a, b = _py_max(a, lo), _py_min(b, hi)
                q = k  # insertion, ordered as Python orders tuples
                while q > 0 and (out[q - 1, 0] > a or (out[q - 1, 0] == a and out[q - 1, 1] > b)):
                    out[q, 0], out[q, 1] = out[q - 1, 0], out[q - 1, 1]
                    q -= 1
                out[q, 0], out[q, 1] = a, b
                k += 1
    return out[:k]


@njit
def _pieces(gaps, closed_length, lo, hi):
    """:meth:`FloorView._paint_pieces`: rows ``(a, b, cut at a, cut at b)``."""
    between = _gaps_between(gaps, closed_length, lo, hi)
    out = np.empty((between.shape[0] + 1, 4))
    k, start, cut = 0, lo, 0.0
    for j in range(between.shape[0]):
        a, b = between[j, 0], between[j, 1]
        if a > start:
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = start, a, cut, 1.0
            k += 1
        start, cut = _py_max(start, b), 1.0
    if hi > start:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = start, hi, cut, 0.0
        k += 1
    return out[:k], between.shape[0]


@njit
def _line_piece(par, table, vtab, stab, ref_closed, ref_length, a, b, cut_a, cut_b):
    """:func:`~amr_gym.world.floor.line_piece`."""
    poly, m = rc.line_polygon(par, table, rc.L_LEFT, a, 0.0, b - a)
    for end in range(2):
        s, sign, cut = (a, 1.0, cut_a) if end == 0 else (b, -1.0, cut_b)
        if cut and m >= 3:
            x, y, h, _ = polyline_sample(vtab, stab, ref_closed, ref_length, s)
            tx, ty = sign * math.cos(h), sign * math.sin(h)
            poly, m = rk.clip_plane(poly, m, tx, ty, -(tx * x + ty * y))
    return poly, m


@njit
def _light(fpar, ct, st, x, y, ox, oy):
    """:meth:`FloorView._light` on a crop at image pixel ``(ox, oy)``, scale 1."""
    if fpar[F_UNIFORM] != 0.0:
        return 0.0, 0.0, fpar[F_ILLUMINATION], 0.0, 0.0, 1.0
    p, q, r = fpar[F_PLANE], fpar[F_PLANE + 1], fpar[F_PLANE + 2]
    robot = (p * ct + q * st, q * ct - p * st, p * x + q * y + r)
    inv = fpar[F_INVERSE : F_INVERSE + 9]
    num = np.empty(3)
    for j in range(3):
        num[j] = ((0 + robot[0] * inv[j]) + robot[1] * inv[3 + j]) + robot[2] * inv[6 + j]
    a, b = num[0] / 1.0, num[1] / 1.0
    c = num[0] * ox / 1.0 + num[1] * oy / 1.0 + num[2]
    d, e = inv[6] / 1.0, inv[7] / 1.0
    f = inv[6] * ox / 1.0 + inv[7] * oy / 1.0 + inv[8]
    return a, b, c, d, e, f


@njit
def _light_bounds(a, b, c, e, f, h, w):
    """:func:`~amr_gym.world.floor._light_bounds`."""
    lo, hi = math.inf, -math.inf
    first = True
    for v in (0.5, h - 0.5):
        den = e * v + f
        for u in (0.5, w - 0.5):
            value = (a * u + b * v + c) / den
            if first:
                lo = hi = value
                first = False
            else:
                lo, hi = _py_min(lo, value), _py_max(hi, value)
    return lo, _py_max(hi, MIN_ILLUMINATION)


@njit
def _patch(pxy, pstart, k, a, b, c):
    """Patch ``k`` of the floor's polygon table, clipped to ``a x + b y + c >= 0``."""
    return rk.clip_plane(pxy[pstart[k] : pstart[k + 1]], pstart[k + 1] - pstart[k], a, b, c)


@njit
def floor_raster(
    par, table, fpar, window, gaps, pxy, pstart, pkind, pvalue, boxes, noise, offsets,
    vtab, stab, x, y, theta, s, frame, paint, prmin, prmax, flaw, frmin, frmax,
    shade, srmin, srmax, gains, grmin, grmax, mask, mrmin, mrmax,
):  # fmt: skip
    """``(area, u, v)`` of :meth:`FloorView.raster` at the pose ``(x, y, theta)`` (foot
    point ``s``) in frame ``frame``. The scratch buffers: ``paint`` (at the floor's gray),
    ``flaw`` (at 0) and ``shade`` (at 255), 2x canvases; ``gains`` (float64, at 1.0) and
    ``mask`` (at 0) at the image's resolution; each with its rows' touched columns.
    """
    corners, hom, ct, st = rc.frame_view(par, x, y, theta)
    lo, hi = rc.arc_window(par, table, x, y, s, corners)
    a0, b0, c0 = rc.robot_plane(par, rc.P_PLANES + 3 * int(par[rc.P_BOTTOM]), ct, st, x, y)
    # The patches whose boxes meet the footprint's (FloorView._near).
    xmin = xmax = corners[0, 0]
    ymin = ymax = corners[0, 1]
    for k in range(1, 4):
        xmin, xmax = _py_min(xmin, corners[k, 0]), _py_max(xmax, corners[k, 0])
        ymin, ymax = _py_min(ymin, corners[k, 1]), _py_max(ymax, corners[k, 1])
    n_patches = pkind.shape[0]
    near = np.empty(n_patches, np.int64)
    n_near, n_flaws = 0, 0
    for k in range(n_patches):
        if boxes[k, 0] <= xmax and boxes[k, 2] >= xmin and boxes[k, 1] <= ymax:
            if boxes[k, 3] >= ymin:
                near[n_near] = k
                n_near += 1
                n_flaws += pkind[k] == FLAW
    segment = n_flaws > 0 or fpar[F_BRIGHT] != 0.0
    outline_table = window if segment else table
    outline, m = rc.line_polygon(par, outline_table, rc.L_LEFT, s, s - lo, hi - s)
    outline, m = rk.clip_plane(outline, m, a0, b0, c0)
    if m < 3:
        return 0.0, math.nan, math.nan
    uv_outline = rc.project(hom, outline, m)
    w, h, pad = int(par[rc.P_WIDTH]), int(par[rc.P_HEIGHT]), int(par[rc.P_PAD])
    x0, x1, y0, y1 = rc.crop_box(uv_outline, m, w, h, pad)
    if x1 <= max(x0, 0) or y1 <= max(y0, 0):
        return 0.0, math.nan, math.nan
    rows, cols = (y1 - y0) * 2, (x1 - x0) * 2
    # The paint, in pieces between the gaps.
    closed_length = fpar[F_CLOSED_LENGTH]
    pieces, n_gaps = _pieces(gaps, closed_length, lo, hi)
    ref_closed, ref_length = fpar[F_REF_CLOSED] != 0.0, fpar[F_REF_LENGTH]
    if not segment and n_gaps == 0 and pieces.shape[0] == 1:
        rc.draw_world(
            paint, rows, cols, prmin, prmax, uv_outline, m, x0, y0, 2, PAINT_GRAY, FLOOR_GRAY
        )
    else:
        for j in range(pieces.shape[0]):
            poly, q = _line_piece(
                par, table, vtab, stab, ref_closed, ref_length, pieces[j, 0], pieces[j, 1],
                pieces[j, 2] != 0.0, pieces[j, 3] != 0.0,
            )  # fmt: skip
            poly, q = rk.clip_plane(poly, q, a0, b0, c0)
            if q >= 3:
                uv = rc.project(hom, poly, q)
                rc.draw_world(
                    paint, rows, cols, prmin, prmax, uv, q, x0, y0, 2, PAINT_GRAY, FLOOR_GRAY
                )
    cx0, cy0 = max(x0, 0), max(y0, 0)
    hc, wc = min(y1, h) - cy0, min(x1, w) - cx0
    if hc <= 0 or wc <= 0:  # the window lies just outside the image
        rc.reset(paint, prmin, prmax, rows, FLOOR_GRAY)
        return 0.0, math.nan, math.nan
    # The patches on the crop (FloorView.modulation).
    shift = np.array([[1.0, 0.0, float(-cx0)], [0.0, 1.0, float(-cy0)], [0.0, 0.0, 1.0]])
    to_crop = rc.matmul3(shift, hom)
    fa, fb, fc = rc.robot_plane(par, rc.P_NEAR, ct, st, x, y)
    any_flaw = False
    for q in range(n_near):
        k = near[q]
        if pkind[k] != FLAW:
            continue
        poly, mp = _patch(pxy, pstart, k, fa, fb, fc)
        if mp >= 3:
            any_flaw = True
            uv = rc.project(to_crop, poly, mp)
            rc.draw_world(flaw, 2 * hc, 2 * wc, frmin, frmax, uv, mp, 0, 0, 2, pvalue[k], 0)
    for q in range(n_near):
        k = near[q]
        if pkind[k] != SHADOW:
            continue
        poly, mp = _patch(pxy, pstart, k, fa, fb, fc)
        if mp < 3:
            continue
        uv = rc.project(to_crop, poly, mp)
        rc.draw_world(shade, 2 * hc, 2 * wc, srmin, srmax, uv, mp, 0, 0, 2, pvalue[k], 255)
        for r in range(hc):  # the gains multiplied in (untouched pixels: 255 / 255 = 1)
            lo_c = min(srmin[2 * r], srmin[2 * r + 1]) // 2
            hi_c = min(max(srmax[2 * r], srmax[2 * r + 1]) // 2, wc - 1)
            if hi_c < lo_c:
                continue
            top, bottom = shade[2 * r], shade[2 * r + 1]
            for c in range(lo_c, hi_c + 1):
                total = np.int64(top[2 * c]) + top[2 * c + 1] + bottom[2 * c] + bottom[2 * c + 1]
                gains[r, c] = gains[r, c] * (((total + 2) >> 2) * (1.0 / 255.0))
            grmin[r], grmax[r] = min(grmin[r], lo_c), max(grmax[r], hi_c)
        rc.reset(shade, srmin, srmax, 2 * hc, 255)
    la, lb, lc, ld, le, lf = _light(fpar, ct, st, x, y, cx0, cy0)
    if segment:
        rc.draw_world(mask, hc, wc, mrmin, mrmax, uv_outline, m, cx0, cy0, 1, 1, 0)
    has_noise = fpar[F_NOISE] != 0.0
    field = noise[frame % NOISE_FIELDS]
    pick = (frame // NOISE_FIELDS) % NOISE_OFFSETS
    ny, nx = offsets[pick, 0] + cy0, offsets[pick, 1] + cx0
    # The composition and threshold (floor._threshold_moments, pixel for pixel).
    dimmest, brightest = _light_bounds(la, lb, lc, le, lf, hc, wc)
    noise_max = fpar[F_NOISE_MAX]
    clamp = dimmest < MIN_ILLUMINATION
    darkest_passing = (_PASS - noise_max) / brightest
    everywhere = FLOOR_GRAY > darkest_passing  # the bare floor may pass: every pixel
    skip = int(math.floor(darkest_passing))  # base <= skip: skipped unread (as there)
    m00, m10, m01 = _compose(
        paint, prmin, prmax, flaw, frmin, frmax, gains, grmin, grmax, mask, field,
        la, lb, lc, ld, le, lf, clamp, noise_max, skip, everywhere, any_flaw, segment,
        has_noise, hc, wc, cy0 - y0, cx0 - x0, ny, nx, CERTAIN,
    )  # fmt: skip
    rc.reset(paint, prmin, prmax, rows, FLOOR_GRAY)
    rc.reset(flaw, frmin, frmax, 2 * hc, 0)
    _reset_gains(gains, grmin, grmax, hc)
    rc.reset(mask, mrmin, mrmax, hc, 0)
    if m00 <= 0.0:
        return 0.0, math.nan, math.nan
    return m00, m10 / m00 + 0.5 + cx0, m01 / m00 + 0.5 + cy0


#: Relative margin of the certain classes of :func:`_compose` (a pixel this far from the
#: threshold cannot be moved across it by the rounding of its few operations, ~1e-16).
CERTAIN = 1e-9


@njit
def _compose(
    paint, prmin, prmax, flaw, frmin, frmax, gains, grmin, grmax, mask, field,
    la, lb, lc, ld, le, lf, clamp, noise_max, skip, everywhere, any_flaw, segment,
    has_noise, hc, wc, dr, dc, ny, nx, certain,
):  # fmt: skip
    """Moments ``(m00, m10, m01)`` of the crop's pixels (``hc`` by ``wc``; its pixel
    ``(i, j)`` is paint-canvas pixel ``(i + dr, j + dc)`` at 1x) that pass: the gray of
    :func:`amr_gym.world.floor._threshold_moments`, pixel for pixel, on the pixels it can
    count (the paint's and the flaws' touched columns, or every column ``everywhere``).

    Most pixels are decided by their base gray alone: with the row's light between
    ``lit_min`` and ``lit_max``, the noise within ``noise_max`` and the shadows' gains at
    most 1, a base at or below ``fail`` cannot pass and one at or above ``sure`` (where no
    shadow is drawn) cannot fail, both by a relative ``certain`` margin. Only the others
    (the line's edges, shadows, a light near the threshold) take the exact expression:
    the same operations as there, so the same result for every pixel.
    """
    u = np.uint64
    m00 = m10 = m01 = 0.0
    base_row = np.empty(wc, np.int32)
    where = np.empty(wc, np.int64)
    for i in range(hc):
        pr = i + dr  # the crop's row i in the paint canvas (at 1x)
        if everywhere:
            lo_c, hi_c = 0, wc - 1
        else:
            lo_c = min(prmin[2 * pr], prmin[2 * pr + 1]) // 2 - dc
            hi_c = max(prmax[2 * pr], prmax[2 * pr + 1]) // 2 - dc
            if any_flaw:
                lo_c = min(lo_c, min(frmin[2 * i], frmin[2 * i + 1]) // 2)
                hi_c = max(hi_c, max(frmax[2 * i], frmax[2 * i + 1]) // 2)
            lo_c, hi_c = max(lo_c, 0), min(hi_c, wc - 1)
        if hi_c < lo_c:
            continue
        n = u(hi_c - lo_c + 1)
        top, bottom = u(2 * pr), u(2 * pr + 1)
        p0 = u(2 * (lo_c + dc))
        for q in range(n):  # the base gray (unsigned indices: no wraparound, it vectorises)
            pc = p0 + u(2) * q
            base_row[q] = (
                np.int32(paint[top, pc]) + np.int32(paint[top, pc + u(1)])
                + np.int32(paint[bottom, pc]) + np.int32(paint[bottom, pc + u(1)]) + 2
            ) >> 2  # fmt: skip
        if any_flaw:
            ftop, fbottom, f0 = u(2 * i), u(2 * i + 1), u(2 * lo_c)
            for q in range(n):
                fc = f0 + u(2) * q
                offset = (
                    np.int32(flaw[ftop, fc]) + np.int32(flaw[ftop, fc + u(1)])
                    + np.int32(flaw[fbottom, fc]) + np.int32(flaw[fbottom, fc + u(1)]) + 2
                ) >> 2  # fmt: skip
                base_row[q] = min(base_row[q] + offset, 255)  # cv2.add saturates
        alpha, beta = _row_light(la, lb, lc, ld, le, lf, i + 0.5)
        # The row's light at its span's ends (linear along the row), clamped as there.
        end0, end1 = alpha * (lo_c + 0.5) + beta, alpha * (hi_c + 0.5) + beta
        lit_min, lit_max = min(end0, end1), max(end0, end1)
        if clamp:
            lit_min, lit_max = max(lit_min, MIN_ILLUMINATION), max(lit_max, MIN_ILLUMINATION)
        fail, sure = skip, 1 << 30  # (every base is 0 .. 255)
        if lit_max > 0.0:
            bound = (_PASS - noise_max) / lit_max * (1.0 - certain) - certain
            fail = max(fail, int(math.floor(_py_min(bound, 1e9))))
        if lit_min > 0.0:
            bound = (_PASS + noise_max) / lit_min * (1.0 + certain) + certain
            sure = max(int(math.floor(_py_min(bound, 1e9))) + 1, fail + 1)
        # Three column segments: before, under and after the shadows' columns (their
        # gains may be < 1: there no base is certain to pass).
        shade_lo, shade_hi = max(grmin[i], lo_c), min(grmax[i], hi_c)
        if shade_hi < shade_lo:
            shade_lo, shade_hi = hi_c + 1, hi_c
        ui = u(i)
        count, row, k = 0, 0, 0
        for a, z, top_sure in ((lo_c, shade_lo, sure), (shade_lo, shade_hi + 1, 1 << 30)):
            c, r, k = _classify(base_row, lo_c, a, z, fail, top_sure, mask, ui, segment, where, k)
            count, row = count + c, row + r
        c, r, k = _classify(
            base_row, lo_c, shade_hi + 1, hi_c + 1, fail, sure, mask, ui, segment, where, k
        )
        count, row = count + c, row + r
        for q in range(k):  # the undecided: the exact expression
            j = where[q]
            lit = alpha * (j + 0.5) + beta
            if clamp:
                lit = max(lit, MIN_ILLUMINATION)
            gray = base_row[u(j - lo_c)] * lit
            gray *= gains[ui, u(j)]
            if has_noise:
                gray += field[u(i + ny), u(j + nx)]
            if gray > _PASS:
                count += 1
                row += j
        m00 += count
        m10 += row
        m01 += count * i
    return m00, m10, m01


@njit(inline="always")
def _classify(base_row, lo_c, a, z, fail, sure, mask, ui, segment, where, k):
    """Columns ``a .. z - 1`` of a row (``base_row[j - lo_c]``): the count and column sum
    of those certain to pass (base at least ``sure``), the undecided (between ``fail``
    and ``sure``) appended to ``where`` from ``k``; outside ``mask`` nothing counts.
    """
    u = np.uint64
    count, row, undecided = 0, 0, 0
    if segment:
        for j in range(a, z):  # branch-free: it vectorises
            b = base_row[u(j - lo_c)]
            keep = np.int64((b > fail) & (mask[ui, u(j)] != 0))
            passes = keep * np.int64(b >= sure)
            count += passes
            row += passes * j
            undecided += keep - passes
    else:
        for j in range(a, z):
            b = base_row[u(j - lo_c)]
            passes = np.int64(b >= sure)
            count += passes
            row += passes * j
            undecided += np.int64(b > fail) - passes
    if undecided > 0:  # (rare pixels: a branch)
        for j in range(a, z):
            b = base_row[u(j - lo_c)]
            if fail < b < sure and (not segment or mask[ui, u(j)] != 0):
                where[u(k)] = j
                k += 1
    return count, row, k


@njit
def _reset_gains(gains, grmin, grmax, rows):
    for r in range(rows):
        if grmax[r] >= grmin[r]:
            gains[r, grmin[r] : grmax[r] + 1] = 1.0
        grmin[r], grmax[r] = rc.UNTOUCHED, -1
