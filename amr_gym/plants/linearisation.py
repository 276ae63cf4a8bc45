"""The kinematic plant's linearisation about straight-line following, as a state-space
model a controller can be designed on (the same model :mod:`amr_gym.workflow.calibration`
fits to ``G_ol``; that module's ``kinematic_tf`` is its transfer function).

About straight-line following at speed ``v`` (both wheels outside the dead-zone), with
lateral offset ``e`` (metres, left positive), heading error ``psi`` (radians) and turn
rate ``w`` (rad/s):

    de/dt = v psi,    dpsi/dt = w - v kappa,    tau dw/dt = turn_gain dV - w,

and the camera turns the pose into a centroid, to first order
``y = c_e e + c_psi psi`` (pixels; :func:`camera_sensitivities`), which reaches the
controller ``latency_frames`` frames late. The line's curvature ``kappa`` enters as the
input disturbance ``dV_kappa = v kappa / turn_gain =``
:meth:`~amr_gym.plants.base.RobotParameters.curvature_voltage`: the plant sees
``dV - dV_kappa``, as the identified plant does.

This module imports no gymnasium.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.world.camera import CameraParameters, TrackCamera

#: Step of the central differences of the camera's sensitivities (metres, radians).
FD_STEP = 1e-3


@functools.lru_cache(maxsize=1)
def _straight_camera() -> TrackCamera:
    """A camera on the ``straight`` track (its per-track work, done once)."""
    from amr_gym.world.tracks import make_track

    return TrackCamera(make_track("straight"))


def camera_sensitivities(
    camera: CameraParameters | None = None, robot: RobotParameters | None = None
) -> tuple[float, float]:
    """``(c_e, c_psi)``: centroid pixels per metre of leftward offset and per radian of
    leftward heading error, on a straight line (central differences of the fast path).
    ``robot`` is accepted for symmetry with the other model functions and not used: the
    sensitivities are the camera's.
    """
    cam = _straight_camera().with_params(camera or CameraParameters())
    track = cam.track
    s0 = track.start_s

    def centroid(lateral: float, heading: float) -> float:
        pose = track.reference.pose_at(s0, lateral, heading)
        return cam.measure(pose, s0, lateral).centroid_px

    c_e = (centroid(FD_STEP, 0.0) - centroid(-FD_STEP, 0.0)) / (2 * FD_STEP)
    c_psi = (centroid(0.0, FD_STEP) - centroid(0.0, -FD_STEP)) / (2 * FD_STEP)
    return c_e, c_psi


@dataclass(frozen=True)
class LinearModel:
    """A discrete single-input single-output plant ``x[k+1] = A x[k] + B (dV - dV_kappa)``,
    ``y[k] = C x[k]`` (pixels from the reference), measured ``latency_frames`` periods
    late.

    Attributes:
        a, b, c: the rational part, sampled by zero-order hold at ``ts``.
        latency_frames: whole periods between ``y[k]`` and its measurement.
        ts: sampling time, seconds.
        name: what it is the model of (for reports).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    latency_frames: int
    ts: float = paper.TS
    name: str = "model"

    def __post_init__(self) -> None:
        n = self.a.shape[0]
        if self.a.shape != (n, n) or self.b.shape != (n,) or self.c.shape != (n,):
            raise ValueError(
                f"need A (n, n), B (n,), C (n,); got {self.a.shape}, {self.b.shape}, {self.c.shape}"
            )
        lat = self.latency_frames
        if isinstance(lat, bool) or not isinstance(lat, int) or lat < 0:
            raise ValueError(f"latency_frames must be an integer >= 0, got {lat!r}")

    @property
    def order(self) -> int:
        """Number of states of the rational part."""
        return self.a.shape[0]


def kinematic_continuous(
    robot: RobotParameters | None = None, camera: CameraParameters | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linearisation's rational part in continuous time, states ``[e, psi, w]``:
    returns ``(A, B, C)`` with ``B`` per volt of dV and ``C`` in pixels.
    """
    robot = robot or RobotParameters()
    c_e, c_psi = camera_sensitivities(camera, robot)
    v, tau = robot.nominal_speed, robot.motor_time_constant
    a = np.array([[0.0, v, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau]])
    b = np.array([0.0, 0.0, robot.turn_gain / tau])
    c = np.array([c_e, c_psi, 0.0])
    return a, b, c


def kinematic_model(
    robot: RobotParameters | None = None,
    camera: CameraParameters | None = None,
    ts: float = paper.TS,
) -> LinearModel:
    """:func:`kinematic_continuous` sampled by zero-order hold, with the robot's latency."""
    robot = robot or RobotParameters()
    a, b, c = kinematic_continuous(robot, camera)
    a_d, b_d, _, _, _ = cont2discrete((a, b[:, None], c[None, :], np.zeros((1, 1))), ts, "zoh")
    return LinearModel(a_d, b_d[:, 0], c, robot.latency_frames, ts, "kinematic linearisation")
