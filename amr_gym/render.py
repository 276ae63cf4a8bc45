"""Top-down pictures of a track, the robot, its trail and the centroid history (OpenCV).

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from amr_gym import paper
from amr_gym.geometry import Pose
from amr_gym.track import Track

_FLOOR = (20, 20, 20)
_PAINT = (235, 235, 235)
_REFERENCE = (120, 200, 255)
_TRAIL = (255, 140, 0)
_ROBOT = (255, 60, 60)


class TopDownRenderer:
    """Draws RGB frames of a track seen from above.

    Args:
        track: the track.
        width: frame width in pixels; the height follows the track's aspect ratio.
        margin: floor shown around the track, metres.
        robot_size: (length, width) of the robot's drawn body, metres.
    """

    def __init__(self, track: Track, width: int = 800, margin: float = 0.5,
                 robot_size: tuple[float, float] = (0.4, 0.35)) -> None:
        pts = np.vstack([track.left_line.xy, track.reference.xy])
        lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        self.scale = width / float(hi[0] - lo[0])
        self.origin = lo
        self.height = int(math.ceil((hi[1] - lo[1]) * self.scale))
        self.width = width
        self.robot_size = robot_size
        self.background = np.full((self.height, width, 3), _FLOOR, dtype=np.uint8)
        for marking in track.markings():
            cv2.fillPoly(self.background, [self.to_pixels(marking.polygon)], _PAINT,
                         lineType=cv2.LINE_AA)
        ref = self.to_pixels(track.reference.xy)
        cv2.polylines(self.background, [ref], track.closed, _REFERENCE, 1, cv2.LINE_AA)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """World coordinates (…, 2) in metres to integer image coordinates (y down)."""
        xy = np.asarray(xy, dtype=np.float64)
        u = (xy[..., 0] - self.origin[0]) * self.scale
        v = self.height - (xy[..., 1] - self.origin[1]) * self.scale
        return np.stack([u, v], axis=-1).round().astype(np.int32)

    def draw(self, pose: Pose, trail: Sequence[tuple[float, float]],
             centroids: Sequence[float]) -> np.ndarray:
        """A frame: the robot at ``pose``, its ``trail`` of (x, y) points, and an inset plot
        of the recent ``centroids`` (pixels) against the reference.
        """
        frame = self.background.copy()
        if len(trail) > 1:
            cv2.polylines(frame, [self.to_pixels(np.asarray(trail))], False, _TRAIL, 2,
                          cv2.LINE_AA)
        cv2.fillPoly(frame, [self.to_pixels(self._body(pose))], _ROBOT, lineType=cv2.LINE_AA)
        self._inset(frame, centroids)
        return frame

    def _body(self, pose: Pose) -> np.ndarray:
        length, width = self.robot_size
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        local = np.array([[0.6 * length, 0.0], [-0.4 * length, 0.5 * width],
                          [-0.4 * length, -0.5 * width]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([pose.x, pose.y])

    def _inset(self, frame: np.ndarray, centroids: Sequence[float], samples: int = 200) -> None:
        h, w = min(120, frame.shape[0] // 3), min(260, frame.shape[1] // 3)
        x0, y0 = frame.shape[1] - w - 8, 8
        panel = frame[y0:y0 + h, x0:x0 + w]
        panel[:] = (45, 45, 45)
        ref_v = int(round(h * (1 - paper.REFERENCE_PX / paper.IMAGE_WIDTH_PX)))
        cv2.line(panel, (0, ref_v), (w - 1, ref_v), _REFERENCE, 1)
        recent = np.asarray(centroids[-samples:], dtype=np.float64)
        if recent.size > 1:
            u = np.linspace(0, w - 1, samples)[-recent.size:]
            v = h * (1 - np.clip(recent, 0, paper.IMAGE_WIDTH_PX) / paper.IMAGE_WIDTH_PX)
            pts = np.stack([u, v], axis=1).round().astype(np.int32)
            cv2.polylines(panel, [pts], False, _TRAIL, 1, cv2.LINE_AA)
        cv2.putText(panel, "centroid [px]", (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    _PAINT, 1, cv2.LINE_AA)
        cv2.rectangle(panel, (0, 0), (w - 1, h - 1), _PAINT, 1)
