"""The dynamic plant's physical parameters and the closed forms they imply.

:class:`DynamicParameters` holds the rigid-body robot of :mod:`amr_gym.plants.dynamic`:
the chassis (a laptop on a frame), two driven wheels, a caster, two DC gear motors and
the floor's friction. The functions here are the model's closed forms, independent of the
pymunk simulation that integrates it (the tests compare the two):

- :meth:`DynamicParameters.motor_force`: a motor's force at the wheel's contact point,
  ``A V - B u`` (armature current through ``R``, back-EMF, viscous friction);
- :meth:`DynamicParameters.steady_speed` / :meth:`DynamicParameters.dead_zone`: the
  straight-line steady state and the breakaway voltage that static friction implies;
- :func:`steady_turn`: the steady circle of two constant voltages (no slip);
- :func:`coast`: distance and time to stop with the motors disconnected;
- :meth:`DynamicParameters.kinematic_equivalent`: the :class:`RobotParameters` of the
  kinematic plant with the same steady states and the same steering lag.

Every default, with its source or reason, is in the class docstring.

This module imports no gymnasium and no pymunk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from amr_gym import paper
from amr_gym.plants.base import RobotParameters

#: Standard gravity, m/s^2.
GRAVITY = 9.81


@dataclass(frozen=True)
class DynamicParameters:
    """Physical parameters of the rigid-body robot (SI units; estimates, reasons below).

    Args:
        mass: chassis mass, kg. A 2007 laptop (2.5 kg, a 14-15 inch machine of the time)
            on an aluminium frame with two screwdriver drives and their NiCd packs (1 kg).
        yaw_inertia: about the centre of mass, kg m^2. The laptop as a 0.34 x 0.25 m plate
            (0.037), the two drives and wheels (0.25 kg each) at +-0.22 m (0.024), the
            frame and batteries (0.005).
        cg_x: centre of mass ahead of the wheel axle, m (negative: behind, towards the
            caster): the batteries sit low over the axle, the laptop a little behind it.
        caster_x: the swivel caster's contact point ahead of the axle, m (behind it: the
            webcam looks ahead over the front).
        wheel_radius: m. A 100 mm plastic wheel with a rubber tyre.
        wheel_inertia: one wheel and hub about its axle, kg m^2 (80 g, ``m r^2 / 2``).
        gear_ratio: motor turns per wheel turn. A cordless drill's two-stage planetary
            gearbox; fitted within [10, 80] (:mod:`amr_gym.workflow.dynamic_calibration`).
        motor_constant: back-EMF constant, V s/rad, equal to the torque constant in N m/A
            (SI). A 3.6 V screwdriver motor (RS-380 class), about 16,000 rpm at no load.
        resistance: armature circuit resistance, ohm: the motor's winding and brushes
            (0.15) plus the driver, the battery pack and the wiring (0.1). The armature
            inductance is left out: ``L / R`` is well under a millisecond, a tenth of a
            physics sub-step.
        rotor_inertia: motor rotor, kg m^2 (an RS-380's 1.5 g cm^2... 16 g cm^2 class).
        coulomb_torque: the motor and gearbox's Coulomb friction at the motor shaft, N m:
            about 0.2 A of no-load current times the torque constant at low speed. Static
            friction is taken equal to it (no Stribeck peak).
        viscous_torque: viscous friction at the motor shaft, N m per rad/s.
        friction: tyre-floor friction coefficient ``mu`` (rubber on a painted hall floor);
            a friction patch (:mod:`amr_gym.world.friction`) scales it where it lies.
        rolling_resistance: rolling-resistance coefficient of the wheels and the caster.

    Derived quantities are properties (never stored twice).
    """

    mass: float = 3.5
    yaw_inertia: float = 0.066
    cg_x: float = -0.03
    caster_x: float = -0.25
    wheel_radius: float = 0.05
    wheel_inertia: float = 1.0e-4
    gear_ratio: float = 44.0
    motor_constant: float = 2.0e-3
    resistance: float = 0.25
    rotor_inertia: float = 1.5e-6
    coulomb_torque: float = 4.0e-4
    viscous_torque: float = 1.0e-7
    friction: float = 0.6
    rolling_resistance: float = 0.015

    def __post_init__(self) -> None:
        signed: tuple[str, ...] = ("cg_x", "caster_x")
        nonnegative: tuple[str, ...] = ("coulomb_torque", "viscous_torque")
        nonnegative += ("rolling_resistance", "rotor_inertia")
        for f in fields(self):
            value = getattr(self, f.name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            ok = ok and math.isfinite(value)
            if f.name in signed:
                kind = "a finite number"
            elif f.name in nonnegative:
                kind, ok = "a finite number >= 0", ok and value >= 0
            else:
                kind, ok = "a positive finite number", ok and value > 0
            if not ok:
                raise ValueError(f"{f.name} must be {kind}, got {value!r}")
        if not (self.caster_x < self.cg_x < 0.0 or 0.0 < self.cg_x < self.caster_x):
            raise ValueError(
                f"the centre of mass must lie between the axle and the caster "
                f"(cg_x strictly between 0 and caster_x), got cg_x={self.cg_x!r}, "
                f"caster_x={self.caster_x!r}"
            )

    # --- loads -------------------------------------------------------------------------
    @property
    def caster_load(self) -> float:
        """Normal force on the caster, N (static moments about the axle)."""
        return self.mass * GRAVITY * self.cg_x / self.caster_x

    @property
    def wheel_load(self) -> float:
        """Normal force on each driven wheel, N."""
        return 0.5 * (self.mass * GRAVITY - self.caster_load)

    # --- drivetrain, at the wheel's contact point --------------------------------------
    @property
    def wheel_mass(self) -> float:
        """The wheel's spin inertia as a mass at its rim, kg: ``(J_w + N^2 J_r) / r^2``."""
        n, r = self.gear_ratio, self.wheel_radius
        return (self.wheel_inertia + n * n * self.rotor_inertia) / (r * r)

    @property
    def force_per_volt(self) -> float:
        """``A``: motor force at the contact point per volt at stall, N/V."""
        return self.gear_ratio * self.motor_constant / (self.resistance * self.wheel_radius)

    @property
    def damping(self) -> float:
        """``B``: force lost per m/s of rim speed (back-EMF and viscous), N s/m."""
        n, r, k = self.gear_ratio, self.wheel_radius, self.motor_constant
        return n * n * (k * k / self.resistance + self.viscous_torque) / (r * r)

    @property
    def wheel_coulomb_force(self) -> float:
        """Coulomb friction of one wheel's drive at its contact point, N: the gearbox and
        motor friction plus the wheel's rolling resistance.
        """
        gear = self.gear_ratio * self.coulomb_torque / self.wheel_radius
        return gear + self.rolling_resistance * self.wheel_load

    @property
    def caster_drag(self) -> float:
        """Rolling resistance of the caster, N."""
        return self.rolling_resistance * self.caster_load

    def motor_force(self, voltage: float | None, rim_speed: float) -> float:
        """Force of a motor at ``voltage`` (None: disconnected) on its wheel's rim moving
        at ``rim_speed`` m/s, N, before Coulomb friction.
        """
        viscous = self.gear_ratio**2 * self.viscous_torque / self.wheel_radius**2
        if voltage is None:
            return -viscous * rim_speed
        return self.force_per_volt * voltage - self.damping * rim_speed

    # --- steady states -----------------------------------------------------------------
    @property
    def resisting_force(self) -> float:
        """Coulomb force one motor must overcome on a straight line, N: its drive's
        friction and half the caster's drag.
        """
        return self.wheel_coulomb_force + 0.5 * self.caster_drag

    @property
    def dead_zone(self) -> float:
        """Breakaway voltage on a straight line, V: static friction over ``A``."""
        return self.resisting_force / self.force_per_volt

    @property
    def speed_per_volt(self) -> float:
        """Steady speed per volt above the dead-zone, m/s/V: ``A / B``."""
        return self.force_per_volt / self.damping

    def steady_speed(self, voltage: float = paper.V_NOMINAL) -> float:
        """Steady straight-line speed with ``voltage`` on both motors, m/s (closed form)."""
        v = min(max(voltage, -paper.V_MAX), paper.V_MAX)
        excess = abs(v) - self.dead_zone
        return math.copysign(excess * self.speed_per_volt, v) if excess > 0 else 0.0

    def steering_inertia(self, wheel_base: float) -> float:
        """Yaw inertia a differential force accelerates with no slip, about the axle's
        midpoint (where a pure turn pivots), wheels' spin included, kg m^2:
        ``I + m cg_x^2 + m_w b^2 / 2``.
        """
        return self.yaw_inertia + self.mass * self.cg_x**2 + 0.5 * self.wheel_mass * wheel_base**2

    def steering_damping(self, wheel_base: float, speed: float | None = None) -> float:
        """Yaw damping with no slip at ``speed`` (default: the nominal), N m s/rad:
        ``B b^2 / 2`` from the motors plus ``m cg_x v``: the centripetal force at a centre
        of mass behind the axle turns the robot further into the curve (it lowers the
        damping), one ahead of it steadies the robot.
        """
        v = self.steady_speed(paper.V_NOMINAL) if speed is None else speed
        return 0.5 * self.damping * wheel_base**2 + self.mass * self.cg_x * v

    def turn_gain(self, wheel_base: float, speed: float | None = None) -> float:
        """Steady turn rate per volt of dV with no slip, rad/s/V (linearised)."""
        return self.force_per_volt * wheel_base / self.steering_damping(wheel_base, speed)

    def steering_time_constant(self, wheel_base: float, speed: float | None = None) -> float:
        """Lag from dV to turn rate with no slip, s: inertia over damping."""
        return self.steering_inertia(wheel_base) / self.steering_damping(wheel_base, speed)

    @property
    def speed_inertia(self) -> float:
        """Mass per wheel that a common force accelerates with no slip, kg."""
        return self.wheel_mass + 0.5 * self.mass

    def kinematic_equivalent(self, robot: RobotParameters | None = None) -> RobotParameters:
        """``robot`` (wheel base, pixel scale, latency) with the kinematic plant's motor
        fields that this drivetrain implies: the same speed at ``V_nominal``, dead-zone and
        steering lag. The kinematic plant with these follows nearly the same path in the
        no-slip limit: it lacks the common-mode lag (which dV does not excite), the
        caster, and the centre of mass's effect on the turn gain (``m cg_x v`` in
        :meth:`steering_damping`; a few per cent).
        """
        robot = robot or RobotParameters()
        return replace(
            robot,
            nominal_speed=self.steady_speed(paper.V_NOMINAL),
            dead_zone=self.dead_zone,
            motor_time_constant=self.steering_time_constant(robot.wheel_base),
        )


def _drag_direction(v: float, omega: float, x: float) -> tuple[float, float]:
    """Unit velocity of the body point ``(x, 0)`` moving at ``v`` forward and ``omega``."""
    vx, vy = v, omega * x
    norm = math.hypot(vx, vy)
    return (vx / norm, vy / norm) if norm > 0 else (0.0, 0.0)


def steady_turn(
    params: DynamicParameters, wheel_base: float, v_right: float, v_left: float
) -> tuple[float, float, float]:
    """The steady no-slip motion with constant motor voltages (closed form, solved by
    fixed-point iteration on the caster's drag direction).

    In the body frame (origin at the axle's midpoint) the centre of mass ``(cg_x, 0)``
    accelerates at ``omega^2`` towards the turn centre ``(0, v / omega)``; the wheels'
    longitudinal forces ``A V - B u - F_c`` (rim speeds ``v -+ omega b / 2``), the caster's
    drag and the lateral force at the axle balance that, and their moments about the
    centre of mass vanish. Valid while both wheels turn forwards.

    Returns:
        ``(v, omega, lateral)``: axle speed m/s, turn rate rad/s, and the total lateral
        force the wheels must supply, N (compare with ``mu`` times their load).
    """
    p, b = params, wheel_base
    a, bb, fc, m, xg = p.force_per_volt, p.damping, p.wheel_coulomb_force, p.mass, p.cg_x
    d = p.caster_drag
    v, omega = p.steady_speed(0.5 * (v_right + v_left)), 0.0
    for _ in range(200):
        dx, dy = _drag_direction(v, omega, p.caster_x)
        # forward: A(Vr+Vl) - 2 B v - 2 Fc - d dx = -m omega^2 xg
        v_new = (a * (v_right + v_left) - 2 * fc - d * dx + m * omega * omega * xg) / (2 * bb)
        # lateral force at the axle: Y = m (omega v + ...) ; centripetal of the CoM
        lateral = m * omega * v_new + d * dy
        # moment about the CoM: (Fr - Fl) b/2 - xg Y + (xc - xg)(-d dy) = 0, with
        # Fr - Fl = A (Vr - Vl) - B omega b
        omega_new = a * (v_right - v_left) - 2 * (xg * lateral + (p.caster_x - xg) * d * dy) / b
        omega_new /= bb * b
        if abs(v_new - v) < 1e-13 and abs(omega_new - omega) < 1e-13:
            break
        v, omega = v_new, omega_new
    dx, dy = _drag_direction(v, omega, p.caster_x)
    return v, omega, m * omega * v + d * dy


def coast(params: DynamicParameters, speed: float) -> tuple[float, float]:
    """Straight-line coast from ``speed`` (m/s) with both motors disconnected: the robot
    and the wheels' spin decelerate under Coulomb friction ``F0`` (both drives and the
    caster) and the viscous friction ``c u``: ``M du/dt = -F0 - c u``.

    Returns:
        ``(time, distance)`` to standstill, s and m.
    """
    p = params
    total_mass = p.mass + 2.0 * p.wheel_mass
    f0 = 2.0 * p.wheel_coulomb_force + p.caster_drag
    c = 2.0 * p.gear_ratio**2 * p.viscous_torque / p.wheel_radius**2
    if c == 0.0:
        return total_mass * speed / f0, 0.5 * total_mass * speed**2 / f0
    ratio = math.log1p(c * speed / f0)
    return total_mass / c * ratio, total_mass / c * (speed - f0 / c * ratio)
