"""A drawn floor (:class:`~amr_gym.world.disturbances.FloorDisturbances`) in the camera's
pixels: what :class:`~amr_gym.world.camera.TrackCamera` uses once a floor is set.

- The raster centroid (:meth:`FloorView.raster`): the followed line is drawn as in the
  nominal raster path, but in pieces between the paint gaps (each cut exactly at the gap's
  ends, on the line's normal); flaws and shadows are drawn on the same crop the way the
  line is (twice the resolution, averaged down: their edges are as sharp as the line's);
  the light, the noise, the threshold and the moments are one compiled pass
  (:func:`_threshold_moments`, the same operations per pixel as the numpy
  :meth:`FloorView.compose`; a test checks them pixel for pixel). When a bright flaw is
  near (or the light and noise can lift the bare floor over the threshold), only the
  pixels of the *segmentation window* count: the followed line widened by
  :data:`SEGMENTATION_MARGIN_M` on each side over the same arc-length window, so a flaw
  there passes and pulls the centroid, one farther away does not (as the other markings
  do not).
- The camera image (:meth:`FloorView.image_overlay`): every marking as before, the gaps
  painted over in the floor's gray, then the same composition over the whole image.
- Pixel noise: per frame, from fields drawn once per episode from the floor's
  ``noise_seed`` (:data:`NOISE_FIELDS` fields, each shown at one of
  :data:`NOISE_OFFSETS` offsets drawn with them): frame ``k`` always gets the same noise,
  whether or not an image is also drawn, so rendering never changes a rollout.

The fast (polygon) centroid does not see a floor: exact polygon arithmetic would need the
arrangement of overlapping shadows, the illumination's threshold line and the flaws, and
per-frame pixel noise has no polygon form at all. The env refuses the combination.

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from amr_gym.world._kernels import njit
from amr_gym.world.disturbances import MIN_ILLUMINATION, FloorDisturbances
from amr_gym.world.painted import FLOOR_GRAY, PAINT_GRAY, THRESHOLD_GRAY, SampledLine
from amr_gym.world.polygons import (
    apply_homography,
    clip_half_plane,
    fill_polygon,
    fill_polygons,
    plane_to_world,
)

#: Margin of the segmentation window on each side of the followed line, metres.
SEGMENTATION_MARGIN_M = 0.05
#: A gap is painted over (in the image) this much wider than the line on each side, m.
_GAP_OVERPAINT_M = 0.01
#: Noise fields per episode, and the number of offsets each is shown at.
NOISE_FIELDS, NOISE_OFFSETS = 2, 257
#: Extra rows and columns of a noise field (the range of its offsets).
_NOISE_PAD = 16
#: A thresholded gray is above THRESHOLD_GRAY once rounded to uint8 (round half to even).
_PASS = THRESHOLD_GRAY + 0.5
#: "None" for the compiled threshold's optional arrays (one signature each).
_EMPTY_U8 = np.zeros((0, 0), np.uint8)
_EMPTY_F32 = np.zeros((0, 0), np.float32)
_EMPTY_F64 = np.zeros((0, 0), np.float64)


def line_piece(line: SampledLine, reference, a: float, b: float, cut_a: bool, cut_b: bool):
    """``line`` (a :class:`SampledLine` along ``reference``) from arc length ``a`` to
    ``b`` as a world polygon, cut on the reference line's normal at ``a`` and at ``b``
    (where asked; else it ends at the sample at or beyond, as :meth:`SampledLine.polygon`).
    """
    poly = line.polygon(a, 0.0, b - a)  # from the sample at or before a to the one after b
    for s, sign, cut in ((a, 1.0, cut_a), (b, -1.0, cut_b)):
        if cut and len(poly) >= 3:
            x, y, h, _ = reference.sample(s)
            tx, ty = sign * math.cos(h), sign * math.sin(h)
            poly = clip_half_plane(poly, tx, ty, -(tx * x + ty * y))
    return poly


def gap_polygons(track, floor: FloorDisturbances) -> list[np.ndarray]:
    """The worn-away paint of ``floor``'s gaps as world polygons, slightly wider than the
    line (so that painting them in the floor's gray leaves no sliver of paint).
    """
    over = SampledLine(track.reference, track.line_width + 2 * _GAP_OVERPAINT_M)
    return [line_piece(over, track.reference, a, b, True, True) for a, b in floor.gaps]


class FloorView:
    """The drawn ``floor`` as seen by ``camera`` (a :class:`TrackCamera`).

    Args:
        camera: the camera.
        floor: the drawn floor (not empty).
        supersample: the camera's raster supersampling (``camera.RASTER_SUPERSAMPLE``).
        pad: pixels the raster crop may reach beyond the image (``camera._RASTER_PAD``).
        bottom_edge: index of the footprint's near edge in its half-planes.
    """

    def __init__(
        self, camera, floor: FloorDisturbances, supersample: int, pad: int, bottom_edge: int
    ) -> None:
        self._k, self._pad, self._bottom_edge = supersample, pad, bottom_edge
        self.camera = camera
        self.floor = floor
        width = camera.track.line_width
        self.window = SampledLine(camera.track.reference, width + 2 * SEGMENTATION_MARGIN_M)
        self.gap_polygons = gap_polygons(camera.track, floor)
        patches = list(floor.shadows) + list(floor.flaws)
        self._polygons = [p.polygon for p in patches]
        self._patches = patches
        boxes = [np.r_[q.min(axis=0), q.max(axis=0)] for q in self._polygons + self.gap_polygons]
        self._boxes = np.array(boxes).reshape(-1, 4)
        self._plane = floor.illumination_plane()
        inverse = np.linalg.inv(camera.homography)  # pixels -> robot
        # Without roll the depth does not vary along an image row: the entry is zero up to
        # the rounding of the inversion (drawn cameras give ~1e-19), and is taken as zero.
        if abs(inverse[2, 0]) > 1e-12 * np.abs(inverse[2]).max():
            raise NotImplementedError("a camera with roll: the light is not linear in a row")
        inverse[2, 0] = 0.0
        self._camera_inverse = inverse.tolist()
        self._uniform_light = floor.gradient == (0.0, 0.0)
        self._noise: np.ndarray | None = None
        if floor.noise_std > 0.0:
            rng = np.random.default_rng(floor.noise_seed)
            h, w = camera.params.height_px + _NOISE_PAD, camera.params.width_px + _NOISE_PAD
            fields = rng.standard_normal((NOISE_FIELDS, h, w), dtype=np.float32)
            self._noise = fields * np.float32(floor.noise_std)
            self._offsets = rng.integers(0, _NOISE_PAD + 1, (NOISE_OFFSETS, 2))
        #: Whether the bare floor can pass the threshold somewhere the robot can look
        #: (strong light, noise): then the raster path needs its segmentation mask even
        #: where no flaw is near.
        reach = float(np.max(np.hypot(*(camera.track.reference.xy - floor.origin).T))) + 1.0
        light = floor.illumination * (1.0 + math.hypot(*floor.gradient) * reach)
        self._noise_max = 0.0 if self._noise is None else float(np.abs(self._noise).max())
        self._bright_floor = light * FLOOR_GRAY + self._noise_max > _PASS

    # ----------------------------------------------------------------------------------
    def _near(self, pose, corners=None) -> tuple[list, list, list]:
        """The shadows, flaws and gap polygons whose bounding boxes meet the footprint's
        (``corners``: the footprint's world corners, from :meth:`TrackCamera.view`).
        """
        if corners is None:
            corners = self.camera.view(pose)[0]
        xs, ys = [c[0] for c in corners], [c[1] for c in corners]
        b = self._boxes
        hit = (b[:, 0] <= max(xs)) & (b[:, 2] >= min(xs)) & (b[:, 1] <= max(ys))
        hit &= b[:, 3] >= min(ys)
        shadows, flaws, gaps = [], [], []
        n = len(self._patches)
        for k in np.flatnonzero(hit).tolist():
            if k >= n:
                gaps.append(self.gap_polygons[k - n])
            elif self._patches[k].kind == "shadow":
                shadows.append(k)
            else:
                flaws.append(k)
        return shadows, flaws, gaps

    # ----------------------------------------------------------------------------------
    def modulation(self, base: np.ndarray, pose, hom: np.ndarray, origin, scale, near):
        """What this floor does to ``base``, a uint8 crop of the image whose pixel
        ``(0, 0)`` is image pixel ``origin`` (at ``scale`` times the camera's resolution;
        ``hom`` maps world floor points to camera pixels): ``base`` with the flaws added
        (saturating at 255), the product of the shadows' gains (float64, or None) and the
        light's coefficients ``(a, b, c, d, e, f)``: at crop pixel centre ``(u, v)`` the
        light is ``(a u + b v + c) / (d u + e v + f)``, at least :data:`MIN_ILLUMINATION`.
        """
        h, w = base.shape
        x0, y0 = origin
        shadows, flaws, _ = near
        to_crop = np.array([[scale[0], 0.0, -x0], [0.0, scale[1], -y0], [0.0, 0.0, 1.0]]) @ hom
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        front = plane_to_world(self.camera.near_plane, ct, st, pose.x, pose.y)
        if flaws:
            polys = [clip_half_plane(self._polygons[k], *front) for k in flaws]
            values = [int(round(self._patches[k].offset)) for k in flaws]
            offset = _coverage((h, w), self._k, to_crop, polys, values, 0)
            if offset is not None:
                base = cv2.add(base, offset)  # saturates at 255
        gains = None
        for k in shadows:
            poly = clip_half_plane(self._polygons[k], *front)
            value = int(round(255.0 * self._patches[k].gain))
            gain = _coverage((h, w), self._k, to_crop, [poly], [value], 255)
            if gain is not None:
                gain = gain * (1.0 / 255.0)
                gains = gain if gains is None else gains * gain
        return base, gains, self._light(pose, origin, scale)

    def compose(self, base: np.ndarray, pose, hom: np.ndarray, origin, scale, frame, near):
        """The disturbed gray levels (float64, before rounding) of ``base`` (see
        :meth:`modulation`), noise of ``frame`` included: the numpy reference of the
        compiled threshold (:func:`_threshold_moments`), and the image's path.
        """
        base, gains, (a, b, c, _, e, f) = self.modulation(base, pose, hom, origin, scale, near)
        h, w = base.shape
        v = np.arange(h) + 0.5
        den = e * v + f
        alpha, beta = (a / den)[:, None], ((b * v + c) / den)[:, None]  # as _row_light
        light = np.maximum(alpha * (np.arange(w) + 0.5) + beta, MIN_ILLUMINATION)
        gray = base * light
        if gains is not None:
            gray *= gains
        if self._noise is not None:
            gray += self._noise_crop(frame, origin[0], origin[1], h, w)
        return gray

    def _light(self, pose, origin, scale) -> tuple[float, ...]:
        """The light's coefficients on a crop (see :meth:`modulation`)."""
        if self._uniform_light:
            return 0.0, 0.0, self.floor.illumination, 0.0, 0.0, 1.0
        p, q, r = self._plane
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        # The light as a plane in the robot frame, then in camera pixels, then in the crop.
        robot = (p * ct + q * st, q * ct - p * st, p * pose.x + q * pose.y + r)
        inverse = self._camera_inverse
        num = [sum(robot[i] * inverse[i][j] for i in range(3)) for j in range(3)]
        out = []
        for n0, n1, n2 in (num, inverse[2]):
            out += [n0 / scale[0], n1 / scale[1]]
            out.append(n0 * origin[0] / scale[0] + n1 * origin[1] / scale[1] + n2)
        return tuple(out)

    def _noise_field(self, frame: int) -> tuple[np.ndarray, int, int]:
        """The noise field of ``frame`` and its offset: image pixel ``(v, u)`` gets
        ``field[v + oy, u + ox]``.
        """
        oy, ox = self._offsets[(frame // NOISE_FIELDS) % NOISE_OFFSETS]
        assert self._noise is not None  # a floor with noise has its fields
        return self._noise[frame % NOISE_FIELDS], int(oy), int(ox)

    def _noise_crop(self, frame: int, x0: int, y0: int, h: int, w: int) -> np.ndarray:
        field, oy, ox = self._noise_field(frame)
        y0, x0 = y0 + oy, x0 + ox
        if y0 + h <= field.shape[0] and x0 + w <= field.shape[1]:
            return field[y0 : y0 + h, x0 : x0 + w]
        # A crop larger than the camera's image (an image drawn above its resolution):
        # noise of its own, still a function of the seed and the frame only.
        rng = np.random.default_rng([self.floor.noise_seed, frame])
        return rng.standard_normal((h, w), dtype=np.float32) * np.float32(self.floor.noise_std)

    # ----------------------------------------------------------------------------------
    def image_overlay(self, gray: np.ndarray, pose, hom: np.ndarray, scale, frame: int):
        """The camera image ``gray`` (uint8, every marking drawn) on this floor: gaps
        painted over, then :meth:`compose`; a new uint8 image.
        """
        near = self._near(pose)
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        front = plane_to_world(self.camera.near_plane, ct, st, pose.x, pose.y)
        to_image = np.diag([scale[0], scale[1], 1.0]) @ hom
        fill_polygons(gray, near[2], front, to_image, (1.0, 1.0), FLOOR_GRAY)
        # :meth:`compose`, rounded and clipped to uint8, pixel by pixel (_composed_image).
        base, gains, (a, b, c, _, e, f) = self.modulation(gray, pose, hom, (0, 0), scale, near)
        h, w = base.shape
        noise = _NO_NOISE if self._noise is None else self._noise_crop(frame, 0, 0, h, w)
        return _composed_image(
            base, _NO_GAINS if gains is None else np.ascontiguousarray(gains),
            np.ascontiguousarray(noise), a, b, c, e, f, MIN_ILLUMINATION,
        )  # fmt: skip

    def raster(self, pose, s: float, frame: int) -> tuple[float, float, float]:
        """The raster centroid on this floor (area, u, v); see the module docstring."""
        cam = self.camera
        corners, planes, hom = cam.view(pose)
        lo, hi = cam.arc_window(pose, s, corners)
        bottom = planes[self._bottom_edge]
        near = self._near(pose, corners)
        # Bright pixels off the paint (a flaw near, or a floor that can pass): the crop
        # covers the segmentation window, and only its pixels count. Else the paint is
        # all there is, and the crop is the line's, as on the nominal floor.
        segment = bool(near[1]) or self._bright_floor
        outline = (self.window if segment else cam.line).polygon(s, s - lo, hi - s)
        outline = clip_half_plane(outline, *bottom)
        if len(outline) < 3:
            return 0.0, math.nan, math.nan
        uv_outline = apply_homography(hom, outline)
        w, h, pad = cam.params.width_px, cam.params.height_px, self._pad
        x0 = min(max(int(math.floor(uv_outline[:, 0].min())) - 1, -pad), w)
        x1 = min(max(int(math.ceil(uv_outline[:, 0].max())) + 1, 0), w + pad)
        y0 = min(max(int(math.floor(uv_outline[:, 1].min())) - 1, -pad), h)
        y1 = min(max(int(math.ceil(uv_outline[:, 1].max())) + 1, 0), h + pad)
        if x1 <= max(x0, 0) or y1 <= max(y0, 0):
            return 0.0, math.nan, math.nan
        k = self._k
        canvas = np.full(((y1 - y0) * k, (x1 - x0) * k), FLOOR_GRAY, np.uint8)
        pieces = self._paint_pieces(lo, hi)
        if not segment and pieces == [(lo, hi, False, False)]:
            polys = [outline]  # no gap in view: the paint is the outline
        else:
            polys = [
                clip_half_plane(line_piece(cam.line, cam.track.reference, *piece), *bottom)
                for piece in pieces
            ]
        for poly in polys:
            if len(poly) >= 3:
                uv = (apply_homography(hom, poly) - (x0, y0)) * k
                _fill(canvas, uv, PAINT_GRAY, FLOOR_GRAY)
        if k > 1:
            canvas = cv2.resize(canvas, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        cx0, cy0 = max(x0, 0), max(y0, 0)
        base = canvas[cy0 - y0 : min(y1, h) - y0, cx0 - x0 : min(x1, w) - x0]
        if base.size == 0:  # the window lies just outside the image
            return 0.0, math.nan, math.nan
        base, gains, light = self.modulation(base, pose, hom, (cx0, cy0), (1.0, 1.0), near)
        mask = _EMPTY_U8
        if segment:
            mask = np.zeros(base.shape, np.uint8)
            _fill(mask, uv_outline - (cx0, cy0), 1, 0)
        noise, ny, nx = _EMPTY_F32, 0, 0
        if self._noise is not None:
            noise, ny, nx = self._noise_field(frame)
        m00, m10, m01 = _threshold_moments(
            base,
            _EMPTY_F64 if gains is None else gains,
            light,
            *_light_bounds(light, *base.shape),
            noise,
            ny + cy0,
            nx + cx0,
            mask,
            _PASS,
            self._noise_max,
        )
        if m00 <= 0.0:
            return 0.0, math.nan, math.nan
        return m00, m10 / m00 + 0.5 + cx0, m01 / m00 + 0.5 + cy0

    def _paint_pieces(self, lo: float, hi: float) -> list[tuple[float, float, bool, bool]]:
        """The arc-length pieces of the followed line in ``[lo, hi]`` between the gaps:
        ``(a, b, cut at a, cut at b)``.
        """
        pieces, start, cut = [], lo, False
        for a, b in self.floor.gaps_between(lo, hi):
            if a > start:
                pieces.append((start, a, cut, True))
            start, cut = max(start, b), True
        if hi > start:
            pieces.append((start, hi, cut, False))
        return pieces


def _fill(canvas: np.ndarray, uv: np.ndarray, value: int, background: int) -> None:
    """:func:`~amr_gym.world.polygons.fill_polygon` with ``erase_outline``, without its
    guard-band clipping when every vertex lies inside the band already (then the same
    pixels; the common case here, a few calls a frame cheaper).
    """
    h, w = canvas.shape
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    if lo[0] < -w or lo[1] < -h or hi[0] > 2 * w or hi[1] > 2 * h:
        fill_polygon(canvas, uv, value, erase_outline=True, background=background)
        return
    pts = np.round((uv - 0.5) * 256.0).astype(np.int32)
    cv2.fillPoly(canvas, [pts], int(value), cv2.LINE_8, 8)
    cv2.polylines(canvas, [pts], True, int(background), 1, cv2.LINE_8, 8)


#: :func:`_composed_image`'s "no shadow gains" and "no noise".
_NO_GAINS = np.empty((0, 0))
_NO_NOISE = np.empty((0, 0), np.float32)


@njit
def _composed_image(base, gains, noise, a, b, c, e, f, lowest):
    """``np.clip(np.rint(compose(...)), 0, 255).astype(np.uint8)`` of a whole image (crop
    origin ``(0, 0)``) from :meth:`FloorView.modulation`'s ``base``, ``gains`` (an empty
    array: none) and light ``(a, b, c, e, f)``, and the frame's ``noise`` (empty: none):
    the same operations pixel by pixel (no fused multiply-adds), so the same bytes
    (``tests/test_image_kernels.py``).
    """
    h, w = base.shape
    out = np.empty((h, w), np.uint8)
    shaded, noisy = gains.shape[0] > 0, noise.shape[0] > 0
    for r in range(h):
        v = r + 0.5
        den = e * v + f
        alpha, beta = a / den, (b * v + c) / den
        for k in range(w):
            light = alpha * (k + 0.5) + beta
            if light < lowest:  # np.maximum (a NaN stays NaN)
                light = lowest
            g = base[r, k] * light
            if shaded:
                g = g * gains[r, k]
            if noisy:
                g = g + np.float64(noise[r, k])
            g = np.rint(g)
            out[r, k] = 0 if g < 0.0 else (255 if g > 255.0 else np.uint8(g))
    return out


def _coverage(shape, k: int, hom, polygons, values, background: int) -> np.ndarray | None:
    """A uint8 crop of ``shape``: ``background``, with the world ``polygons`` (through
    ``hom``) filled with ``values``, anti-aliased the way the raster path draws the line
    (at ``k`` times the resolution, pixels whose centres are inside,
    averaged down); None if no polygon reaches the crop.
    """
    h, w = shape
    canvas = None
    for poly, value in zip(polygons, values, strict=True):
        if len(poly) < 3:
            continue
        if canvas is None:
            canvas = np.full((h * k, w * k), background, np.uint8)
        _fill(canvas, apply_homography(hom, poly) * k, value, background)
    if canvas is None or k == 1:
        return canvas
    return cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA)


def _light_bounds(light: tuple[float, ...], h: int, w: int) -> tuple[float, float]:
    """The dimmest and brightest light on an (h, w) crop: at its corners (the light is
    linear along a row and monotone down a column).
    """
    a, b, c, _, e, f = light
    values = []
    for v in (0.5, h - 0.5):
        den = e * v + f
        values += [(a * u + b * v + c) / den for u in (0.5, w - 0.5)]
    return min(values), max(max(values), MIN_ILLUMINATION)  # as clamped


@njit
def _threshold_moments(
    base, gains, light, dimmest, brightest, noise, ny, nx, mask, threshold, noise_max
) -> tuple[float, float, float]:
    """Moments ``(m00, m10, m01)`` (pixel indices, not centres) of the pixels of ``base``
    whose disturbed gray passes ``threshold``: :meth:`FloorView.compose`'s gray (float64,
    the same operations per pixel, :func:`_row_light`) thresholded in one pass, keeping only
    ``mask``'s pixels; an empty ``gains``, ``noise`` or ``mask`` stands for none.

    ``dimmest`` and ``brightest`` bound the crop's light, ``noise_max`` the noise: a
    pixel whose base cannot pass even at the brightest is skipped unread (most of the
    floor), and the light is clamped to :data:`MIN_ILLUMINATION` only where it can fall
    below.
    """
    h, w = base.shape
    a, b, c, d, e, f = light
    has_gains, has_noise, has_mask = gains.size > 0, noise.size > 0, mask.size > 0
    clamp = dimmest < MIN_ILLUMINATION
    darkest_passing = (threshold - noise_max) / brightest
    m00 = m10 = m01 = 0.0
    for i in range(h):
        alpha, beta = _row_light(a, b, c, d, e, f, i + 0.5)
        row = 0.0
        count = 0
        for j in range(w):
            if base[i, j] <= darkest_passing or (has_mask and mask[i, j] == 0):
                continue
            lit = alpha * (j + 0.5) + beta
            if clamp:
                lit = max(lit, MIN_ILLUMINATION)
            gray = base[i, j] * lit
            if has_gains:
                gray *= gains[i, j]
            if has_noise:
                gray += noise[i + ny, j + nx]
            if gray > threshold:
                count += 1
                row += j
        m00 += count
        m10 += row
        m01 += count * i
    return m00, m10, m01


@njit
def _row_light(a, b, c, d, e, f, v) -> tuple[float, float]:
    """The light along image row ``v``, ``alpha u + beta``: exact for a camera without
    roll (``d = 0``, the depth constant along a row); with ``d != 0`` the light is not
    linear in ``u`` and the callers refuse it.
    """
    den = e * v + f
    return a / den, (b * v + c) / den
