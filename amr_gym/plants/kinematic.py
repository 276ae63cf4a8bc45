"""The nonlinear plant: a differential-drive robot with its motors and its camera.

- Kinematics: a unicycle pose ``(x, y, theta)`` driven by the two wheel speeds,
  ``v = (v_r + v_l) / 2``, ``omega = (v_r - v_l) / wheel_base`` (no slip).
- Motors: each wheel's speed follows ``motor_gain * deadzone(sat(V))`` through a
  first-order lag of ``motor_time_constant``; ``sat`` clips to ``+-V_max``; the dead-zone
  (static friction) zeroes ``|V| <= dead_zone`` and shifts the rest towards zero.
  ``V_right = V_nominal + dV``, ``V_left = V_nominal - dV`` (Sec. III-A).
- Integration: the voltages are held for the control period ``ts`` (zero-order hold);
  inside it, ``substeps`` sub-steps (the physics rate, separate from the 20 Hz control
  rate). Within a sub-step the lag is integrated exactly, and the pose by the exact arc of
  the sub-step's mean wheel speeds; with constant wheel speeds the result is exact.
- Camera: :class:`amr_gym.world.camera.TrackCamera`; the centroid reaches the controller
  ``latency_frames`` frames late.
- Conditions (opt-in, :mod:`amr_gym.plants.conditions`): ``reset(world=...)`` gives an
  episode its own robot and camera, motor asymmetry, battery sag, latency jitter and
  dropped frames. Without a world, the step is the one above, bit for bit.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from amr_gym import paper
from amr_gym.plants import _kernels
from amr_gym.plants.base import RobotParameters
from amr_gym.world.camera import METHODS, CameraParameters, LineMeasurement, TrackCamera
from amr_gym.world.geometry import Pose, wrap_angle

if TYPE_CHECKING:
    from amr_gym.plants.conditions import World

#: Default physics sub-steps per 0.05 s control period (200 Hz).
DEFAULT_SUBSTEPS = 10


def wheel_speed_target(voltage: float, robot: RobotParameters) -> float:
    """Steady-state surface speed of a wheel at ``voltage``, m/s: saturation at
    ``+-V_max``, then the dead-zone, then ``motor_gain``.
    """
    v = min(max(voltage, -paper.V_MAX), paper.V_MAX)
    excess = abs(v) - robot.dead_zone
    if excess <= 0.0:
        return 0.0
    return math.copysign(excess * robot.motor_gain, v)


def advance_arc(pose: Pose, v: float, omega: float, dt: float) -> Pose:
    """The pose after ``dt`` seconds at constant speed ``v`` and turn rate ``omega``:
    exactly, along a straight line or a circular arc.
    """
    theta1 = pose.theta + omega * dt
    if abs(omega * dt) < 1e-9:
        mid = pose.theta + 0.5 * omega * dt
        return Pose(
            pose.x + v * dt * math.cos(mid), pose.y + v * dt * math.sin(mid), wrap_angle(theta1)
        )
    r = v / omega
    return Pose(
        pose.x + r * (math.sin(theta1) - math.sin(pose.theta)),
        pose.y - r * (math.cos(theta1) - math.cos(pose.theta)),
        wrap_angle(theta1),
    )


class DifferentialDrive:
    """Pose and wheel speeds of the robot, stepped one control period at a time.

    Args:
        robot: physical parameters.
        ts: control period, seconds.
        substeps: physics sub-steps per control period.
    """

    def __init__(
        self,
        robot: RobotParameters | None = None,
        ts: float = paper.TS,
        substeps: int = DEFAULT_SUBSTEPS,
    ) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not (math.isfinite(ts) and ts > 0):
            raise ValueError(f"ts must be a positive finite number, got {ts!r}")
        self.robot = robot or RobotParameters()
        self.ts = float(ts)
        self.substeps = substeps
        self.dt = self.ts / substeps
        tau = self.robot.motor_time_constant
        #: Per sub-step: fraction of the gap to the target closed, and mean fraction.
        self._decay = math.exp(-self.dt / tau)
        self._mean_gap = tau / self.dt * (1.0 - self._decay)
        self._wheel_base = float(self.robot.wheel_base)
        self.reset(Pose(0.0, 0.0, 0.0))

    def reset(self, pose: Pose, v_right: float | None = None, v_left: float | None = None) -> None:
        """Place the robot; wheel speeds default to the steady state of ``V_nominal``."""
        nominal = wheel_speed_target(paper.V_NOMINAL, self.robot)
        self.pose = pose
        self.v_right = nominal if v_right is None else float(v_right)
        self.v_left = nominal if v_left is None else float(v_left)

    @property
    def speed(self) -> float:
        """Forward speed of the axle's midpoint, m/s."""
        return 0.5 * (self.v_right + self.v_left)

    @property
    def turn_rate(self) -> float:
        """Turn rate, rad/s (positive: to the left)."""
        return (self.v_right - self.v_left) / self.robot.wheel_base

    def step_voltages(self, v_right: float, v_left: float) -> None:
        """Hold the motor voltages for one control period (the sub-step loop, compiled, is
        :func:`amr_gym.world._kernels.drive_substeps`).
        """
        self.step_targets(
            wheel_speed_target(v_right, self.robot), wheel_speed_target(v_left, self.robot)
        )

    def step_targets(self, target_r: float, target_l: float) -> None:
        """Hold the wheels' target speeds (m/s) for one control period."""
        pose = self.pose
        x, y, theta, self.v_right, self.v_left = _kernels.drive_substeps(
            float(pose.x),
            float(pose.y),
            float(pose.theta),
            float(self.v_right),
            float(self.v_left),
            target_r,
            target_l,
            self._wheel_base,
            self.dt,
            self._decay,
            self._mean_gap,
            self.substeps,
        )
        self.pose = Pose(x, y, wrap_angle(theta))

    def step(self, dv: float) -> None:
        """Apply ``V_nominal + dv`` to the right motor and ``V_nominal - dv`` to the left."""
        self.step_voltages(paper.V_NOMINAL + dv, paper.V_NOMINAL - dv)


class KinematicRobot:
    """The nonlinear robot on a track, seen through its camera: the env's
    ``plant="kinematic"``.

    The same interface as :class:`amr_gym.plants.identified.IdentifiedRobot`: ``reset(offset_px)``,
    ``step(dv)``, ``pose``, ``local``, ``centroid_px``, ``line_visible``.

    Args:
        track: the track to drive.
        robot: physical parameters.
        camera: the camera.
        ts: control period, seconds.
        substeps: physics sub-steps per control period.
        centroid_method: ``"fast"``, ``"raster"`` or ``"threshold"`` (see
            :meth:`TrackCamera.measure`).
    """

    def __init__(
        self,
        track,
        robot: RobotParameters | None = None,
        camera: CameraParameters | None = None,
        ts: float = paper.TS,
        substeps: int = DEFAULT_SUBSTEPS,
        centroid_method: str = "fast",
    ) -> None:
        if centroid_method not in METHODS:
            raise ValueError(
                f"unknown centroid_method {centroid_method!r}: expected one of {', '.join(METHODS)}"
            )
        self.track = track
        self.robot = self._base_robot = robot or RobotParameters()
        self.camera = self._base_camera = TrackCamera(track, camera)
        self.drive = DifferentialDrive(self.robot, ts, substeps)
        self.centroid_method = centroid_method
        self._fast_truth = centroid_method == "fast"
        self.ts = ts
        self._frame_index = 0
        self._floor = None
        self.reset()

    def set_floor(self, floor, *, centroid_blind: bool = False) -> None:
        """The floor's disturbances (a
        :class:`~amr_gym.world.disturbances.FloorDisturbances`, or None: the nominal floor)
        from now on; call it before :meth:`reset`, so that every frame of an episode
        (their pixel noise counts frames from the reset) sees the same floor. See
        :meth:`TrackCamera.set_floor`.

        ``centroid_blind=True`` accepts a floor the fast centroid does not see (a drawn
        condition's disturbances: the image and the rendering still show it).

        Raises:
            ValueError: a floor that changes the image with ``centroid_method="fast"``,
                which does not see it (unless ``centroid_blind``).
        """
        blind = self.centroid_method == "fast"
        if floor is not None and not floor.empty and blind and not centroid_blind:
            raise ValueError(
                "the fast centroid does not see floor disturbances: use "
                "centroid_method='raster' or 'threshold'"
            )
        self._floor = floor
        self.camera.set_floor(floor)

    def reset(self, offset_px: float = 0.0, world: World | None = None) -> None:
        """Start at the track's start line heading along it, wheels at the nominal speed,
        ``offset_px * metres_per_pixel`` to the left of the line (so the centroid is about
        ``160 + offset_px``). The frames before the start saw the same picture.

        ``world`` (:class:`amr_gym.plants.conditions.World`) is the episode's robot and
        effects; None is the robot this plant was made with.
        """
        self._world = world
        self._truth: Any = None  # the last fast-centroid measurement
        camera = self.camera
        if world is not None:
            self._enter_world(world)
        else:
            self.camera = self._base_camera
            if self.robot is not self._base_robot:
                self.robot = self._base_robot
                self.drive = DifferentialDrive(self.robot, self.ts, self.drive.substeps)
        if self.camera is not camera:  # a drawn camera: the episode's floor goes with it
            self.camera.set_floor(self._floor)
        lateral = offset_px * self.robot.metres_per_pixel
        self.drive.reset(self.track.start_pose(lateral))
        if world is not None and not world.motors_ideal:
            v_r, v_l = self._wheel_targets(0.0)
            self.drive.reset(self.track.start_pose(lateral), v_r, v_l)
        self.local = self.track.local_coordinates(self.drive.pose, near_s=self.track.start_s)
        self._frame_index = 0
        frame = self._frame()
        self._frames: deque = deque(
            [frame] * (self.robot.latency_frames + 1), maxlen=self.robot.latency_frames + 1
        )
        if world is not None and not world.frames_ideal:
            self._frames = deque([frame], maxlen=1)

    def step(self, dv: float) -> None:
        """Apply ``dv`` volts for one control period, then take a frame."""
        self._truth = None
        if self._world is not None:
            self._step_world(dv)
            return
        self.drive.step(dv)
        self.local = self.track.local_coordinates(self.drive.pose, near_s=self.local.s)
        self._frames.append(self._frame())

    # ----------------------------------------------------------------------------------
    # a drawn world (amr_gym.plants.conditions): opt-in, the path above stays as it was
    def _enter_world(self, world: World) -> None:
        robot = world.robot
        params = world.camera or self._base_camera.params
        if robot != self.robot:
            self.robot = robot
            self.drive = DifferentialDrive(robot, self.ts, self.drive.substeps)
        if params != self.camera.params:
            self.camera = self._base_camera.with_params(params)
        self._time = 0.0
        self._motors_ideal, self._frames_ideal = world.motors_ideal, world.frames_ideal
        self._level0, self._sag = world.battery_start, world.battery_sag_per_min
        self._motor_gain = robot.motor_gain
        self._gain_r = 1.0 + 0.5 * world.asymmetry
        self._gain_l = 1.0 - 0.5 * world.asymmetry
        self._drop = world.frame_drop
        self._late = world.frame_drop + world.latency_jitter
        self._step_index = 0
        self._pending: deque = deque()
        self._rng = np.random.default_rng(world.seed)
        self._uniforms: list[float] = []
        self._next = 0

    def _wheel_targets(self, dv: float) -> tuple[float, float]:
        """Target wheel speeds under the world's battery level
        (:meth:`World.battery_level`, the same arithmetic) and motor asymmetry.
        """
        level = max(self._level0 - self._sag * self._time / 60.0, 0.0)
        # wheel_speed_target, inlined (the same operations): this runs every step.
        v_max, dead_zone, gain = paper.V_MAX, self.robot.dead_zone, self._motor_gain
        v = min(max(level * (paper.V_NOMINAL + dv), -v_max), v_max)
        excess = abs(v) - dead_zone
        right = (0.0 if excess <= 0.0 else math.copysign(excess * gain, v)) * self._gain_r
        v = min(max(level * (paper.V_NOMINAL - dv), -v_max), v_max)
        excess = abs(v) - dead_zone
        left = (0.0 if excess <= 0.0 else math.copysign(excess * gain, v)) * self._gain_l
        return right, left

    def _step_world(self, dv: float) -> None:
        if self._motors_ideal:
            self.drive.step(dv)
        else:
            right, left = self._wheel_targets(dv)
            self.drive.step_targets(right, left)
        self._time += self.ts
        self.local = self.track.local_coordinates(self.drive.pose, near_s=self.local.s)
        if self._frames_ideal:
            self._frames.append(self._frame())
            return
        # Frame k reaches the controller at step k + latency (+1 if late) unless lost;
        # arrivals stay in capture order, and the controller keeps the newest arrived.
        self._step_index += 1
        if self._next == len(self._uniforms):
            self._uniforms, self._next = self._rng.random(256).tolist(), 0
        u = self._uniforms[self._next]
        self._next += 1
        if u >= self._drop:
            arrival = self._step_index + self.robot.latency_frames + (u < self._late)
            self._pending.append((arrival, self._frame()))
        pending = self._pending
        while pending and pending[0][0] <= self._step_index:
            self._frames.append(pending.popleft()[1])

    def _frame(self) -> tuple[Pose, float, float, LineMeasurement, int]:
        pose, local, index = self.drive.pose, self.local, self._frame_index
        self._frame_index = index + 1
        m = self.camera.measure(pose, local.s, local.lateral, self.centroid_method, index)
        if self._fast_truth:  # the fast centroid of the pose now: the ground truth
            self._truth = m
        return pose, local.s, local.lateral, m, index

    @property
    def true_measurement(self) -> LineMeasurement:
        """The ground truth of the pose now: the fast centroid (exact polygon moments of
        the painted line clipped to the footprint, :meth:`TrackCamera.measure`) of the
        robot's current pose, through the episode's camera: no latency, no noise, no floor
        disturbances, no dropped frame. Its ``visible`` is whether at least
        ``min_line_pixels`` of the line are in the footprint now (``AMRTrack-v1``'s
        termination). Free with ``centroid_method="fast"`` (the frame taken this step is
        it), one compiled call otherwise.
        """
        truth = self._truth
        if truth is None:
            pose, local = self.drive.pose, self.local
            truth = self._truth = self.camera.measure(pose, local.s, local.lateral, "fast")
        return truth

    @property
    def pose(self) -> Pose:
        """The robot's pose now."""
        return self.drive.pose

    @property
    def measurement(self) -> LineMeasurement:
        """The measurement the controller gets now (taken ``latency_frames`` ago)."""
        return self._frames[0][3]

    @property
    def centroid_px(self) -> float:
        """The centroid the controller gets, pixels (outside [0, 320] once lost)."""
        return self._frames[0][3].centroid_px

    @property
    def line_visible(self) -> bool:
        """Whether the line was in view in the frame the controller gets."""
        return self._frames[0][3].visible

    @property
    def frame_pose(self) -> Pose:
        """Pose at which the frame the controller gets was taken."""
        return self._frames[0][0]

    def image(self, size: tuple[int, int] | None = None):
        """The camera image (grayscale uint8) of the frame the controller gets."""
        frame = self._frames[0]
        return self.camera.image(frame[0], size, frame[4])
