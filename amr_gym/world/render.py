"""Top-down pictures of a track, the robot, its trail and the centroid history (OpenCV).

Frames have an even width and height: H.264 video in yuv420p, the pixel format browsers,
QuickTime and hardware decoders play, halves the chroma resolution in both directions, and
video writers (moviepy, behind Gymnasium's ``RecordVideo``) pick it only for even sizes.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from amr_gym import paper
from amr_gym.world.geometry import Pose
from amr_gym.world.track import Track

_FLOOR = (20, 20, 20)
_PAINT = (235, 235, 235)
_REFERENCE = (120, 200, 255)
_TRAIL = (255, 140, 0)
_ROBOT = (255, 60, 60)
_FOOTPRINT = (80, 255, 120)
_CENTROID = (255, 60, 60)
_SHADOW_OUTLINE = (110, 110, 190)


class TopDownRenderer:
    """Draws RGB frames of a track seen from above.

    Args:
        track: the track.
        width: frame width in pixels, even; the height follows the track's aspect ratio
            (rounded up to an even number).
        margin: floor shown around the track, metres.
        robot_size: (length, width) of the robot's drawn body, metres.
    """

    def __init__(
        self,
        track: Track,
        width: int = 800,
        margin: float = 0.5,
        robot_size: tuple[float, float] = (0.4, 0.35),
    ) -> None:
        if isinstance(width, bool) or not isinstance(width, (int, np.integer)) or width < 64:
            raise ValueError(f"width must be an integer >= 64, got {width!r}")
        if width % 2:
            raise ValueError(f"width must be even (yuv420p video needs even sizes), got {width}")
        width = int(width)
        pts = np.vstack([track.left_line.xy, track.reference.xy])
        lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        self.scale = width / float(hi[0] - lo[0])
        self.origin = lo
        self.height = _even(math.ceil((hi[1] - lo[1]) * self.scale))
        self.width = width
        self.robot_size = robot_size
        self.track = track
        self._floor_background: tuple[object, np.ndarray] | None = None
        self.background = np.full((self.height, width, 3), _FLOOR, dtype=np.uint8)
        for marking in track.markings():
            cv2.fillPoly(
                self.background, [self.to_pixels(marking.polygon)], _PAINT, lineType=cv2.LINE_AA
            )
        ref = self.to_pixels(track.reference.xy)
        cv2.polylines(self.background, [ref], track.closed, _REFERENCE, 1, cv2.LINE_AA)

    def floor_background(self, floor) -> np.ndarray:
        """A copy of the map with ``floor``'s disturbances: the paint gaps in the floor's
        colour, the flaws brightened by their offset, the shadows darkened by their gain and
        outlined (the light level and gradient are not shown). Cached for the last floor.
        """
        cached = self._floor_background
        if cached is None or cached[0] is not floor:
            from amr_gym.world.floor import gap_polygons

            image = self.background.astype(np.float32)
            for poly in gap_polygons(self.track, floor):
                if len(poly) >= 3:
                    cv2.fillPoly(image, [self.to_pixels(poly)], _FLOOR)
            for patch in floor.flaws:
                mask = self._mask(patch.polygon)
                image[mask] = np.minimum(image[mask] + patch.offset, 255.0)
            for patch in floor.shadows:
                image[self._mask(patch.polygon)] *= patch.gain
            image = np.clip(image, 0, 255).astype(np.uint8)
            for patch in floor.shadows:  # a shadow on the dark floor: outlined
                pts = self.to_pixels(patch.polygon)
                cv2.polylines(image, [pts], True, _SHADOW_OUTLINE, 1, cv2.LINE_AA)
            self._floor_background = (floor, image)
        return self._floor_background[1].copy()  # type: ignore[index]

    def _mask(self, polygon: np.ndarray) -> np.ndarray:
        mask = np.zeros(self.background.shape[:2], np.uint8)
        cv2.fillPoly(mask, [self.to_pixels(polygon)], 1, lineType=cv2.LINE_8)
        return mask.astype(bool)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """World coordinates (…, 2) in metres to integer image coordinates (y down)."""
        xy = np.asarray(xy, dtype=np.float64)
        u = (xy[..., 0] - self.origin[0]) * self.scale
        v = self.height - (xy[..., 1] - self.origin[1]) * self.scale
        return np.stack([u, v], axis=-1).round().astype(np.int32)

    def draw(
        self,
        pose: Pose,
        trail: Sequence[tuple[float, float]],
        centroids: Sequence[float],
        *,
        footprint: np.ndarray | None = None,
        camera_image: np.ndarray | None = None,
        camera_centroid=None,
        floor=None,
    ) -> np.ndarray:
        """A frame: the robot at ``pose``, its ``trail`` of (x, y) points, and an inset plot
        of the recent ``centroids`` (pixels) against the reference.

        Args:
            pose: the robot's pose.
            trail: past (x, y) positions, metres.
            centroids: past centroids, pixels.
            footprint: the floor the camera sees, a world polygon (4, 2), drawn outlined.
            camera_image: the grayscale camera image; when given, the frame grows a panel
                below the map with this image (the reference column and, if given, the
                measured centroid marked) and the centroid history.
            camera_centroid: a :class:`~amr_gym.world.camera.LineMeasurement` to mark on it.
            floor: the episode's :class:`~amr_gym.world.disturbances.FloorDisturbances`,
                drawn on the map (:meth:`floor_background`).
        """
        frame = self.background.copy() if floor is None else self.floor_background(floor)
        if len(trail) > 1:
            cv2.polylines(frame, [self.to_pixels(np.asarray(trail))], False, _TRAIL, 2, cv2.LINE_AA)
        if footprint is not None:
            cv2.polylines(frame, [self.to_pixels(footprint)], True, _FOOTPRINT, 1, cv2.LINE_AA)
        cv2.fillPoly(frame, [self.to_pixels(self._body(pose))], _ROBOT, lineType=cv2.LINE_AA)
        if camera_image is None:
            self._inset(frame, centroids)
            return frame
        return np.vstack([frame, self._strip(camera_image, camera_centroid, centroids)])

    def _strip(self, image: np.ndarray, measurement, centroids: Sequence[float]) -> np.ndarray:
        """A panel below the map (so nothing of the track is hidden): the camera image at
        half size with the reference column (160) and the measured centroid, then the
        centroid history.
        """
        cam_h, cam_w = image.shape[:2]
        w = min(cam_w // 2, self.width // 3)
        h = max(_even(round(w * cam_h / cam_w)), 2)  # the strip is h + 16 rows: even
        strip = np.full((h + 16, self.width, 3), _FLOOR, dtype=np.uint8)
        strip[8 : 8 + h, 8 : 8 + w] = self._camera_panel(image, measurement, w, h)
        if self.width - w - 24 > 16:
            self._plot(strip[8 : 8 + h, w + 16 : self.width - 8], centroids)
        return strip

    def _camera_panel(self, image: np.ndarray, measurement, w: int, h: int) -> np.ndarray:
        """The camera image resized to (w, h), the reference column and the centroid."""
        cam_w = image.shape[1]
        scale = w / cam_w
        panel = cv2.cvtColor(
            cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA), cv2.COLOR_GRAY2RGB
        )
        ref_u = int(round(paper.REFERENCE_PX * scale))
        cv2.line(panel, (ref_u, 0), (ref_u, h - 1), _REFERENCE, 1)
        if measurement is not None and measurement.visible:
            u = int(round(measurement.centroid_px * scale))
            v = int(round(measurement.row_px * scale))
            cv2.drawMarker(panel, (u, v), _CENTROID, cv2.MARKER_CROSS, 10, 2)
        cv2.putText(
            panel, "camera", (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, _REFERENCE, 1, cv2.LINE_AA
        )
        cv2.rectangle(panel, (0, 0), (w - 1, h - 1), _PAINT, 1)
        return panel

    def _body(self, pose: Pose) -> np.ndarray:
        length, width = self.robot_size
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        local = np.array(
            [[0.6 * length, 0.0], [-0.4 * length, 0.5 * width], [-0.4 * length, -0.5 * width]]
        )
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([pose.x, pose.y])

    def _inset(self, frame: np.ndarray, centroids: Sequence[float], samples: int = 200) -> None:
        h, w = min(120, frame.shape[0] // 3), min(260, frame.shape[1] // 3)
        x0, y0 = frame.shape[1] - w - 8, 8
        self._plot(frame[y0 : y0 + h, x0 : x0 + w], centroids, samples)

    def _plot(self, panel: np.ndarray, centroids: Sequence[float], samples: int = 200) -> None:
        """The recent centroids against the reference, filling ``panel``."""
        h, w = panel.shape[:2]
        panel[:] = (45, 45, 45)
        ref_v = int(round(h * (1 - paper.REFERENCE_PX / paper.IMAGE_WIDTH_PX)))
        cv2.line(panel, (0, ref_v), (w - 1, ref_v), _REFERENCE, 1)
        recent = np.asarray(centroids, dtype=np.float64)[-samples:]
        if recent.size > 1:
            u = np.linspace(0, w - 1, samples)[-recent.size :]
            v = h * (1 - np.clip(recent, 0, paper.IMAGE_WIDTH_PX) / paper.IMAGE_WIDTH_PX)
            pts = np.stack([u, v], axis=1).round().astype(np.int32)
            cv2.polylines(panel, [pts], False, _TRAIL, 1, cv2.LINE_AA)
        cv2.putText(
            panel, "centroid [px]", (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, _PAINT, 1, cv2.LINE_AA
        )
        cv2.rectangle(panel, (0, 0), (w - 1, h - 1), _PAINT, 1)


def _even(n: float) -> int:
    """``n`` as an int, rounded up to an even number."""
    n = int(n)
    return n + n % 2
