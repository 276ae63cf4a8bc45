"""The robot's camera: a pinhole webcam looking down at the floor ahead, and the centroid
of the followed line the way the paper's image-processing block measures it (Fig. 9).

Frames and conventions:

- Robot frame: origin at the middle of the wheel axle, ``X`` forward, ``Y`` left, on the
  floor (metres).
- Image: ``u`` to the right (0 .. 320), ``v`` down (0 .. 240), continuous pixel
  coordinates with the corner convention: pixel column ``j`` covers ``[j, j + 1)``, so the
  image centre is ``u = 160`` (the paper's reference, Fig. 11).
- Sign convention: the camera looks forward, so a line to the robot's right appears right
  of the centre (``u > 160``). A robot shifted left of the line, or turned left of it, sees
  the centroid move right (it grows); positive ``dV`` turns the robot left, so it raises
  the centroid, as on the identified plant.

The floor-to-image map is a homography: straight edges of a painted polygon stay straight
in the image. Hence the fast, exact path: the followed line near the robot is one polygon
(its two edges resampled every :data:`LINE_SAMPLE_SPACING_M`, over the arc-length window
the footprint can reach), clipped on the floor to the footprint (the image rectangle seen
through the homography), projected, and its area moments taken with the shoelace formula;
all of it in one compiled call per frame (:func:`amr_gym.world._kernels.line_centroid`; the
tests check it against the numpy steps, :func:`clip_half_plane`, which the raster path and
the image use too, and :func:`polygon_moments`). The raster path cuts the same polygon
only below the image's bottom row (the floor just in front of the robot), draws it with
OpenCV into a grayscale image (OpenCV clips to the image; drawn at
:data:`RASTER_SUPERSAMPLE` times the resolution and averaged down), thresholds it and
takes ``cv2.moments`` of the binary image, which is what the paper's Simulink block does
(threshold, then centre of mass). The two agree within a pixel (tests); the fast one is
the default.

Segmentation (which bright pixels are "the line"). The paper's block thresholds the image
and takes the centre of mass of what remains; it never says how the other markings are
kept out. Here the centroid is taken of the *followed line's pixels only*: the part of the
reference line within an arc-length window around the robot's foot point (see
:meth:`TrackCamera.measure`). The zebra crossing, the centre dashes, the other limit line
and the branch of the reference line that crosses at the figure-8's centre can all be in
the camera image (``obs_mode="image"`` shows them) but never bias the centroid: an
idealised segmentation, as if the processing tracked the one line it follows. The naive
alternative, ``method="threshold"``, thresholds the full camera image and takes the centre
of mass of every bright pixel: with it the zebra crossing and the crossing lines pull the
centroid away (a disturbance the real robot may have seen; an experiment, not the
default).

Disturbances (:mod:`amr_gym.world.disturbances`, opt-in): :meth:`TrackCamera.set_floor`
puts shadows, bright flaws, worn paint, illumination and pixel noise on the floor; the
raster and threshold centroids and the image see them (:mod:`amr_gym.world.floor`), the fast
centroid does not (it stays the polygon moments of the painted line). Without a floor, or
with an empty one, every path is unchanged bit for bit.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
import weakref

import cv2
import numpy as np

from amr_gym.world import _kernels
from amr_gym.world.floor import FloorView
from amr_gym.world.geometry import Pose
from amr_gym.world.optics import (  # noqa: F401  (re-exported: their home was this module)
    MAX_IMAGE_SIZE_PX,
    NEAR_DEPTH_M,
    CameraParameters,
    LineMeasurement,
)
from amr_gym.world.painted import (
    FLOOR_GRAY,  # noqa: F401  (the gray levels, defined with the paint; re-exported)
    PAINT_GRAY,
    THRESHOLD_GRAY,
    MarkingIndex,
    SampledLine,
)
from amr_gym.world.polygons import (
    apply_homography,
    binary_moments,
    clip_half_plane,
    fill_polygon,
    fill_polygons,
    inner_half_planes,
    plane_to_world,
)
from amr_gym.world.track import Track

#: The raster path draws at this multiple of the camera's resolution and averages down
#: (OpenCV fills polygons at whole-pixel precision; at 2x the drawn image's edges are
#: within half a camera pixel, and the threshold keeps a pixel when paint covers half).
RASTER_SUPERSAMPLE = 2
#: Pixels drawn beyond the image on each side by the raster path (see ``_raster``).
_RASTER_PAD = 2
#: Index, in the footprint's half-planes, of its near edge (the image's bottom row).
_BOTTOM_EDGE = 2
#: Centroid methods of :meth:`TrackCamera.measure`.
METHODS: tuple[str, ...] = ("fast", "raster", "threshold")
#: Each track's per-track work (:func:`_track_work`), kept while the track lives.
_TRACK_WORK: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _track_work(track: Track) -> tuple[SampledLine, list, MarkingIndex, float]:
    """``track``'s resampled line, that line's frames as a list, its marking grid and its
    largest curvature, built once per track and shared by all its cameras: a track is
    immutable, and none of it depends on the camera. A leaderboard builds a camera of
    every task's track for each entry (this was about 10 ms of each), a drawn world one
    per episode (:meth:`TrackCamera.with_params`).
    """
    work = _TRACK_WORK.get(track)
    if work is None:
        line = SampledLine(track.reference, track.line_width)
        markings = MarkingIndex(track.markings())
        work = (line, line.frames.tolist(), markings, track.max_abs_curvature)
        _TRACK_WORK[track] = work
    return work


class TrackCamera:
    """The camera of :class:`CameraParameters` on a robot driving ``track``.

    Everything per track is precomputed: the followed line's edges resampled every
    :data:`LINE_SAMPLE_SPACING_M` (indexed by arc length, so a frame takes a window of
    them in O(1)), and a uniform grid of :data:`GRID_CELL_M` over every painted marking (so
    drawing the camera image looks only at the markings near the footprint), once per
    track and shared by all its cameras. The work of a frame does not depend on how many
    points the track has.

    The fast centroid repeats :meth:`view`, :meth:`arc_window` and :meth:`line_polygon`
    inside its compiled kernel (:func:`amr_gym.world._kernels.line_centroid`): a change to one
    of them belongs in both (``tests/test_kernels.py`` compares the two).

    Args:
        track: the track.
        params: the camera.
    """

    def __init__(self, track: Track, params: CameraParameters | None = None) -> None:
        self.track = track
        self.line, self._frames, self.markings, self._max_curvature = _track_work(track)
        line = self.line
        self._closed, self._s0, self._ds, self._n = line.closed, line.s0, line.ds, line.n
        self._set_params(params or CameraParameters())

    def _set_params(self, params: CameraParameters) -> None:
        """Everything that depends on the camera's parameters (not on the track)."""
        self.params = params
        self.homography = self.params.homography
        self.footprint = self.params.footprint
        self.near_plane = self.params.near_plane
        self.footprint_radius = float(np.max(np.hypot(*self.footprint.T)))
        self._footprint_planes = inner_half_planes(self.footprint)
        line = self.line
        self._footprint_list = [tuple(map(float, p)) for p in self.footprint]
        # The arguments of the compiled fast path (amr_gym.world._kernels.line_centroid) that
        # do not change from frame to frame.
        self._kernel_args = (
            np.column_stack([line.left, line.right]),
            line.frames,
            self._closed,
            float(self._s0),
            float(self._ds),
            np.ascontiguousarray(self.footprint, dtype=np.float64),
            np.array(self._footprint_planes, dtype=np.float64),
            np.ascontiguousarray(self.homography, dtype=np.float64),
            float(self._max_curvature),
            0.1 + self.track.line_width,
            self.footprint_radius,
        )
        self._floor = None  # a FloorView once a disturbed floor is set (set_floor)
        self._floor_pending = None  # a floor set but not needed yet (see _floor_view)

    def set_floor(self, floor) -> None:
        """The floor's disturbances from now on (a
        :class:`~amr_gym.world.disturbances.FloorDisturbances`), or None for the nominal
        floor; an empty floor is the nominal one (every path unchanged, bit for bit).

        The raster and threshold centroids and the image see the floor
        (:mod:`amr_gym.world.floor`); the fast centroid does not (polygon moments of the
        painted line only).
        """
        self._floor = None
        self._floor_pending = None if floor is None or floor.empty else floor

    def _floor_view(self):
        """The :class:`~amr_gym.world.floor.FloorView` of the floor set, built on the first
        frame that needs it (the fast centroid never does, so a floor costs it nothing).
        """
        if self._floor is None and self._floor_pending is not None:
            self._floor = FloorView(
                self, self._floor_pending, RASTER_SUPERSAMPLE, _RASTER_PAD, _BOTTOM_EDGE
            )
        return self._floor

    @property
    def floor(self):
        """The floor's disturbances in effect (None: the nominal floor)."""
        return self._floor_pending

    def with_params(self, params: CameraParameters) -> TrackCamera:
        """``TrackCamera(self.track, params)``: the camera ``params`` on the same track,
        sharing its per-track work (the resampled line and the marking grid, built once
        per track): cheap enough for a robot drawn per episode.
        """
        return TrackCamera(self.track, params)

    # ----------------------------------------------------------------------------------
    # geometry
    def to_robot(self, pose: Pose, xy: np.ndarray) -> np.ndarray:
        """World points (K, 2) into the robot frame of ``pose``."""
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        return (xy - (pose.x, pose.y)) @ np.array([[c, -s], [s, c]])

    def to_world(self, pose: Pose, xy: np.ndarray) -> np.ndarray:
        """Robot-frame points (K, 2) of ``pose`` into the world."""
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        return xy @ np.array([[c, s], [-s, c]]) + (pose.x, pose.y)

    def footprint_world(self, pose: Pose) -> np.ndarray:
        """The floor the image sees, as a world quadrilateral (4, 2)."""
        return self.to_world(pose, self.footprint)

    def project(self, robot_xy: np.ndarray) -> np.ndarray:
        """Robot-frame floor points (K, 2), all in front of the camera, to image (u, v)."""
        return apply_homography(self.homography, robot_xy)

    def line_polygon(self, s: float, half_window: float, ahead: float | None = None) -> np.ndarray:
        """The followed line from ``s - half_window`` to ``s + half_window`` (or to
        ``s + ahead``) as one world polygon (:meth:`SampledLine.polygon`).
        """
        return self.line.polygon(s, half_window, ahead)

    def view(self, pose: Pose) -> tuple[list, list, np.ndarray]:
        """Per-frame geometry in the world frame: the footprint's corners, the footprint's
        half-planes ``a x + b y + c >= 0`` and the homography from floor points
        ``(x, y, 1)`` to ``(u w, v w, w)``.
        """
        ct, st, x, y = math.cos(pose.theta), math.sin(pose.theta), pose.x, pose.y
        corners = [
            (x + ct * cx - st * cy, y + st * cx + ct * cy) for cx, cy in self._footprint_list
        ]
        planes = [plane_to_world(plane, ct, st, x, y) for plane in self._footprint_planes]
        to_robot = np.array(
            [[ct, st, -(ct * x + st * y)], [-st, ct, st * x - ct * y], [0.0, 0.0, 1.0]]
        )
        return corners, planes, self.homography @ to_robot

    def arc_window(self, pose: Pose, s: float, corners: list | None = None) -> tuple[float, float]:
        """Arc lengths ``(s_lo, s_hi)`` between which every point of the followed line
        that the footprint can contain lies.

        The footprint's corners are projected on the line's tangent at ``s``; on a curve
        of radius ``R`` a point ``y`` off the tangent projects up to ``R / (R - |y|)``
        times farther along the arc, hence the stretch; a margin covers the line's width
        and the tangent's error. If the stretch is not bounded (a footprint reaching the
        centre of the tightest curve), a window of the footprint's whole radius each way.
        """
        if corners is None:
            corners = self.view(pose)[0]
        i = min(max(int(round((s - self._s0) / self._ds)), 0), self._n - 1)
        fx, fy, ch, sh = self._frames[i]
        lo, hi, far = math.inf, -math.inf, 0.0
        for cx, cy in corners:
            dx, dy = cx - fx, cy - fy
            along = dx * ch + dy * sh
            lo, hi = min(lo, along), max(hi, along)
            far = max(far, abs(dy * ch - dx * sh))
        bend = self._max_curvature * far
        margin = 0.1 + self.track.line_width
        if bend >= 0.8:
            reach = 1.25 * (self.footprint_radius + math.hypot(pose.x - fx, pose.y - fy))
            return s - reach - margin, s + reach + margin
        stretch = 1.0 / (1.0 - bend)
        lo = lo * stretch if lo < 0.0 else lo
        hi = hi * stretch if hi > 0.0 else hi
        return s + lo - margin, s + hi + margin

    def _line_window(self, pose: Pose, s: float, corners: list) -> np.ndarray:
        """The followed line around the robot, in the world frame."""
        lo, hi = self.arc_window(pose, s, corners)
        return self.line_polygon(s, s - lo, hi - s)

    # ----------------------------------------------------------------------------------
    # the centroid
    def measure(
        self, pose: Pose, s: float, lateral: float = 0.0, method: str = "fast", frame: int = 0
    ) -> LineMeasurement:
        """The line's centroid in the frame taken at ``pose``.

        Args:
            pose: the robot's pose.
            s: arc length of the robot's foot point on the reference line (from
                :meth:`Track.local_coordinates`): the followed line is taken within a
                window around it, wide enough for the whole footprint.
            lateral: the robot's lateral offset from the line, metres (widens the window).
            method: ``"fast"`` (exact polygon moments), ``"raster"`` (draw, threshold,
                ``cv2.moments``) or ``"threshold"`` (every bright pixel of the full camera
                image, zebra and other lines included).
            frame: index of the frame in the episode: picks the pixel noise of a
                disturbed floor (:meth:`set_floor`); no effect otherwise.

        On an open road the followed line continues straight for
        :data:`OPEN_END_EXTENSION_M` past both ends (the camera image shows the paint as
        it is). When the line is out of view (area below ``min_line_pixels``),
        ``centroid_px`` is
        where the line's point at the optical axis' distance would be seen, pushed outside
        ``[0, width]`` on the side the line left by.
        """
        if method == "fast":
            area, cu, cv = self._fast(pose, s, lateral)
        elif method == "raster":
            view = self._floor_view()
            if view is None:
                area, cu, cv = self._raster(pose, s, lateral)
            else:
                area, cu, cv = view.raster(pose, s, frame)
        elif method == "threshold":
            image = self.image(pose, frame=frame)
            _, binary = cv2.threshold(image, THRESHOLD_GRAY, 1, cv2.THRESH_BINARY)
            area, cu, cv = binary_moments(binary)
        else:
            raise ValueError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
        if area >= self.params.min_line_pixels:
            return LineMeasurement(cu, cv, area, True)
        return LineMeasurement(self._lost_centroid(pose, s), math.nan, area, False)

    def _fast(self, pose: Pose, s: float, lateral: float) -> tuple[float, float, float]:
        """Clip to the footprint on the floor (the image rectangle seen through the
        homography), project, polygon moments: :meth:`view`, :meth:`arc_window`,
        :meth:`line_polygon`, :func:`clip_half_plane` on the four half-planes and
        :func:`polygon_moments`, in one compiled call
        (:func:`amr_gym.world._kernels.line_centroid`).
        """
        return _kernels.line_centroid(
            *self._kernel_args, float(pose.x), float(pose.y), float(pose.theta), float(s)
        )

    def _raster(self, pose: Pose, s: float, lateral: float) -> tuple[float, float, float]:
        """Cut below the image's bottom row (on the floor: the footprint's near edge, in
        front of the camera), project, draw, threshold, ``cv2.moments``.

        Only the region that can hold paint is drawn (the rest is floor): the projection's
        bounding box, with :data:`_RASTER_PAD` pixels beyond the image on each side, so
        that where OpenCV clips a polygon (it clamps spans at the canvas' border) lies
        outside the image; the canvas is then cropped to the image.
        """
        corners, planes, hom = self.view(pose)
        poly = clip_half_plane(self._line_window(pose, s, corners), *planes[_BOTTOM_EDGE])
        if len(poly) < 3:
            return 0.0, math.nan, math.nan
        uv = apply_homography(hom, poly)
        w, h, pad = self.params.width_px, self.params.height_px, _RASTER_PAD
        x0 = min(max(int(math.floor(uv[:, 0].min())) - 1, -pad), w)
        x1 = min(max(int(math.ceil(uv[:, 0].max())) + 1, 0), w + pad)
        y0 = min(max(int(math.floor(uv[:, 1].min())) - 1, -pad), h)
        y1 = min(max(int(math.ceil(uv[:, 1].max())) + 1, 0), h + pad)
        if x1 <= max(x0, 0) or y1 <= max(y0, 0):
            return 0.0, math.nan, math.nan
        k = RASTER_SUPERSAMPLE
        gray: np.ndarray = np.full(((y1 - y0) * k, (x1 - x0) * k), FLOOR_GRAY, np.uint8)
        fill_polygon(
            gray, (uv - (x0, y0)) * k, PAINT_GRAY, erase_outline=True, background=FLOOR_GRAY
        )
        if k > 1:
            gray = cv2.resize(gray, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        cx0, cy0 = max(x0, 0), max(y0, 0)  # the image's part of the canvas
        gray = gray[cy0 - y0 : min(y1, h) - y0, cx0 - x0 : min(x1, w) - x0]
        _, binary = cv2.threshold(gray, THRESHOLD_GRAY, 1, cv2.THRESH_BINARY)
        area, cu, cv = binary_moments(binary)
        return area, cu + cx0, cv + cy0

    def _lost_centroid(self, pose: Pose, s: float) -> float:
        ahead = self.track.reference.pose_at(s + self.params.axis_distance)
        point = self.to_robot(pose, np.array([[ahead.x, ahead.y]]))
        a, b, c = self.near_plane
        w = float(self.params.width_px)
        if a * point[0, 0] + b * point[0, 1] + c > 0.0:
            u = float(self.project(point)[0, 0])
        else:
            u = w + 1.0 if point[0, 1] < 0.0 else -1.0
        if 0.0 <= u <= w:
            u = w + 1.0 if u >= 0.5 * w else -1.0
        return u

    # ----------------------------------------------------------------------------------
    # the image
    def markings_near(self, pose: Pose) -> list[np.ndarray]:
        """The painted polygons near the footprint (:meth:`MarkingIndex.near`)."""
        return self.markings.near(self.footprint_world(pose))

    def image(self, pose: Pose, size: tuple[int, int] | None = None, frame: int = 0) -> np.ndarray:
        """The grayscale camera image (height, width) uint8 of every marking in view, on
        the floor of :meth:`set_floor`.

        Args:
            pose: the robot's pose.
            size: (width, height) of the returned image; the camera's own by default.
                Drawn directly at that size (the projection is scaled), anti-aliased.
            frame: index of the frame in the episode (the pixel noise of a disturbed
                floor; its standard deviation is per pixel of the drawn size).
        """
        width, height = size or (self.params.width_px, self.params.height_px)
        scale = np.array([width / self.params.width_px, height / self.params.height_px])
        gray = np.full((height, width), FLOOR_GRAY, np.uint8)
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        front = plane_to_world(self.near_plane, ct, st, pose.x, pose.y)
        hom = self.view(pose)[2]
        markings = self.markings_near(pose)
        fill_polygons(gray, markings, front, hom, (float(scale[0]), float(scale[1])), PAINT_GRAY)
        view = self._floor_view()
        if view is not None:
            return view.image_overlay(gray, pose, hom, tuple(scale), frame)
        return gray
