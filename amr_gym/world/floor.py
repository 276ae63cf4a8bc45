"""A drawn floor (:class:`~amr_gym.world.disturbances.FloorDisturbances`) in the camera's
pixels: what :class:`~amr_gym.world.camera.TrackCamera` uses once a floor is set.

- The raster centroid (:meth:`FloorView.raster`): the followed line is drawn as in the
  nominal raster path, but in pieces between the paint gaps (each cut exactly at the gap's
  ends, on the line's normal); flaws, shadows, illumination and noise are composed on the
  same crop (:meth:`FloorView.compose`); the thresholded pixels are kept inside the
  *segmentation window*, the followed line widened by :data:`SEGMENTATION_MARGIN_M` on each
  side over the same arc-length window: a bright flaw there passes and pulls the centroid,
  one farther away does not (as the other markings do not).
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

from amr_gym.world.camera import (
    _BOTTOM_EDGE,
    _RASTER_PAD,
    FLOOR_GRAY,
    PAINT_GRAY,
    RASTER_SUPERSAMPLE,
    THRESHOLD_GRAY,
)
from amr_gym.world.disturbances import MIN_ILLUMINATION, FloorDisturbances
from amr_gym.world.painted import SampledLine
from amr_gym.world.polygons import (
    apply_homography,
    clip_half_plane,
    fill_polygon,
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


def line_piece(line: SampledLine, reference, a: float, b: float, cut_a: bool, cut_b: bool):
    """``line`` (a :class:`SampledLine` along ``reference``) from arc length ``a`` to
    ``b`` as a world polygon, cut on the reference line's normal at ``a`` and at ``b``
    (where asked; else it ends at the sample beyond).
    """
    ds = line.ds
    poly = line.polygon(a, ds, b - a + ds)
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
    """

    def __init__(self, camera, floor: FloorDisturbances) -> None:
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
        self._uniform_light = floor.gradient == (0.0, 0.0)
        self._noise = None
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
        noise = 0.0 if self._noise is None else float(self._noise.max())
        self._bright_floor = light * FLOOR_GRAY + noise > _PASS

    # ----------------------------------------------------------------------------------
    def _near(self, pose) -> tuple[list, list, list]:
        """The shadows, flaws and gap polygons whose bounding boxes meet the footprint's."""
        fp = self.camera.footprint_world(pose)
        lo, hi = fp.min(axis=0), fp.max(axis=0)
        b = self._boxes
        hit = (b[:, 0] <= hi[0]) & (b[:, 2] >= lo[0]) & (b[:, 1] <= hi[1]) & (b[:, 3] >= lo[1])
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
    def compose(
        self, base: np.ndarray, pose, hom: np.ndarray, origin, scale, frame: int, near=None
    ) -> np.ndarray:
        """The disturbed gray levels (float32, before rounding) of ``base``, a uint8 crop
        of the image whose pixel ``(0, 0)`` is image pixel ``origin`` (at ``scale`` times
        the camera's resolution); ``hom`` maps world floor points to camera pixels.
        """
        h, w = base.shape
        x0, y0 = origin
        shadows, flaws, _ = self._near(pose) if near is None else near
        to_crop = np.array([[scale[0], 0.0, -x0], [0.0, scale[1], -y0], [0.0, 0.0, 1.0]]) @ hom
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        front = plane_to_world(self.camera.near_plane, ct, st, pose.x, pose.y)
        if flaws:
            polys = [clip_half_plane(self._polygons[k], *front) for k in flaws]
            values = [int(round(self._patches[k].offset)) for k in flaws]
            offset = _coverage((h, w), to_crop, polys, values, 0)
            if offset is not None:
                base = cv2.add(base, offset)  # saturates at 255
        factor = self._light(to_crop, h, w)  # the light, times each shadow's gain
        for k in shadows:
            poly = clip_half_plane(self._polygons[k], *front)
            value = int(round(255.0 * self._patches[k].gain))
            gain = _coverage((h, w), to_crop, [poly], [value], 255)
            if gain is not None:
                factor = (factor * np.float32(1.0 / 255.0)) * gain
        gray = base.astype(np.float32)
        gray *= factor
        if self._noise is not None:
            gray += self._noise_crop(frame, x0, y0, h, w)
        return gray

    def _light(self, to_crop: np.ndarray, h: int, w: int):
        """The illumination at the crop's pixel centres (a float32 scalar if uniform)."""
        if self._uniform_light:
            return np.float32(self.floor.illumination)
        back = np.linalg.inv(to_crop)  # crop pixel (u, v, 1) -> world (x w, y w, w)
        a, b, c = np.array(self._plane) @ back
        d, e, f = back[2]
        u = np.arange(w) + 0.5
        v = np.arange(h) + 0.5
        if d == 0.0:  # no roll: the depth depends on the row only (always, for this camera)
            # light = (a u + b v + c) / (e v + f): per row, linear in u; one small product.
            den = e * v + f
            rows = np.column_stack([a / den, (b * v + c) / den]).astype(np.float32)
            light = rows @ np.vstack([u, np.ones(w)]).astype(np.float32)
        else:
            light = ((a * u + (b * v + c)[:, None]) / (d * u + (e * v + f)[:, None])).astype(
                np.float32
            )
        corners = light[[0, 0, -1, -1], [0, -1, 0, -1]]  # the extremes (monotone in u, v)
        if corners.min() < MIN_ILLUMINATION:
            np.maximum(light, np.float32(MIN_ILLUMINATION), out=light)
        return light

    def _noise_crop(self, frame: int, x0: int, y0: int, h: int, w: int) -> np.ndarray:
        oy, ox = self._offsets[(frame // NOISE_FIELDS) % NOISE_OFFSETS]
        field = self._noise[frame % NOISE_FIELDS]
        y0, x0 = y0 + int(oy), x0 + int(ox)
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
        for poly in near[2]:
            poly = clip_half_plane(poly, *front)
            if len(poly) >= 3:
                fill_polygon(gray, apply_homography(to_image, poly), FLOOR_GRAY, antialias=True)
        out = self.compose(gray, pose, hom, (0, 0), scale, frame, near)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    def raster(self, pose, s: float, frame: int) -> tuple[float, float, float]:
        """The raster centroid on this floor (area, u, v); see the module docstring."""
        cam = self.camera
        corners, planes, hom = cam.view(pose)
        lo, hi = cam.arc_window(pose, s, corners)
        bottom = planes[_BOTTOM_EDGE]
        window = clip_half_plane(self.window.polygon(s, s - lo, hi - s), *bottom)
        if len(window) < 3:
            return 0.0, math.nan, math.nan
        uv_window = apply_homography(hom, window)
        w, h, pad = cam.params.width_px, cam.params.height_px, _RASTER_PAD
        x0 = min(max(int(math.floor(uv_window[:, 0].min())) - 1, -pad), w)
        x1 = min(max(int(math.ceil(uv_window[:, 0].max())) + 1, 0), w + pad)
        y0 = min(max(int(math.floor(uv_window[:, 1].min())) - 1, -pad), h)
        y1 = min(max(int(math.ceil(uv_window[:, 1].max())) + 1, 0), h + pad)
        if x1 <= max(x0, 0) or y1 <= max(y0, 0):
            return 0.0, math.nan, math.nan
        k = RASTER_SUPERSAMPLE
        canvas = np.full(((y1 - y0) * k, (x1 - x0) * k), FLOOR_GRAY, np.uint8)
        for a, b, cut_a, cut_b in self._paint_pieces(lo, hi):
            poly = line_piece(cam.line, cam.track.reference, a, b, cut_a, cut_b)
            poly = clip_half_plane(poly, *bottom)
            if len(poly) >= 3:
                uv = (apply_homography(hom, poly) - (x0, y0)) * k
                fill_polygon(canvas, uv, PAINT_GRAY, erase_outline=True, background=FLOOR_GRAY)
        if k > 1:
            canvas = cv2.resize(canvas, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        cx0, cy0 = max(x0, 0), max(y0, 0)
        base = canvas[cy0 - y0 : min(y1, h) - y0, cx0 - x0 : min(x1, w) - x0]
        if base.size == 0:  # the window lies just outside the image
            return 0.0, math.nan, math.nan
        near = self._near(pose)
        gray = self.compose(base, pose, hom, (cx0, cy0), (1.0, 1.0), frame, near)
        binary = (gray > _PASS).view(np.uint8)
        if near[1] or self._bright_floor:
            # Bright pixels off the paint exist: keep those of the segmentation window.
            mask = np.zeros(base.shape, np.uint8)
            fill_polygon(mask, uv_window - (cx0, cy0), 1, erase_outline=True, background=0)
            binary &= mask
        area, cu, cv = _moments(binary)
        return area, cu + cx0, cv + cy0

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


def _coverage(shape, hom, polygons, values, background: int) -> np.ndarray | None:
    """A uint8 crop of ``shape``: ``background``, with the world ``polygons`` (through
    ``hom``) filled with ``values``, anti-aliased the way the raster path draws the line
    (at :data:`RASTER_SUPERSAMPLE` times the resolution, pixels whose centres are inside,
    averaged down); None if no polygon reaches the crop.
    """
    h, w = shape
    k = RASTER_SUPERSAMPLE
    canvas = None
    for poly, value in zip(polygons, values, strict=True):
        if len(poly) < 3:
            continue
        if canvas is None:
            canvas = np.full((h * k, w * k), background, np.uint8)
        uv = apply_homography(hom, poly) * k
        fill_polygon(canvas, uv, value, erase_outline=True, background=background)
    if canvas is None or k == 1:
        return canvas
    return cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA)


def _moments(binary: np.ndarray) -> tuple[float, float, float]:
    """:func:`~amr_gym.world.polygons.binary_moments` from the row and column sums (the
    same integers, so the same floats; several times cheaper than ``cv2.moments``, which
    also takes every moment up to the third order).
    """
    cols = cv2.reduce(binary, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
    area = float(cols.sum())
    if area <= 0.0:
        return 0.0, math.nan, math.nan
    rows = cv2.reduce(binary, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
    m10 = float(cols @ np.arange(len(cols), dtype=np.float64))
    m01 = float(rows @ np.arange(len(rows), dtype=np.float64))
    return area, m10 / area + 0.5, m01 / area + 0.5
