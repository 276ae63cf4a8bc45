"""The dynamic plant: a rigid-body robot in pymunk with DC motors, wheel friction and slip.

The env's ``plant="dynamic"``. The kinematic plant (:mod:`amr_gym.plants.kinematic`)
assumes wheels that never slip on a body without inertia; this one integrates forces.
Its parameters, with their sources, are :class:`~amr_gym.plants.drivetrain.DynamicParameters`
(the env's ``dynamics=``); its closed forms (steady states, coasting) are
:mod:`amr_gym.plants.drivetrain`.

Modelling choices:

- **Chassis**: one ``pymunk.Body`` in the floor's plane (top-down, no gravity in the
  plane), its origin at the axle's midpoint (the pose the camera and the track use), its
  centre of gravity at ``cg_x``. Normal loads are the static ones (moments about the
  axle); the load transfer of braking and cornering (about 10 % at the competition loop's
  0.3 g) is neglected.
- **Wheel spin as a body**: each driven wheel's spin is a pymunk body of mass
  ``(J_wheel + N^2 J_rotor) / r^2`` (the spin inertia at the rim) that moves along the
  wheel's heading at the rim speed ``u = r omega``. A groove joint to the ground holds its
  lateral velocity at zero (the ground takes the tyre's lateral force); it is re-aligned
  with the chassis each sub-step, keeping ``u``. The wheel's spin thus enters pymunk's
  solver with the chassis, so the stiff wheel-ground coupling is solved implicitly.
- **Tyres**: a pivot joint between the chassis's wheel point and the wheel's spin body
  with ``max_bias = 0`` and ``max_force = mu N`` (Chipmunk's top-down friction idiom):
  it drives the slip velocity (contact-point velocity minus ``u`` along the heading) to
  zero, and pymunk clamps the impulse *vector*, so longitudinal and lateral force share
  one friction circle ``|F| <= mu N``. Below it the tyre does not slip (a rigid tyre: no
  slip stiffness, no relaxation length); above it, it slides with the Coulomb force.
  How the two wheels split a lateral force is left to the solver (the split is not
  determined by rigid tyres).
- **Caster**: a swivel caster that aligns at once: no lateral force, a rolling
  resistance ``c_rr N`` opposite its contact point's velocity, as a pivot joint to the
  ground with ``max_force = c_rr N`` (Coulomb: it stops, it does not creep).
- **DC motors**: armature current ``(V - k omega_m) / R`` (inductance neglected: ``L/R``
  under a millisecond), torque ``k i``, gearbox ``N``, viscous friction at the shaft, all
  applied as a force on the wheel's spin body, explicitly per sub-step (the electrical
  lag ``J R / k^2`` of the spin body alone is about 90 ms, far above the sub-step).
  ``V_right/left = V_nominal +- dV``, saturated at ``+-V_max``.
- **Coulomb and static friction**: the gearbox and motor's Coulomb torque and the wheel's
  rolling resistance act on the spin body through a second groove joint, across the
  heading, with ``max_force`` the friction force: a 1-D Coulomb friction that pymunk's
  solver applies implicitly, so a wheel whose drive force is below it stays still. The
  dead-zone comes from that, not from a formula: ``dead_zone = F_c R r / (N k)``
  (:attr:`DynamicParameters.dead_zone`, 0.09 V with the defaults).
- **Friction patches** (opt-in, a condition: :mod:`amr_gym.world.friction`): where a
  wheel's contact point lies on a patch, its tyre's ``max_force`` is ``mu_scale mu N``,
  looked up at each sub-step from the contact point at its start (the friction circle
  shrinks; nothing else changes). Off every patch the limit is ``mu N`` exactly, so a run
  is bit for bit the run without patches until a wheel reaches one. The caster's and the
  wheels' rolling resistance stay (rolling, not sliding, friction). Of the other
  conditions the plant applies none (the env adds the measurement noise): its robot is
  :class:`DynamicParameters`, not a drawn :class:`RobotParameters`.
- **Integration**: ``Space.step(ts / substeps)`` at a fixed rate (200 Hz by default), the
  voltages held over the control period (zero-order hold); ``SOLVER_ITERATIONS``
  iterations of pymunk's impulse solver.
- **Camera, latency, centroid**: those of the kinematic plant: :class:`DynamicRobot`
  is a :class:`~amr_gym.plants.kinematic.KinematicRobot` whose drive is
  :class:`RigidBodyDrive` (same frames queue, ``latency_frames``, ``TrackCamera``).

Pickling and copying: pymunk pickles a space's bodies but not the joints' cached impulses
its solver warm-starts from, so a pickled space would continue differently in the last
bits. :class:`RigidBodyDrive` therefore pickles no pymunk object: it keeps the start of the
episode and the voltages it was given since, and a copy rebuilds its space and replays
them (deterministic, so the copy continues bit for bit; at most one episode of steps,
about a second).

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import pymunk

try:  # pymunk's cffi library: the fast path of the sub-step loop (module doc)
    from pymunk._chipmunk import lib as _cp
except ImportError:  # pragma: no cover - a pymunk without it takes the public path
    _cp = None

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.drivetrain import DynamicParameters
from amr_gym.plants.kinematic import DEFAULT_SUBSTEPS, KinematicRobot
from amr_gym.world.camera import CameraParameters
from amr_gym.world.friction import FrictionPatch, friction_scale
from amr_gym.world.geometry import Pose, wrap_angle

if TYPE_CHECKING:
    from amr_gym.plants.conditions import World

#: Iterations of pymunk's solver per sub-step (10: the closed-form tests hold as well
#: as with 20 or 100, at 3.5 us a sub-step instead of 5.5).
SOLVER_ITERATIONS = 10
#: Whether the sub-steps call Chipmunk's body accessors directly (same results).
FAST_PATH = True
#: Half-length of the grooves that hold the spin bodies, m (longer than any run).
_GROOVE = 1.0e6


class _Wheel:
    """One driven wheel: its spin body and the three joints that tie it in.

    ``rail`` is a kinematic body turned to the wheels' heading each sub-step; the hold
    groove runs along its x axis and the Coulomb groove along its y axis, long enough
    that the spin body never reaches their ends (with ``max_bias = 0`` positions do not
    matter, only velocities).
    """

    def __init__(self, space, chassis, rail, side: float, p, b: float):
        self.anchor = (0.0, side * 0.5 * b)
        self.body = pymunk.Body(p.wheel_mass, math.inf)
        self.body.position = chassis.local_to_world(self.anchor)
        self.tyre = pymunk.PivotJoint(chassis, self.body, self.anchor, (0.0, 0.0))
        self.hold = pymunk.GrooveJoint(rail, self.body, (-_GROOVE, 0), (_GROOVE, 0), (0, 0))
        self.coulomb = pymunk.GrooveJoint(rail, self.body, (0, -_GROOVE), (0, _GROOVE), (0, 0))
        self.tyre.max_force = p.friction * p.wheel_load
        self.coulomb.max_force = p.wheel_coulomb_force
        for joint in (self.tyre, self.hold, self.coulomb):
            joint.max_bias = 0.0
            joint.collide_bodies = False
        space.add(self.body, self.tyre, self.hold, self.coulomb)

    def slip(self, chassis: pymunk.Body, rim_speed: float) -> tuple[float, float]:
        """Contact-point slip velocity in the chassis frame (longitudinal, lateral), m/s."""
        vx, vy = chassis.velocity_at_local_point(self.anchor)
        c, s = math.cos(chassis.angle), math.sin(chassis.angle)
        return vx * c + vy * s - rim_speed, -vx * s + vy * c


class RigidBodyDrive:
    """The rigid-body robot in a pymunk space, stepped one control period at a time (the
    drive of :class:`DynamicRobot`; same ``reset(pose)``, ``step(dv)``, ``pose`` as
    :class:`~amr_gym.plants.kinematic.DifferentialDrive`).

    Args:
        robot: the wheel base (the other fields are the camera's and the latency's).
        params: the physical parameters.
        ts: control period, seconds.
        substeps: pymunk steps per control period.
    """

    def __init__(
        self,
        robot: RobotParameters | None = None,
        params: DynamicParameters | None = None,
        ts: float = paper.TS,
        substeps: int = DEFAULT_SUBSTEPS,
    ) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
            raise ValueError(f"ts must be a positive finite number, got {ts!r}")
        if params is not None and not isinstance(params, DynamicParameters):
            raise TypeError(f"params must be DynamicParameters, got {type(params).__name__}")
        self.robot = robot or RobotParameters()
        self.params = params or DynamicParameters()
        self.ts = float(ts)
        self.substeps = substeps
        self.dt = self.ts / substeps
        #: The floor's friction patches (:mod:`amr_gym.world.friction`), none by default.
        self.friction_patches: tuple[FrictionPatch, ...] = ()
        #: The factor on ``mu`` under the right and left tyres at the last sub-step.
        self.grip_scales = (1.0, 1.0)
        self.reset(Pose(0.0, 0.0, 0.0))

    def _build(self) -> None:
        p = self.params
        self.space = space = pymunk.Space()
        space.iterations = SOLVER_ITERATIONS
        yaw = p.yaw_inertia
        self.chassis = chassis = pymunk.Body(p.mass, yaw)
        chassis.center_of_gravity = (p.cg_x, 0.0)
        space.add(chassis)
        self.rail = rail = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        space.add(rail)
        b = self.robot.wheel_base
        self.right = _Wheel(space, chassis, rail, -1.0, p, b)
        self.left = _Wheel(space, chassis, rail, 1.0, p, b)
        self.caster = pymunk.PivotJoint(space.static_body, chassis, (0.0, 0.0), (p.caster_x, 0))
        self.caster.max_bias = 0.0
        self.caster.max_force = p.caster_drag
        space.add(self.caster)

    def reset(self, pose: Pose, speed: float | None = None) -> None:
        """Place the robot at ``pose`` moving straight at ``speed`` (default: the steady
        speed at ``V_nominal``), wheels rolling, solver state cleared.
        """
        self._build()
        self._history: list = [(pose, speed)]  # the episode so far, for pickling
        v = self.params.steady_speed(paper.V_NOMINAL) if speed is None else float(speed)
        chassis = self.chassis
        chassis.position = (pose.x, pose.y)
        chassis.angle = pose.theta
        chassis.velocity = (v * math.cos(pose.theta), v * math.sin(pose.theta))
        chassis.angular_velocity = 0.0
        self._u = [v, v]
        self.grip_scales = (1.0, 1.0)
        self.voltages: tuple[float | None, float | None] = (paper.V_NOMINAL, paper.V_NOMINAL)

    @property
    def pose(self) -> Pose:
        """Pose of the axle's midpoint."""
        x, y = self.chassis.position
        return Pose(float(x), float(y), wrap_angle(float(self.chassis.angle)))

    @property
    def rim_speeds(self) -> tuple[float, float]:
        """``(right, left)`` rim speeds ``r omega``, m/s."""
        return self._u[0], self._u[1]

    @property
    def speed(self) -> float:
        """Forward speed of the axle's midpoint, m/s."""
        vx, vy = self.chassis.velocity_at_local_point((0.0, 0.0))
        a = self.chassis.angle
        return vx * math.cos(a) + vy * math.sin(a)

    @property
    def lateral_speed(self) -> float:
        """Sideways speed of the axle's midpoint (left positive), m/s: zero without slip."""
        vx, vy = self.chassis.velocity_at_local_point((0.0, 0.0))
        a = self.chassis.angle
        return -vx * math.sin(a) + vy * math.cos(a)

    @property
    def turn_rate(self) -> float:
        """Yaw rate, rad/s (positive: to the left)."""
        return float(self.chassis.angular_velocity)

    def slips(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Slip velocities (longitudinal, lateral) of the right and left tyres, m/s."""
        u_r, u_l = self._u
        return self.right.slip(self.chassis, u_r), self.left.slip(self.chassis, u_l)

    def step_voltages(self, v_right: float | None, v_left: float | None) -> None:
        """Hold the motor voltages (None: motor disconnected) for one control period."""
        self._history.append((v_right, v_left))
        sat = paper.V_MAX
        volts = tuple(
            None if v is None else min(max(float(v), -sat), sat) for v in (v_right, v_left)
        )
        self.voltages = (volts[0], volts[1])
        p = self.params
        # The motor force is a V - b u over the period (DynamicParameters.motor_force).
        gains = [
            (0.0, p.motor_force(None, 1.0)) if v is None else (p.force_per_volt * v, p.damping)
            for v in volts
        ]
        (a_r, b_r), (a_l, b_l) = gains
        b_r, b_l = abs(b_r), abs(b_l)
        if _cp is None or not FAST_PATH:
            self._u = _substeps_public(self, a_r, b_r, a_l, b_l)
        else:
            self._u = _substeps_cffi(self, a_r, b_r, a_l, b_l)

    def step(self, dv: float) -> None:
        """Apply ``V_nominal + dv`` to the right motor and ``V_nominal - dv`` to the left."""
        self.step_voltages(paper.V_NOMINAL + dv, paper.V_NOMINAL - dv)

    def tyre_limits(self, x: float, y: float, angle: float) -> tuple[float, float]:
        """Friction limits ``mu_scale mu N`` of the right and left tyres, N, with the axle's
        midpoint at ``(x, y)`` and the chassis at ``angle`` (sets :attr:`grip_scales`).
        """
        hb = 0.5 * self.robot.wheel_base
        c, s = math.cos(angle), math.sin(angle)
        patches = self.friction_patches
        right = friction_scale(patches, x + s * hb, y - c * hb)
        left = friction_scale(patches, x - s * hb, y + c * hb)
        self.grip_scales = (right, left)
        grip = self.params.friction * self.params.wheel_load
        return grip * right, grip * left

    _PYMUNK = ("space", "chassis", "rail", "right", "left", "caster")

    def __getstate__(self) -> dict:
        """Everything but the pymunk objects (rebuilt by replaying :attr:`_history`)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._PYMUNK}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        history = self._history
        (pose, speed), steps = history[0], history[1:]
        self.reset(pose, speed)
        for v_right, v_left in steps:
            self.step_voltages(v_right, v_left)


def _substeps_public(drive: RigidBodyDrive, a_r, b_r, a_l, b_l) -> list[float]:
    """The sub-step loop through pymunk's public API (the reference of the fast path)."""
    chassis, rail, space, dt = drive.chassis, drive.rail, drive.space, drive.dt
    right, left = drive.right.body, drive.left.body
    u_r, u_l = drive._u
    kick = dt / drive.params.wheel_mass
    patches = bool(drive.friction_patches)
    for _ in range(drive.substeps):
        if patches:
            x, y = chassis.position
            drive.right.tyre.max_force, drive.left.tyre.max_force = drive.tyre_limits(
                x, y, chassis.angle
            )
        # pymunk moves the bodies before it solves the joints: the wheels are held along
        # the heading after that move, so the two tyres' lateral constraints agree
        # (along the heading before it, they fight).
        heading = chassis.angle + chassis.angular_velocity * dt
        c, s = math.cos(heading), math.sin(heading)
        rail.angle = heading
        # The motor's force over the sub-step as the velocity it adds (what pymunk's
        # velocity integration would do with it: v + f dt / m).
        u_r += (a_r - b_r * u_r) * kick
        u_l += (a_l - b_l * u_l) * kick
        right.velocity = (u_r * c, u_r * s)
        left.velocity = (u_l * c, u_l * s)
        space.step(dt)
        x, y = right.velocity
        u_r = x * c + y * s
        x, y = left.velocity
        u_l = x * c + y * s
    return [u_r, u_l]


def _substeps_cffi(drive: RigidBodyDrive, a_r, b_r, a_l, b_l) -> list[float]:
    """:func:`_substeps_public`, the same operations in the same order, with the body
    accessors called on pymunk's Chipmunk library directly (a pymunk property costs
    about 2.4 us, the call it wraps 0.7 us; most of the step was those wrappers). The
    first sub-step goes through ``Space.step`` (its checks and bookkeeping of bodies
    added or removed); the others call ``cpSpaceStep`` itself: nothing is added, removed
    or called back during a period.
    """
    lib, space, dt = _cp, drive.space, drive.dt
    handle = space._space
    chassis, rail = drive.chassis._body, drive.rail._body
    right, left = drive.right.body._body, drive.left.body._body
    u_r, u_l = drive._u
    kick = dt / drive.params.wheel_mass
    heading = lib.cpBodyGetAngle(chassis)
    tyres = drive.right.tyre._constraint, drive.left.tyre._constraint
    patches = bool(drive.friction_patches)
    for k in range(drive.substeps):
        if patches:
            p = lib.cpBodyGetPosition(chassis)
            f_r, f_l = drive.tyre_limits(p.x, p.y, lib.cpBodyGetAngle(chassis))
            lib.cpConstraintSetMaxForce(tyres[0], f_r)
            lib.cpConstraintSetMaxForce(tyres[1], f_l)
        # The chassis's angle is last sub-step's heading: pymunk moved it to exactly that
        # (``a + w dt``; no bias velocities with ``max_bias = 0``).
        heading = heading + lib.cpBodyGetAngularVelocity(chassis) * dt
        c, s = math.cos(heading), math.sin(heading)
        lib.cpBodySetAngle(rail, heading)
        u_r += (a_r - b_r * u_r) * kick
        u_l += (a_l - b_l * u_l) * kick
        lib.cpBodySetVelocity(right, (u_r * c, u_r * s))
        lib.cpBodySetVelocity(left, (u_l * c, u_l * s))
        if k:
            lib.cpSpaceStep(handle, dt)
        else:
            space.step(dt)
        v = lib.cpBodyGetVelocity(right)
        u_r = v.x * c + v.y * s
        v = lib.cpBodyGetVelocity(left)
        u_l = v.x * c + v.y * s
    return [u_r, u_l]


class DynamicRobot(KinematicRobot):
    """The rigid-body robot on a track, seen through its camera: the env's
    ``plant="dynamic"``.

    The kinematic plant's camera, latency and centroid paths (inherited) with
    :class:`RigidBodyDrive` as the drive.

    Args:
        track: the track to drive.
        robot: wheel base, pixel scale and latency (its motor fields are the kinematic
            plant's and are not used: the motors are ``params``).
        camera: the camera.
        ts: control period, seconds.
        substeps: pymunk steps per control period.
        centroid_method: ``"fast"``, ``"raster"`` or ``"threshold"``.
        params: the physical parameters (default :class:`DynamicParameters`).
    """

    def __init__(
        self,
        track,
        robot: RobotParameters | None = None,
        camera: CameraParameters | None = None,
        ts: float = paper.TS,
        substeps: int = DEFAULT_SUBSTEPS,
        centroid_method: str = "fast",
        params: DynamicParameters | None = None,
    ) -> None:
        super().__init__(track, robot, camera, ts, substeps, centroid_method)
        self.drive: RigidBodyDrive = RigidBodyDrive(  # type: ignore[assignment]
            self.robot, params, ts, substeps
        )
        self.params = self.drive.params
        self.reset()

    def reset(self, offset_px: float = 0.0, world: World | None = None) -> None:
        """:meth:`KinematicRobot.reset` with the world's friction patches on the floor.

        Raises:
            ValueError: a world with effects this plant does not apply (anything but
                friction patches and measurement noise, or another robot or camera).
        """
        patches: tuple[FrictionPatch, ...] = ()
        if world is not None:
            from amr_gym.plants import PLANTS
            from amr_gym.plants.conditions import check_plant

            spec = PLANTS["dynamic"]
            check_plant(
                world,
                spec.camera,
                spec.effects,
                plant=spec.name,
                robot=self._base_robot,
                camera_params=self._base_camera.params,
            )
            patches = world.friction_patches
        self.drive.friction_patches = patches
        super().reset(offset_px)
