"""What every plant is: the :class:`RobotParameters` of the paper's robot, which all plants
share, and the :class:`Plant` interface the env drives.

A plant is the robot on a track: it takes ``dV`` once per control period and says where
the robot is and what the controller measures. The env (:mod:`amr_gym.envs.amr_track`)
uses nothing else, so a new plant is one module that implements :class:`Plant` and one
line in :data:`amr_gym.plants.PLANTS`.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from amr_gym import paper
from amr_gym.utils.checks import is_int as _is_int
from amr_gym.utils.checks import is_real as _is_real
from amr_gym.world.geometry import LocalCoordinates, Pose
from amr_gym.world.track import Track

#: Largest ``latency_frames``: 5 s of frames (the robot's is 2).
MAX_LATENCY_FRAMES = 100
#: Upper bounds of the positive parameters, far beyond a small robot's (a bound keeps a
#: typo such as 1e30 from overflowing the first step instead of failing here).
_ROBOT_BOUNDS = (
    ("wheel_base", 10.0, "m"),
    ("nominal_speed", 100.0, "m/s"),
    ("metres_per_pixel", 1.0, "m"),
    ("motor_time_constant", 10.0, "s"),
)


@dataclass(frozen=True)
class RobotParameters:
    """Physical parameters of the paper's robot (Rasteirinho, Sec. II).

    Args:
        wheel_base: distance between the wheels' contact points, metres. The robot carries
            a 2007 laptop (about 0.35 m wide) with a cordless-screwdriver drive and wheel
            on each side of it (Fig. 1): 0.44 m is our estimate (the paper does not
            state it).
        nominal_speed: forward speed at ``V_nominal`` on both motors, m/s. Calibrated
            (:mod:`amr_gym.workflow.calibration`): the speed at which the camera's view and the
            motors give the paper's ``G_ol``; 1.15 m/s, a competition robot's pace (the
            robot was built for the Portuguese Robotics Open's autonomous-driving event).
        metres_per_pixel: lateral distance on the floor that moves the line's centroid by
            one pixel (the camera's ``1 / c_e``; 0.415 m across the 320 columns).
            Calibrated with the camera; the identified plant uses the same scale to place
            the robot beside the line.
        dead_zone: motor voltage below which a wheel does not turn, volts: the static
            (Coulomb) friction of a cordless-screwdriver gear motor (estimate: a tenth of
            a volt; Sec. III-A ran the motors "outside of their dead-zones", i.e.
            ``V_nominal`` well above it).
        motor_time_constant: first-order lag from a wheel's voltage to its speed, seconds.
            Calibrated: 35 ms, a small geared motor (with the gear ratio, the robot's
            inertia adds little).
        latency_frames: whole frames between taking an image and its centroid reaching
            the controller: 2 (100 ms), a USB webcam under Windows XP and Simulink (the
            frame is exposed and transferred during one period, processed during the
            next). Fixed from the hardware, not fitted: the fit cannot tell latency from
            motor lag (see :mod:`amr_gym.workflow.calibration`). At most
            :data:`MAX_LATENCY_FRAMES`.

    Numbers may be Python or numpy ints and floats (stored as ``float``; ``latency_frames``
    as ``int``), never ``bool``.

    Only the kinematic plant (:mod:`amr_gym.plants.kinematic`) uses the motor fields; the identified
    plant's dynamics are the paper's ``G_ol`` whatever they are.
    """

    wheel_base: float = 0.44
    nominal_speed: float = 1.1528
    metres_per_pixel: float = 0.41538 / paper.IMAGE_WIDTH_PX
    dead_zone: float = 0.1
    motor_time_constant: float = 0.03486
    latency_frames: int = 2

    def __post_init__(self) -> None:
        for name, hi, unit in _ROBOT_BOUNDS:
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and 0 < value <= hi):
                raise ValueError(
                    f"{name} must be a positive finite number, at most {hi:g} {unit}, got {value!r}"
                )
            object.__setattr__(self, name, float(value))
        dz = self.dead_zone
        if not (_is_real(dz) and math.isfinite(dz) and 0 <= dz < paper.V_NOMINAL):
            raise ValueError(
                f"dead_zone must be a number in [0, {paper.V_NOMINAL}) V (below V_nominal), "
                f"got {dz!r}"
            )
        object.__setattr__(self, "dead_zone", float(dz))
        lat = self.latency_frames
        if not (_is_int(lat) and 0 <= lat <= MAX_LATENCY_FRAMES):
            raise ValueError(
                f"latency_frames must be an integer in [0, {MAX_LATENCY_FRAMES}] "
                f"(at most {MAX_LATENCY_FRAMES * paper.TS:g} s), got {lat!r}"
            )
        object.__setattr__(self, "latency_frames", int(lat))

    @property
    def motor_gain(self) -> float:
        """Wheel surface speed per volt above the dead-zone, m/s/V (derived:
        ``nominal_speed / (V_nominal - dead_zone)``).
        """
        return self.nominal_speed / (paper.V_NOMINAL - self.dead_zone)

    @property
    def turn_gain(self) -> float:
        """Turn rate per volt of dV while both wheels are outside the dead-zone, rad/s/V
        (derived: ``2 motor_gain / wheel_base``).
        """
        return 2.0 * self.motor_gain / self.wheel_base

    def curvature_voltage(self, curvature: float) -> float:
        """The dV that holds the robot on a line of this curvature (1/m), volts:
        ``kappa b (V_nominal - dead_zone) / 2`` (module doc). The identified plant's
        curvature disturbance; the kinematic plant needs no such term (its curvature comes
        from the geometry) but holds a circle at exactly this dV.
        """
        return 0.5 * curvature * self.wheel_base * (paper.V_NOMINAL - self.dead_zone)


@runtime_checkable
class Plant(Protocol):
    """The robot on a track, stepped at the control rate: the interface the env drives.

    Constructed as ``Plant(track, robot, ts=..., **options)``, with the options its
    :class:`~amr_gym.plants.PlantSpec` names. ``local`` is the track's
    :meth:`~amr_gym.world.track.Track.local_coordinates` of ``pose``: the one source of arc
    length and lateral error for reward, termination, scoring and plots.
    """

    track: Track
    robot: RobotParameters

    def reset(self, offset_px: float = 0.0, world=None) -> None:
        """Put the robot at the track's start, at rest, with the centroid about
        ``160 + offset_px``; ``world`` (:class:`amr_gym.plants.conditions.World`, opt-in)
        is the episode's drawn robot and effects.
        """

    def step(self, dv: float) -> None:
        """Apply ``dv`` volts (already within the action bounds) for one control period."""

    @property
    def pose(self) -> Pose:
        """The robot's pose on the floor now."""

    @property
    def local(self) -> LocalCoordinates:
        """The track's local coordinates of :attr:`pose`."""

    @property
    def centroid_px(self) -> float:
        """The centroid the controller gets, pixels (outside ``[0, 320]`` once lost)."""

    @property
    def line_visible(self) -> bool:
        """Whether the line is in view in what the controller gets."""


@runtime_checkable
class CameraPlant(Plant, Protocol):
    """A plant that sees the floor through a camera (``obs_mode="image"``, the rendered
    camera inset): it has a ``camera`` (:class:`~amr_gym.world.camera.TrackCamera`).
    """

    camera: object

    def image(self, size: tuple[int, int] | None = None) -> np.ndarray:
        """The grayscale uint8 camera image of the frame the controller gets."""

    @property
    def measurement(self):
        """The :class:`~amr_gym.world.camera.LineMeasurement` the controller gets."""
