"""The webcam's optics: :class:`CameraParameters` (the pinhole, its mount and the
floor-to-image homography) and :class:`LineMeasurement`, what one frame's image
processing returns. :mod:`amr_gym.world.camera` puts them on a robot driving a track.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amr_gym import paper
from amr_gym.utils.checks import is_int as _is_int
from amr_gym.utils.checks import is_real as _is_real

#: Depth along the optical axis below which floor points are cut off before projecting,
#: metres (every point of the image lies much farther; this only keeps the maths finite).
NEAR_DEPTH_M = 0.02

#: Largest image side, pixels.
MAX_IMAGE_SIZE_PX = 4096
#: Ranges of the camera's real parameters: a lens 1 cm to 10 m above the floor, at most
#: 1 m ahead of or behind the axle (on the robot), a focal length from 1 px (a field of
#: view near 180 degrees) to 100,000 px (a telescope).
_CAMERA_BOUNDS = (
    ("height", 0.01, 10.0, "m"),
    ("mount_x", -1.0, 1.0, "m"),
    ("focal_px", 1.0, 1e5, "px"),
)


@dataclass(frozen=True)
class CameraParameters:
    """The robot's webcam (Sec. I: "low cost web cameras") looking down at the floor.

    The defaults are the calibrated ones (:mod:`amr_gym.workflow.calibration`): with them the
    linearised robot matches the paper's ``G_ol(jw)`` and one pixel of centroid is
    ``RobotParameters().metres_per_pixel`` of lateral offset.

    Args:
        height: height of the lens above the floor, metres (a webcam clipped to the top
            of the laptop's lid, the laptop strapped on the chassis).
        mount_x: position of the lens ahead of the wheel axle, metres.
        tilt: angle of the optical axis below the horizontal, radians. Solved by the
            calibration: 62.7 degrees, the floor from 0.1 m to 0.47 m ahead of the axle
            (a line follower looks at the floor just in front of it).
        focal_px: focal length in pixels at 320 x 240: 343 px is a horizontal field of
            view of 50 degrees, a common webcam's (estimate).
        width_px: image width, pixels (the paper's 320, Fig. 11).
        height_px: image height, pixels (a 4:3 webcam mode).
        min_line_pixels: line area below which the line counts as out of view, pixels
            (a few stray pixels at a corner are not the line).

    Each is checked: ``height`` in [0.01, 10] m, ``mount_x`` in [-1, 1] m, ``focal_px`` in
    [1, 1e5] px, the image sides integers in [16, 4096], ``min_line_pixels`` positive and
    below the image's area, ``tilt`` such that the whole image sees the floor, and the
    image's far edge on the floor ahead of the axle (a camera that sees only the floor
    behind the robot cannot follow a line). Numbers may be Python or numpy ints and floats (stored
    as ``float``, the sides as ``int``), never ``bool``.
    """

    height: float = 0.40
    mount_x: float = 0.05
    tilt: float = 1.09389
    focal_px: float = 343.12
    width_px: int = paper.IMAGE_WIDTH_PX
    height_px: int = 240
    min_line_pixels: float = 20.0

    def __post_init__(self) -> None:
        for name, lo, hi, unit in _CAMERA_BOUNDS:
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and lo <= value <= hi):
                kind = "a positive finite" if lo > 0 else "a finite"
                raise ValueError(
                    f"{name} must be {kind} number in [{lo:g}, {hi:g}] {unit}, got {value!r}"
                )
            object.__setattr__(self, name, float(value))
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if not (_is_int(value) and 16 <= value <= MAX_IMAGE_SIZE_PX):
                raise ValueError(
                    f"{name} must be an integer >= 16 and <= {MAX_IMAGE_SIZE_PX}, got {value!r}"
                )
            object.__setattr__(self, name, int(value))
        area = self.width_px * self.height_px
        mlp = self.min_line_pixels
        if not (_is_real(mlp) and math.isfinite(mlp) and 0 < mlp < area):
            raise ValueError(
                f"min_line_pixels must be a positive finite number below the image's area "
                f"({self.width_px} x {self.height_px} = {area} px), got {mlp!r}"
            )
        object.__setattr__(self, "min_line_pixels", float(mlp))
        tilt = self.tilt
        if not (_is_real(tilt) and 0.5 * self.vfov < tilt < 0.5 * math.pi):
            raise ValueError(
                f"tilt must lie in ({0.5 * self.vfov:.4f}, {0.5 * math.pi:.4f}) rad so that "
                f"the whole image sees the floor, got {tilt!r}"
            )
        object.__setattr__(self, "tilt", float(tilt))
        farthest = float(np.max(self.footprint[:, 0]))
        if not farthest > 0.0:
            raise ValueError(
                f"the camera must see the floor ahead of the wheel axle; with "
                f"mount_x={self.mount_x!r}, height={self.height!r} and tilt={self.tilt!r} the "
                f"image's far edge is at {farthest:.3f} m: move the camera forward or tilt it up"
            )

    @property
    def hfov(self) -> float:
        """Horizontal field of view, radians."""
        return 2.0 * math.atan(0.5 * self.width_px / self.focal_px)

    @property
    def vfov(self) -> float:
        """Vertical field of view, radians."""
        return 2.0 * math.atan(0.5 * self.height_px / self.focal_px)

    @property
    def axis_distance(self) -> float:
        """Distance ahead of the axle where the optical axis meets the floor, metres."""
        return self.mount_x + self.height / math.tan(self.tilt)

    @property
    def homography(self) -> np.ndarray:
        """3x3 map from floor points ``(X, Y, 1)`` in the robot frame to ``(u w, v w, w)``;
        ``w`` is the depth along the optical axis.
        """
        c, s = math.cos(self.tilt), math.sin(self.tilt)
        f, cx, cy = self.focal_px, 0.5 * self.width_px, 0.5 * self.height_px
        k = self.height * s - self.mount_x * c
        return np.array(
            [
                [cx * c, -f, cx * k],
                [cy * c - f * s, 0.0, cy * k + f * (self.mount_x * s + self.height * c)],
                [c, 0.0, k],
            ]
        )

    @property
    def footprint(self) -> np.ndarray:
        """The floor seen by the image: its four corners (top-left, top-right,
        bottom-right, bottom-left of the image) in the robot frame, shape (4, 2).
        """
        w, h = self.width_px, self.height_px
        corners = np.array([[0.0, 0.0, 1.0], [w, 0.0, 1.0], [w, h, 1.0], [0.0, h, 1.0]])
        back = np.linalg.solve(self.homography, corners.T).T
        return back[:, :2] / back[:, 2:]

    @property
    def near_plane(self) -> tuple[float, float, float]:
        """Half-plane ``a X + b Y + c >= 0`` of floor points at depth >= NEAR_DEPTH_M."""
        c, s = math.cos(self.tilt), math.sin(self.tilt)
        return c, 0.0, self.height * s - self.mount_x * c - NEAR_DEPTH_M


@dataclass(frozen=True)
class LineMeasurement:
    """What the image-processing block returns for one frame.

    Attributes:
        centroid_px: horizontal position of the line's centre of mass, pixels (0 .. 320
            when visible; see :meth:`TrackCamera.measure` when not).
        row_px: vertical position of the centre of mass, pixels (NaN when not visible).
        area_px: the line's area in the image, pixels.
        visible: whether the area reaches ``min_line_pixels``.
    """

    centroid_px: float
    row_px: float
    area_px: float
    visible: bool
