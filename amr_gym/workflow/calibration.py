"""Calibration of the kinematic plant to the paper's identified model.

Linearisation. About straight-line following at speed ``v`` (both wheels outside the
dead-zone), with lateral offset ``e`` (left positive) and heading error ``psi``:
``de/dt = v psi``, ``dpsi/dt = omega``, ``omega = turn_gain * M(s) dV`` where
``M(s) = 1 / (tau s + 1)`` is the motors' lag and ``turn_gain = 2 motor_gain / b``. The
camera turns the pose into a centroid, to first order ``y = c_e e + c_psi psi`` (pixels;
``c_e`` px/m and ``c_psi`` px/rad are measured on the camera model by central
differences: :func:`amr_gym.plants.linearisation.camera_sensitivities`), and the frame
reaches the controller ``n`` frames late. Hence

    G_kin(s) = turn_gain (c_psi s + c_e v) / (s^2 (tau s + 1)) exp(-s n Ts),

a double integrator with a zero at ``-c_e v / c_psi`` (the look-ahead ``L = c_psi / c_e``
makes heading visible before position) and the motor pole. Its three free numbers are the
gain ``K = turn_gain c_e v``, the look-ahead time ``a = L / v`` and ``tau``.

Fit. ``K``, ``a``, ``tau`` are fitted to the paper's ``G_ol(jw)`` by least squares of the
dB and degree errors on 60 log-spaced frequencies over ``FIT_BAND`` (errors in the
band around the lead loop's crossover weigh ``CROSSOVER_WEIGHT`` times more), for each
latency of 0, 1 and 2 frames. A double integrator cannot have G_ol's unstable pole
(+0.777 rad/s): below about 1 rad/s the magnitudes part (the identified model is least
certain there too: closed-loop identification).

Which latency. The fit cannot tell a frame of latency from motor lag (both are phase lag
over the band): without latency it is a little closer (cost in the report) but explains
G_ol's phase by a 0.73 s motor lag, and its look-ahead time (1.2 s) puts the seen floor
farther ahead than a webcam looking down from a laptop's lid can. The latency is
therefore fixed from the hardware, not fitted: ``RobotParameters.latency_frames`` (a USB
webcam under Windows XP and Simulink: the frame is exposed and transferred during one
period and processed during the next, about 100 ms), and the fit for that latency is
used.

Physical parameters from the fit. Fixed at their physical estimates: the wheel base, the
motors' dead-zone, the latency, and the camera's height, mount and focal length (a laptop
webcam's field of view). Solved: the nominal speed ``v`` and the camera's tilt, so that
``c_psi / c_e = a v`` (the look-ahead) and ``turn_gain c_e v = K`` (the gain), where
``turn_gain = 2 v / ((V_nominal - dead_zone) b)`` (wheel speed proportional to the
voltage above the dead-zone); then ``metres_per_pixel = 1 / c_e`` (both plants share one
pixel scale) and ``tau`` is the motor lag.

Why the gain is matched this way. A curve of curvature ``kappa`` asks for the turn rate
``v kappa``, i.e. ``dV = kappa b (V_nominal - dead_zone) / 2`` (independent of ``v``;
:meth:`RobotParameters.curvature_voltage`, also the identified plant's curvature
disturbance), and under P or lead (DC gain ``K_P``) a steady centroid error of
``dV / K_P``: that is what makes P lose the tight loop of ``competition`` (Sec. V). Fixing
instead the speed and the pixel scale and solving the dead-zone (an earlier calibration)
matched G_ol as well but put ``V_nominal`` a quarter volt above the dead-zone: a robot
that turned six times more per volt, held every curve with a sixth of that ``dV``, and on
which P completed the lap.

:func:`amr_gym.workflow.calibration_report.write_report` regenerates
``results/calibration.md`` and its figures; the defaults of
:class:`~amr_gym.plants.base.RobotParameters` and
:class:`~amr_gym.world.camera.CameraParameters` are these values, rounded.

This module imports no gymnasium (the report writer imports it lazily for the closed-loop
checks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import control
import numpy as np
from scipy.optimize import least_squares

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.linearisation import camera_sensitivities
from amr_gym.world.camera import CameraParameters

#: Frequency band of the fit and of the reported worst error, rad/s (the issue's band).
FIT_BAND: tuple[float, float] = (0.5, 10.0)
#: Weight of the errors within a factor 2 of the lead loop's crossover.
CROSSOVER_WEIGHT = 3.0
#: A degree of phase error counts as much as this many dB in the fit.
DEG_PER_DB = 3.0
#: Latencies tried by the fit, frames.
LATENCIES: tuple[int, ...] = (0, 1, 2)
#: Band of the stated fit: worst errors allowed within a factor 2 of the lead crossover,
#: for the defaults (checked by the tests).
STATED_MAX_DB = 2.0
STATED_MAX_DEG = 5.0


def identified_tf() -> control.TransferFunction:
    """The paper's ``G_ol(s)``, dV (volts) to centroid (pixels)."""
    return control.tf(list(paper.G_OL_NUM), list(paper.G_OL_DEN))


def lead_tf() -> control.TransferFunction:
    """The paper's continuous lead compensator ``G_c(s)``."""
    return paper.LEAD_GAIN * control.tf(list(paper.LEAD_S_NUM), list(paper.LEAD_S_DEN))


def lead_crossover() -> float:
    """Gain-crossover frequency of ``G_c(s) G_ol(s)``, rad/s."""
    _, _, _, _, wc, _ = control.stability_margins(lead_tf() * identified_tf())
    return float(wc)


def crossover_band() -> tuple[float, float]:
    """Within a factor 2 of the lead loop's crossover, rad/s."""
    wc = lead_crossover()
    return 0.5 * wc, 2.0 * wc


def frequencies(n: int = 60) -> np.ndarray:
    """Log-spaced frequencies over :data:`FIT_BAND`, rad/s."""
    return np.logspace(math.log10(FIT_BAND[0]), math.log10(FIT_BAND[1]), n)


def response(sys: control.TransferFunction, w: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """Complex frequency response of ``sys`` times ``exp(-j w delay)``."""
    return np.asarray(sys(1j * w)).reshape(-1) * np.exp(-1j * w * delay)


def kinematic_tf(
    robot: RobotParameters | None = None, camera: CameraParameters | None = None
) -> control.TransferFunction:
    """The rational part of the kinematic plant's linearisation (delay excluded)."""
    robot = robot or RobotParameters()
    c_e, c_psi = camera_sensitivities(camera, robot)
    v, tau = robot.nominal_speed, robot.motor_time_constant
    num = [robot.turn_gain * c_psi, robot.turn_gain * c_e * v]
    return control.tf(num, [tau, 1.0, 0.0, 0.0])


def kinematic_delay(robot: RobotParameters | None = None) -> float:
    """The camera latency as a delay, seconds."""
    return (robot or RobotParameters()).latency_frames * paper.TS


def _weights(w: np.ndarray) -> np.ndarray:
    lo, hi = crossover_band()
    return np.where((w >= lo) & (w <= hi), CROSSOVER_WEIGHT, 1.0)


def errors(model: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dB and degree errors of a frequency response against ``G_ol(jw)``."""
    ratio = model / response(identified_tf(), w)
    return 20 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio))


@dataclass(frozen=True)
class FitQuality:
    """Worst absolute errors of a model against ``G_ol(jw)``.

    Attributes:
        band_db, band_deg: over :data:`FIT_BAND`.
        crossover_db, crossover_deg: within a factor 2 of the lead loop's crossover.
    """

    band_db: float
    band_deg: float
    crossover_db: float
    crossover_deg: float


def fit_quality(model: np.ndarray, w: np.ndarray) -> FitQuality:
    """:class:`FitQuality` of a frequency response sampled at ``w``."""
    db, deg = errors(model, w)
    lo, hi = crossover_band()
    near = (w >= lo) & (w <= hi)
    return FitQuality(
        float(np.max(np.abs(db))),
        float(np.max(np.abs(deg))),
        float(np.max(np.abs(db[near]))),
        float(np.max(np.abs(deg[near]))),
    )


def quality(
    robot: RobotParameters | None = None, camera: CameraParameters | None = None
) -> FitQuality:
    """How well the kinematic plant's linearisation matches ``G_ol``."""
    w = frequencies()
    model = response(kinematic_tf(robot, camera), w, kinematic_delay(robot))
    return fit_quality(model, w)


@dataclass(frozen=True)
class StructuralFit:
    """Best ``K (a s + 1) / (s^2 (tau s + 1)) exp(-s n Ts)`` for one latency ``n``."""

    latency_frames: int
    gain: float
    lookahead_time: float
    tau: float
    quality: FitQuality
    cost: float


def fit_structure(latency_frames: int) -> StructuralFit:
    """Least-squares fit of the linearisation's structure to ``G_ol`` (see module doc)."""
    w = frequencies()
    s = 1j * w
    target = response(identified_tf(), w)
    weights = np.sqrt(_weights(w))
    delay = np.exp(-s * latency_frames * paper.TS)

    def model(p: np.ndarray) -> np.ndarray:
        k, a, tau = np.exp(p)
        return k * (a * s + 1) / (s * s * (tau * s + 1)) * delay

    def residual(p: np.ndarray) -> np.ndarray:
        ratio = model(p) / target
        return np.concatenate(
            [
                weights * 20 * np.log10(np.abs(ratio)),
                weights * np.degrees(np.angle(ratio)) / DEG_PER_DB,
            ]
        )

    sol = least_squares(residual, np.log([3000.0, 0.5, 0.3]))
    k, a, tau = (float(x) for x in np.exp(sol.x))
    return StructuralFit(latency_frames, k, a, tau, fit_quality(model(sol.x), w), float(sol.cost))


def solve_speed_and_tilt(
    fit: StructuralFit, robot: RobotParameters, camera: CameraParameters
) -> tuple[float, CameraParameters]:
    """The nominal speed and camera tilt for which the robot's linearisation has the
    gain and look-ahead time of ``fit`` (module doc); the other fields as given.
    """
    b, margin = robot.wheel_base, paper.V_NOMINAL - robot.dead_zone
    lo_tilt = 0.5 * camera.vfov + 0.01

    def residual(p: np.ndarray) -> np.ndarray:
        v, tilt = float(p[0]), float(p[1])
        c_e, c_psi = camera_sensitivities(replace(camera, tilt=tilt))
        turn_gain = 2.0 * v / (margin * b)
        return np.array(
            [c_psi / c_e / (fit.lookahead_time * v) - 1.0, turn_gain * c_e * v / fit.gain - 1.0]
        )

    sol = least_squares(
        residual,
        [1.0, lo_tilt + 0.2],
        bounds=([0.05, lo_tilt], [5.0, 0.5 * math.pi - 0.01]),
        xtol=1e-12,
        ftol=1e-12,
    )
    worst = float(np.max(np.abs(residual(sol.x))))
    if worst > 1e-6:
        raise ValueError(
            f"no nominal speed and tilt give the fit's look-ahead time "
            f"{fit.lookahead_time:.3f} s and gain {fit.gain:.0f} with this camera "
            f"(relative residual {worst:.2g}): change the fixed parameters"
        )
    return float(sol.x[0]), replace(camera, tilt=float(sol.x[1]))


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`: the fits per latency, the one used, and the
    physical parameters it implies.
    """

    fits: tuple[StructuralFit, ...]
    chosen: StructuralFit
    robot: RobotParameters
    camera: CameraParameters


def calibrate(
    robot: RobotParameters | None = None, camera: CameraParameters | None = None
) -> Calibration:
    """Fit the linearisation to ``G_ol`` and derive the physical parameters (keeping the
    wheel base, dead-zone and latency of ``robot`` and the height, mount and focal length
    of ``camera``; see the module doc).
    """
    robot = robot or RobotParameters()
    camera = camera or CameraParameters()
    if robot.latency_frames not in LATENCIES:
        raise ValueError(
            f"latency_frames must be one of {LATENCIES} for the calibration, "
            f"got {robot.latency_frames!r}"
        )
    fits = tuple(fit_structure(n) for n in LATENCIES)
    chosen = fits[LATENCIES.index(robot.latency_frames)]
    v, cam = solve_speed_and_tilt(chosen, robot, camera)
    c_e, _ = camera_sensitivities(cam)
    new_robot = replace(
        robot, nominal_speed=v, metres_per_pixel=1.0 / c_e, motor_time_constant=chosen.tau
    )
    return Calibration(fits, chosen, new_robot, cam)


def discrete_plant(
    robot: RobotParameters | None = None, camera: CameraParameters | None = None
) -> control.TransferFunction:
    """The linearisation sampled by zero-order hold at ``Ts``, latency included."""
    robot = robot or RobotParameters()
    plant = control.c2d(kinematic_tf(robot, camera), paper.TS, "zoh")
    if robot.latency_frames:
        plant = plant * control.tf([1.0], [1.0] + [0.0] * robot.latency_frames, paper.TS)
    return plant


def linear_closed_loop(
    controller: control.TransferFunction,
    t: np.ndarray,
    reference: np.ndarray,
    robot: RobotParameters | None = None,
    camera: CameraParameters | None = None,
) -> np.ndarray:
    """Centroid predicted by the linearised discrete loop ``controller * plant`` under
    unit negative feedback for the reference samples ``reference`` at times ``t``.
    """
    loop = control.feedback(controller * discrete_plant(robot, camera), 1)
    resp = control.forced_response(loop, T=t, U=np.asarray(reference) - paper.REFERENCE_PX)
    return paper.REFERENCE_PX + np.asarray(resp.outputs).reshape(-1)
