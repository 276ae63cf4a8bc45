"""The identified plant: the paper's G_ol(s), sampled by zero-order hold, with the track's
curvature entering as an input disturbance.

Deviation variables: the plant's output ``y`` is the centroid minus the reference,
``centroid = REFERENCE_PX + y``. A positive dV raises the centroid (the paper's positive
gain), so ``dV = K (reference - centroid)`` is negative feedback.

Curvature as a disturbance. To follow a line of curvature kappa at speed v the robot must
turn at ``omega = v kappa``. With wheel speeds ``v_r,l = k_m (V_r,l - V_dz)`` (``k_m`` the
motor gain, m/s per volt above the dead-zone ``V_dz``), ``V_r,l = V_nominal +- dV`` and
wheel base ``b``: ``omega = (v_r - v_l) / b = 2 k_m dV / b`` and
``v = k_m (V_nominal - V_dz)``. Equating, ``dV_kappa = kappa b (V_nominal - V_dz) / 2``:
the differential voltage that holds the robot on the curve, independent of ``k_m``. The
identified model was fitted on straight and softly curved track (Sec. III-A), so the
plant sees ``dV - dV_kappa``: on a straight, ``dV`` as is; on a curve, the part of ``dV``
that the curve does not absorb.

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import cont2discrete

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.utils.checks import is_real
from amr_gym.world.geometry import pose_beside

#: The plant's output ``y = centroid - reference`` while the line is in the image.
_LOW, _HIGH = -paper.REFERENCE_PX, paper.IMAGE_WIDTH_PX - paper.REFERENCE_PX


#: ``(A, B)`` of :func:`identified_state_space` at ``paper.TS``, pinned. scipy's
#: ``cont2discrete`` takes a matrix exponential whose last bits depend on the CPU's
#: OpenBLAS kernel (at Ts: the SkylakeX kernel gives these, the Haswell and Zen kernels
#: differ in A's second row by 6e-16, Sandybridge's by 1e-15), and AMRTrack-v0's rollouts
#: must not depend on the machine. These are the SkylakeX values, with which v0's digests
#: and result sets were recorded; ``tests/test_identified_pinned.py`` checks them against a
#: fresh computation (to 1e-14) and that rollouts agree under every kernel.
_ZOH_AT_TS = (
    ((1.0011430726641488, 0.049513298770366455), (0.04557699151812232, 0.9809763060749783)),
    (6.762817739222187, 269.6494251034157),
)


def identified_state_space(ts: float = paper.TS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G_ol(s) as x = [y, dy/dt] sampled by ZOH at ``ts``: returns (A, B, C); at
    ``paper.TS`` the pinned values of :data:`_ZOH_AT_TS` (the same on every machine).
    """
    if ts == paper.TS:
        a, b = _ZOH_AT_TS
        return np.array(a), np.array(b), np.array([1.0, 0.0])
    return zoh_state_space(ts)


def zoh_state_space(ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G_ol(s) as x = [y, dy/dt] sampled by ZOH at ``ts`` by scipy (``cont2discrete``),
    computed afresh: (A, B, C), their last bits those of this machine's BLAS kernel.
    """
    if not (is_real(ts) and math.isfinite(ts) and ts > 0.0):
        raise ValueError(f"the sampling time must be a finite number > 0 s, got {ts!r}")
    a2, a1, a0 = paper.G_OL_DEN
    (b0,) = paper.G_OL_NUM
    a_c = np.array([[0.0, 1.0], [-a0 / a2, -a1 / a2]])
    b_c = np.array([[0.0], [b0 / a2]])
    c_c = np.array([[1.0, 0.0]])
    a_d, b_d, c_d, _, _ = cont2discrete((a_c, b_c, c_c, np.zeros((1, 1))), ts, method="zoh")
    return a_d, b_d[:, 0], c_d[0]


class IdentifiedPlant:
    """The paper's linear model, stepped at the control rate.

    Args:
        robot: physical parameters (for the curvature disturbance).
        ts: sampling time, seconds.
    """

    def __init__(self, robot: RobotParameters | None = None, ts: float = paper.TS) -> None:
        self.robot = robot or RobotParameters()
        self.ts = ts
        self.a, self.b, self.c = identified_state_space(ts)
        if not np.array_equal(self.c, [1.0, 0.0]):
            raise AssertionError("the ZOH realisation must keep y as its first state")
        # The step in plain floats: at 2 x 2, numpy's call overhead dominates.
        (self._a11, self._a12), (self._a21, self._a22) = self.a.tolist()
        self._b1, self._b2 = self.b.tolist()
        self.reset()

    def reset(self, offset_px: float = 0.0) -> float:
        """Put the plant at rest with the centroid ``offset_px`` from the reference."""
        self._y, self._dy = float(offset_px), 0.0
        return self._y

    @property
    def state(self) -> np.ndarray:
        """The state ``[y, dy/dt]`` (pixels, pixels per second)."""
        return np.array([self._y, self._dy])

    @property
    def output(self) -> float:
        """Centroid minus reference, pixels."""
        return self._y

    def step(self, dv: float, curvature: float) -> float:
        """Apply ``dv`` volts for one sample while the line has ``curvature``; returns the
        new output (centroid minus reference, pixels).
        """
        u = dv - self.robot.curvature_voltage(curvature)
        y, dy = self._y, self._dy
        self._y = self._a11 * y + self._a12 * dy + self._b1 * u
        self._dy = self._a21 * y + self._a22 * dy + self._b2 * u
        return self._y


class IdentifiedRobot:
    """The identified plant placed on a track, for the env and for plots.

    The model says nothing about motion along the track, so the robot advances along the
    reference line at ``robot.nominal_speed``; its lateral offset is the plant's output
    times ``robot.metres_per_pixel`` (centroid right of centre: the robot is left of the
    line), and its heading error the slope of that offset along the line.

    Args:
        track: the track to drive.
        robot: physical parameters.
        ts: control period, seconds.
    """

    def __init__(self, track, robot: RobotParameters | None = None, ts: float = paper.TS):
        self.track = track
        self.robot = self._base_robot = robot or RobotParameters()
        self.plant = IdentifiedPlant(self.robot, ts)
        self.ts = ts
        self.reset()

    def reset(self, offset_px: float = 0.0, world=None) -> None:
        """Start at the track's start line, at rest, ``offset_px`` off the reference.

        ``world`` (:class:`amr_gym.plants.conditions.World`): the episode's robot (its
        curvature voltage, speed and pixel scale); the env checks that it asks for
        nothing else (:func:`amr_gym.plants.conditions.check_plant`). None: the robot
        this plant was made with.
        """
        self.robot = self._base_robot if world is None else world.robot
        self.plant.robot = self.robot
        self.s = self.track.start_s
        self.plant.reset(offset_px)
        self._heading_error = 0.0
        self._near_s = self.track.start_s
        self._local = None
        self._pose = None
        self._sample_s, self._sample = math.nan, None

    @property
    def line_visible(self) -> bool:
        """Whether the line's centroid lies in the image, ``[0, 320]``."""
        return 0.0 <= self.centroid_px <= paper.IMAGE_WIDTH_PX

    @property
    def local(self):
        """:meth:`Track.local_coordinates` of :attr:`pose`, searched near the last one."""
        if self._local is None:
            self._local = self.track.local_coordinates(self.pose, near_s=self._near_s)
            self._near_s = self._local.s
        return self._local

    @property
    def centroid_px(self) -> float:
        """True centroid of the line in the image, pixels (may lie outside the image)."""
        return paper.REFERENCE_PX + self.plant.output

    @property
    def pose(self):
        """The robot's pose on the floor (computed once per step)."""
        if self._pose is None:
            x, y, heading, _ = self._line_sample()
            lateral = self.plant.output * self.robot.metres_per_pixel
            self._pose = pose_beside(x, y, heading, lateral, self._heading_error)
        return self._pose

    def _line_sample(self) -> tuple[float, float, float, float]:
        """The reference line at ``s`` (:meth:`Polyline.sample`), sampled once for the
        pose of one step and the curvature of the next.
        """
        if self._sample_s != self.s:
            self._sample_s, self._sample = self.s, self.track.reference.sample(self.s)
        return self._sample  # type: ignore[return-value]

    def step(self, dv: float) -> None:
        """Apply ``dv`` volts for one control period.

        Raises:
            RuntimeError: the line has left the image. The model was identified with the
                line in view; beyond it the linear response grows without bound (the
                centroid passes 1e150 px within a few hundred steps), so the episode is
                over: :meth:`reset` first.
        """
        if not _LOW <= self.plant._y <= _HIGH:  # line_visible, inline: once a step
            raise RuntimeError(
                f"the line has left the image (centroid {self.centroid_px:.1f} px, outside "
                f"[0, {paper.IMAGE_WIDTH_PX}]): the identified plant cannot be stepped on; "
                "call reset()"
            )
        before = self.plant.output
        after = self.plant.step(dv, self._line_sample()[3])
        advance = self.robot.nominal_speed * self.ts
        self.s = self.track.reference.wrap_s(self.s + advance)
        slope = (after - before) * self.robot.metres_per_pixel / advance
        self._heading_error = math.atan(slope)
        self._local = None
        self._pose = None
