"""Calibration of the dynamic plant (:mod:`amr_gym.plants.dynamic`) to the paper's ``G_ol``.

Linearisation. About straight-line following with no slip, a differential force on the
wheels turns the robot about the axle's midpoint, against the wheels' spin inertia and the
chassis's yaw inertia (:meth:`DynamicParameters.steering_inertia`), damped by the motors'
back-EMF and viscous friction and by the centre of mass's offset
(:meth:`DynamicParameters.steering_damping`: ``B b^2 / 2 + m cg_x v``): the turn rate
follows ``dV`` through one lag, ``omega = turn_gain / (tau s + 1) dV`` with
``turn_gain = A b / damping`` and ``tau = inertia / damping``. The camera and the
latency are the kinematic plant's, so

    G_dyn(s) = turn_gain (c_psi s + c_e v) / (s^2 (tau s + 1)) exp(-s n Ts),

the structure of :mod:`amr_gym.workflow.calibration` with ``v``, ``turn_gain`` and ``tau``
now *outputs* of the physics (:func:`linearisation`). :func:`identified_turn_response`
checks it numerically: small sines of ``dV`` into the pymunk simulation, the turn rate's
first harmonic, the zero-order hold divided out.

Fit. With the camera, the wheel base and the latency of the kinematic plant (the same
robot), the fit is over the parameters the hardware leaves open, within physical bounds
(:data:`BOUNDS`): the gear ratio (sets the speed and ``turn_gain``). The armature
circuit's resistance is kept at its physical estimate; :func:`calibrate` also reports
the fit with it free, to show what ``G_ol`` asks for.

The conflict, stated. ``tau = R k_v^2 m_eq`` (``k_v`` speed per volt, ``m_eq`` the
steering inertia per wheel): the camera fixes ``k_v`` (through the gain and look-ahead),
the chassis fixes ``m_eq``, so only the resistance is left, and ``G_ol`` with two frames
of latency asks for ``tau`` about 35 ms, i.e. ``R`` about 0.03 ohm: less than a
screwdriver motor's winding alone. With the physical ``R`` (0.25 ohm) the phase near
crossover is 25-32 degrees short: the stated band (2 dB / 5 deg over 2-8 rad/s) is
*not* met on the dynamic plant, and we keep the physics (the report gives the numbers,
and the fit for one frame and no frame of latency, which come closer). A robot of this
weight on 1.5 V screwdriver motors is a slower plant than the one the paper identified;
or its webcam was faster than the two frames the kinematic calibration assumed.

This module imports no gymnasium (the report writer imports it lazily).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import control
import numpy as np
from scipy.optimize import least_squares

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.drivetrain import DynamicParameters
from amr_gym.workflow import calibration as cal
from amr_gym.world.camera import CameraParameters

#: Physical bounds of the fitted parameters (a drill or screwdriver gearbox; a motor's
#: winding plus at least a MOSFET bridge and a NiCd pack).
BOUNDS: dict[str, tuple[float, float]] = {"gear_ratio": (10.0, 80.0), "resistance": (0.15, 1.0)}
#: Frequencies of the numerical identification, rad/s.
ID_FREQUENCIES: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 6.0, 8.0)


def linearisation(
    params: DynamicParameters | None = None,
    robot: RobotParameters | None = None,
    camera: CameraParameters | None = None,
) -> control.TransferFunction:
    """The rational part of ``G_dyn(s)`` (delay excluded; module doc)."""
    params, robot = params or DynamicParameters(), robot or RobotParameters()
    c_e, c_psi = cal.camera_sensitivities(camera, robot)
    turn_gain = params.turn_gain(robot.wheel_base)
    tau = params.steering_time_constant(robot.wheel_base)
    v = params.steady_speed(paper.V_NOMINAL)
    return control.tf([turn_gain * c_psi, turn_gain * c_e * v], [tau, 1.0, 0.0, 0.0])


def turn_tf(params: DynamicParameters, robot: RobotParameters) -> control.TransferFunction:
    """The analytical ``omega / dV``: ``turn_gain / (tau s + 1)``."""
    b = robot.wheel_base
    return control.tf([params.turn_gain(b)], [params.steering_time_constant(b), 1.0])


def identified_turn_response(
    params: DynamicParameters | None = None,
    robot: RobotParameters | None = None,
    w: tuple[float, ...] = ID_FREQUENCIES,
    amplitude: float = 0.1,
    periods: int = 6,
) -> np.ndarray:
    """``omega(jw) / dV(jw)`` of the pymunk simulation, from sines of ``amplitude`` volts
    held at ``Ts`` (zero-order hold divided out), after two periods of transient.
    """
    from amr_gym.plants.dynamic import RigidBodyDrive

    params, robot = params or DynamicParameters(), robot or RobotParameters()
    out = []
    for wk in w:
        drive = RigidBodyDrive(robot, params)
        n = int(math.ceil((periods + 2) * 2 * math.pi / wk / paper.TS))
        t = np.arange(n) * paper.TS
        u = amplitude * np.sin(wk * t)
        rate = np.empty(n)
        for k in range(n):
            drive.step(float(u[k]))
            rate[k] = drive.turn_rate
        keep = t >= 2 * 2 * math.pi / wk
        tk = t[keep] + paper.TS  # rate[k] is at the end of period k
        basis = np.c_[np.sin(wk * tk), np.cos(wk * tk), np.ones(tk.size)]
        a, b, _ = np.linalg.lstsq(basis, rate[keep], rcond=None)[0]
        zoh = (1 - np.exp(-1j * wk * paper.TS)) / (1j * wk * paper.TS)
        out.append((a + 1j * b) / amplitude / zoh)
    return np.array(out)


def quality(
    params: DynamicParameters | None = None, robot: RobotParameters | None = None
) -> cal.FitQuality:
    """How well ``G_dyn`` matches ``G_ol`` (the kinematic calibration's measure)."""
    robot = robot or RobotParameters()
    w = cal.frequencies()
    model = cal.response(linearisation(params, robot), w, robot.latency_frames * paper.TS)
    return cal.fit_quality(model, w)


@dataclass(frozen=True)
class DynamicFit:
    """One fit: which parameters were free, their values, and the quality."""

    latency_frames: int
    free: tuple[str, ...]
    params: DynamicParameters
    quality: cal.FitQuality
    bounded: bool


def fit(
    latency_frames: int,
    free: tuple[str, ...] = ("gear_ratio",),
    params: DynamicParameters | None = None,
    robot: RobotParameters | None = None,
    bounded: bool = True,
) -> DynamicFit:
    """Least squares of the dB and degree errors over the crossover band for the ``free``
    parameters (within :data:`BOUNDS` if ``bounded``), the others as in ``params``.
    """
    params = params or DynamicParameters()
    robot = replace(robot or RobotParameters(), latency_frames=latency_frames)
    w = cal.frequencies()
    lo, hi = cal.crossover_band()
    near = (w >= lo) & (w <= hi)

    def trial(x: np.ndarray) -> DynamicParameters:
        return replace(params, **dict(zip(free, (float(v) for v in x), strict=True)))

    def residual(x: np.ndarray) -> np.ndarray:
        model = cal.response(linearisation(trial(x), robot), w, latency_frames * paper.TS)
        db, deg = cal.errors(model, w)
        return np.concatenate([db[near], deg[near] / cal.DEG_PER_DB])

    x0 = [getattr(params, name) for name in free]
    if bounded:
        limits = ([BOUNDS[n][0] for n in free], [BOUNDS[n][1] for n in free])
    else:
        limits = ([1e-3] * len(free), [1e3] * len(free))
    x0 = np.clip(x0, *limits)
    sol = least_squares(residual, x0, bounds=limits)
    best = trial(sol.x)
    return DynamicFit(latency_frames, free, best, quality(best, robot), bounded)


@dataclass(frozen=True)
class DynamicCalibration:
    """:func:`calibrate`'s result: the fit used (physical resistance, the robot's
    latency) and the comparison fits.
    """

    chosen: DynamicFit
    fits: tuple[DynamicFit, ...]


def calibrate(robot: RobotParameters | None = None) -> DynamicCalibration:
    """The gear ratio fitted for the robot's latency, and the comparison fits (other
    latencies; the resistance free within its bounds and without them).
    """
    robot = robot or RobotParameters()
    n = robot.latency_frames
    chosen = fit(n, robot=robot)
    both = ("gear_ratio", "resistance")
    fits = [fit(k, robot=robot) for k in (0, 1, 2) if k != n] + [
        fit(n, both, robot=robot),
        fit(n, both, robot=robot, bounded=False),
    ]
    return DynamicCalibration(chosen, (chosen, *fits))
