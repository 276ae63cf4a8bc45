"""The nonlinear robot: motors, differential-drive kinematics, sub-steps, latency.

Reference values are closed forms: straight line ``x = v t``; spin in place
``theta = 2 v t / b``; circle of radius ``R = b (v_r + v_l) / (2 (v_r - v_l))``; first-order
lag ``1 - exp(-t / tau)``.
"""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.kinematic import (
    DifferentialDrive,
    KinematicRobot,
    advance_arc,
    wheel_speed_target,
)
from amr_gym.world.geometry import Pose
from amr_gym.world.tracks import make_track

ROBOT = RobotParameters()


def test_motor_dead_zone_and_saturation():
    dz, km = ROBOT.dead_zone, ROBOT.motor_gain
    assert wheel_speed_target(0.0, ROBOT) == 0.0
    assert wheel_speed_target(0.99 * dz, ROBOT) == 0.0
    assert wheel_speed_target(-0.99 * dz, ROBOT) == 0.0
    assert_allclose(wheel_speed_target(paper.V_NOMINAL, ROBOT), ROBOT.nominal_speed)
    assert_allclose(wheel_speed_target(-2.0, ROBOT), -(2.0 - dz) * km)
    # Saturation at +-V_max: more voltage changes nothing.
    assert wheel_speed_target(7.0, ROBOT) == wheel_speed_target(paper.V_MAX, ROBOT)
    assert wheel_speed_target(-9.0, ROBOT) == -wheel_speed_target(paper.V_MAX, ROBOT)


def test_derived_gains_are_properties_of_the_fields():
    r = dataclasses.replace(ROBOT, dead_zone=0.5)
    assert_allclose(r.motor_gain, r.nominal_speed / (paper.V_NOMINAL - 0.5))
    assert_allclose(r.turn_gain, 2 * r.motor_gain / r.wheel_base)


def test_equal_wheel_speeds_go_straight_v_t():
    drive = DifferentialDrive(ROBOT, substeps=7)
    start = Pose(1.0, -2.0, 0.3)
    drive.reset(start)
    steps = 40
    for _ in range(steps):
        drive.step(0.0)
    d = ROBOT.nominal_speed * steps * paper.TS
    assert_allclose(
        [drive.pose.x, drive.pose.y, drive.pose.theta],
        [1.0 + d * math.cos(0.3), -2.0 + d * math.sin(0.3), 0.3],
        atol=1e-12,
    )


def test_opposite_wheel_speeds_spin_in_place():
    drive = DifferentialDrive(ROBOT)
    v = wheel_speed_target(2.0, ROBOT)
    drive.reset(Pose(0.5, 0.5, 0.0), v_right=v, v_left=-v)
    steps = 10
    for _ in range(steps):
        drive.step_voltages(2.0, -2.0)
    omega = 2 * v / ROBOT.wheel_base
    assert_allclose([drive.pose.x, drive.pose.y], [0.5, 0.5], atol=1e-12)
    expected = (omega * steps * paper.TS + math.pi) % (2 * math.pi) - math.pi
    assert_allclose(drive.pose.theta, expected, atol=1e-12)


def test_constant_unequal_speeds_trace_the_predicted_circle():
    drive = DifferentialDrive(ROBOT)
    vr, vl = wheel_speed_target(2.0, ROBOT), wheel_speed_target(1.6, ROBOT)
    start = Pose(0.0, 0.0, 0.0)
    drive.reset(start, v_right=vr, v_left=vl)
    radius = 0.5 * ROBOT.wheel_base * (vr + vl) / (vr - vl)
    centre = np.array([0.0, radius])  # to the left of a robot heading +x
    omega = (vr - vl) / ROBOT.wheel_base
    for k in range(1, 60):
        drive.step_voltages(2.0, 1.6)
        assert_allclose(
            np.hypot(drive.pose.x - centre[0], drive.pose.y - centre[1]), radius, rtol=1e-12
        )
        assert_allclose(math.cos(drive.pose.theta), math.cos(omega * k * paper.TS), atol=1e-12)


@pytest.mark.parametrize("kappa", [0.308, -0.571, 0.05])
def test_curvature_voltage_drives_the_robot_on_that_curve(kappa):
    """The identified plant's curvature disturbance is the dV on which the kinematic
    robot (in its steady state) drives a circle of radius 1 / kappa."""
    dv = ROBOT.curvature_voltage(kappa)
    drive = DifferentialDrive(ROBOT)
    v_r = wheel_speed_target(paper.V_NOMINAL + dv, ROBOT)
    v_l = wheel_speed_target(paper.V_NOMINAL - dv, ROBOT)
    drive.reset(Pose(0.0, 0.0, 0.0), v_right=v_r, v_left=v_l)
    for _ in range(40):
        drive.step(dv)
    assert_allclose(drive.turn_rate / drive.speed, kappa, rtol=1e-12)
    assert_allclose(drive.speed, ROBOT.nominal_speed, rtol=1e-12)


def test_motor_lag_is_first_order():
    drive = DifferentialDrive(ROBOT, substeps=3)
    drive.reset(Pose(0, 0, 0), v_right=0.0, v_left=0.0)
    target = wheel_speed_target(paper.V_NOMINAL, ROBOT)
    steps = 12
    for _ in range(steps):
        drive.step(0.0)
    t = steps * paper.TS
    assert_allclose(
        drive.v_right, target * (1 - math.exp(-t / ROBOT.motor_time_constant)), rtol=1e-12
    )


def _transient_pose(substeps: int) -> Pose:
    drive = DifferentialDrive(ROBOT, substeps=substeps)
    drive.reset(Pose(0, 0, 0), v_right=0.0, v_left=0.3)
    for dv in (0.8, -0.5, 0.3, 0.0, 1.2, -2.0, 0.1, 0.4) * 3:
        drive.step(dv)
    return drive.pose


def test_halving_the_substep_converges():
    reference = _transient_pose(1024)
    errors = []
    for n in (2, 4, 8, 16, 32):
        p = _transient_pose(n)
        errors.append(math.hypot(p.x - reference.x, p.y - reference.y))
    assert errors[-1] < 1e-5
    for coarse, fine in zip(errors[:-1], errors[1:], strict=True):
        assert fine < 0.6 * coarse  # at least first order; in practice second


def test_advance_arc_is_exact_for_tiny_turn_rates():
    p = advance_arc(Pose(0, 0, 0), 1.0, 1e-12, 1.0)
    assert_allclose([p.x, p.y], [1.0, 0.0], atol=1e-12)


def test_latency_delays_the_centroid_by_whole_frames():
    track = make_track("straight")
    late = KinematicRobot(track, dataclasses.replace(ROBOT, latency_frames=2))
    now = KinematicRobot(track, dataclasses.replace(ROBOT, latency_frames=0))
    late.reset(30.0)
    now.reset(30.0)
    history = [now.centroid_px]
    for k in range(20):
        dv = 0.05 * math.sin(0.7 * k)
        late.step(dv)
        now.step(dv)
        history.append(now.centroid_px)
        assert late.centroid_px == history[max(len(history) - 3, 0)]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dead_zone": 1.5}, "dead_zone must be a number in"),
        ({"dead_zone": -0.1}, "dead_zone must be a number in"),
        ({"motor_time_constant": 0.0}, "motor_time_constant must be a positive"),
        ({"latency_frames": 1.0}, "latency_frames must be an integer"),
    ],
)
def test_bad_robot_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RobotParameters(**kwargs)


def test_bad_substeps():
    with pytest.raises(ValueError, match="substeps must be an integer >= 1, got 0"):
        DifferentialDrive(ROBOT, substeps=0)
