"""The dynamic plant (issue 12): closed forms of its motors and friction against the pymunk
simulation, the no-slip limit against the kinematic plant, the paper's controllers, and
the env's usual contracts (checkers, determinism, pickling).
"""

import copy
import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from numpy.testing import assert_allclose

import amr_gym  # noqa: F401  (registers the env)
from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator, PController
from amr_gym.plants import PLANTS
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.drivetrain import DynamicParameters, coast, steady_turn
from amr_gym.plants.dynamic import DynamicRobot, RigidBodyDrive
from amr_gym.plants.kinematic import KinematicRobot
from amr_gym.world.geometry import Pose
from amr_gym.world.tracks import make_track

ACTION_RANGE_WARNING = ".*symmetric and normalized"
WHEEL_BASE = RobotParameters().wheel_base


def _settle(drive: RigidBodyDrive, v_right, v_left, periods: int = 200) -> None:
    for _ in range(periods):
        drive.step_voltages(v_right, v_left)


def test_registered_as_a_camera_plant():
    assert PLANTS["dynamic"].camera and PLANTS["dynamic"].load() is DynamicRobot


def test_straight_line_speed_is_the_motor_steady_state():
    """Closed form: ``(A V - F_c - d / 2) / B`` (drivetrain), from rest."""
    drive = RigidBodyDrive()
    drive.reset(Pose(0.0, 0.0, 0.0), speed=0.0)
    _settle(drive, paper.V_NOMINAL, paper.V_NOMINAL)
    expected = drive.params.steady_speed(paper.V_NOMINAL)
    assert_allclose(drive.speed, expected, rtol=1e-4)
    assert abs(drive.lateral_speed) < 1e-9 and abs(drive.pose.y) < 1e-6


@pytest.mark.parametrize("factor, moves", [(0.95, False), (1.1, True)])
def test_dead_zone_comes_from_static_friction(factor, moves):
    """Below the breakaway voltage the robot stays put; above it, the steady state."""
    drive = RigidBodyDrive()
    volts = factor * drive.params.dead_zone
    drive.reset(Pose(0.0, 0.0, 0.0), speed=0.0)
    _settle(drive, volts, volts, 80)
    if moves:
        assert_allclose(drive.speed, drive.params.steady_speed(volts), rtol=2e-3)
    else:
        assert drive.speed == pytest.approx(0.0, abs=1e-12) and abs(drive.pose.x) < 1e-6


@pytest.mark.parametrize("dv", [0.3, 0.6])
def test_constant_dv_drives_the_predicted_circle_below_the_slip_limit(dv):
    """Radius within 1.5 % of :func:`steady_turn` (the discretisation of the turn at
    200 Hz accounts for about 0.7 %), no lateral slip.
    """
    params = DynamicParameters()
    v, omega, lateral = steady_turn(params, WHEEL_BASE, paper.V_NOMINAL + dv, paper.V_NOMINAL - dv)
    assert lateral < 0.7 * params.friction * 2 * params.wheel_load  # well below the limit
    drive = RigidBodyDrive(params=params)
    drive.reset(Pose(0.0, 0.0, 0.0))
    _settle(drive, paper.V_NOMINAL + dv, paper.V_NOMINAL - dv)
    assert_allclose(drive.speed / drive.turn_rate, v / omega, rtol=0.015)
    for _, lateral_slip in drive.slips():
        assert abs(lateral_slip) < 1e-5


def _circle_radius(xy: np.ndarray) -> float:
    """Least-squares circle through points (Kasa fit), m."""
    a = np.c_[2 * xy, np.ones(len(xy))]
    cx, cy, c = np.linalg.lstsq(a, (xy**2).sum(axis=1), rcond=None)[0]
    return float(np.sqrt(c + cx * cx + cy * cy))


def test_constant_dv_skids_above_the_slip_limit():
    """On a floor where the circle needs more lateral force than ``mu N`` the tyres
    slide: lateral slip appears, the path leaves the no-slip circle, and the centre of
    mass's lateral acceleration is capped near ``mu g`` (what friction can give).
    """
    dv = 1.0
    slippery = DynamicParameters(friction=0.15)
    v, omega, lateral = steady_turn(
        slippery, WHEEL_BASE, paper.V_NOMINAL + dv, paper.V_NOMINAL - dv
    )
    assert lateral > slippery.friction * 2 * slippery.wheel_load
    drive = RigidBodyDrive(params=slippery)
    drive.reset(Pose(0.0, 0.0, 0.0))
    centre = []
    for k in range(300):
        drive.step_voltages(paper.V_NOMINAL + dv, paper.V_NOMINAL - dv)
        if k >= 150:
            centre.append(tuple(drive.chassis.local_to_world((slippery.cg_x, 0.0))))
    radius = _circle_radius(np.array(centre))
    assert drive.lateral_speed < -0.05  # sliding outwards (to the right of a left turn)
    assert abs(radius / (v / omega) - 1.0) > 0.2
    speed = float(np.hypot(*drive.chassis.velocity))
    assert speed**2 / radius < 1.05 * slippery.friction * 9.81


def test_coasts_to_a_stop_as_friction_predicts():
    """Motors disconnected at 1 m/s: stop time and distance of ``M du/dt = -F0 - c u``."""
    drive = RigidBodyDrive()
    drive.reset(Pose(0.0, 0.0, 0.0), speed=1.0)
    t_stop, distance = coast(drive.params, 1.0)
    periods = 0
    while drive.speed > 1e-9:
        drive.step_voltages(None, None)
        periods += 1
        assert periods < 400, "never stopped"
    assert abs(periods * paper.TS - t_stop) <= paper.TS + 0.02
    assert_allclose(drive.pose.x, distance, rtol=0.005)
    drive.step_voltages(None, None)
    assert drive.speed == pytest.approx(0.0, abs=1e-12)  # static friction holds it


def _lap(plant, steps: int = 1100):
    """Arc length travelled and lateral offset under the lead compensator."""
    ctl, track = LeadCompensator(), plant.track
    ctl.reset()
    plant.reset()
    total, prev, out = 0.0, plant.local.s, []
    for _ in range(steps):
        dv = float(ctl.act(np.array([plant.centroid_px], dtype=np.float32))[0])
        plant.step(min(max(dv, -paper.DV_MAX), paper.DV_MAX))
        assert plant.line_visible
        total += (plant.local.s - prev + 0.5 * track.length) % track.length - 0.5 * track.length
        prev = plant.local.s
        out.append((total, plant.local.lateral))
    return np.array(out).T


def test_no_slip_limit_follows_the_kinematic_path():
    """With ``mu = 50`` the dynamic robot under lead follows the kinematic robot with the
    motors it implies (:meth:`DynamicParameters.kinematic_equivalent`) within 4 cm of
    lateral offset at equal arc length over more than a lap of ``competition``. What is
    left: the common-mode lag, the centre of mass behind the axle and the caster's drag,
    which the kinematic robot has not.
    """
    track = make_track("competition")
    params = DynamicParameters(friction=50.0)
    robot = params.kinematic_equivalent(RobotParameters())
    s_kin, lat_kin = _lap(KinematicRobot(track, robot))
    s_dyn, lat_dyn = _lap(DynamicRobot(track, robot, params=params))
    assert s_dyn[-1] > track.length and s_kin[-1] > track.length
    common = s_dyn < s_kin[-1]
    gap = np.abs(np.interp(s_dyn[common], s_kin, lat_kin) - lat_dyn[common])
    assert gap.max() < 0.04


def _episode(controller, plant="dynamic", track="competition"):
    env = gym.make("AMRTrack-v0", plant=plant, track=track)
    obs, info = env.reset(seed=0)
    controller.reset()
    errors, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(controller.act(obs))
        errors.append(info["tracking_error_px"])
        done = terminated or truncated
    return info["lap_progress"], info["line_visible"], float(np.sqrt(np.mean(np.square(errors))))


def test_paper_outcome_p_against_lead_on_competition_runs_and_is_deterministic():
    """The paper's comparison on this plant, whatever it is (the numbers are reported in
    ``results/dynamic/README.md``; not asserted, so that nobody tunes the plant to them).
    """
    for controller in (PController(), LeadCompensator()):
        first, second = _episode(controller), _episode(controller)
        assert first == second
        assert all(math.isfinite(float(x)) for x in first)


def test_gymnasium_check_env_without_warnings():
    # Made outside: gym.make's "v0 is out of date" notice is not the checker's.
    env = gym.make("AMRTrack-v0", plant="dynamic").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=ACTION_RANGE_WARNING)
        check_env(env)


def test_sb3_check_env_only_warns_about_the_action_range():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    # Made outside: gym.make's "v0 is out of date" notice is not the checker's.
    env = gym.make("AMRTrack-v0", plant="dynamic").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and "symmetric and normalized" in messages[0], messages


def _rollout(env, steps, action_seed=0):
    rng = np.random.default_rng(action_seed)
    out = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-0.3, 0.3, size=1))
        out.append((float(obs[0]), reward, info["lateral_error_m"]))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("clone", [pickle.loads, copy.deepcopy], ids=["pickle", "deepcopy"])
def test_mid_episode_copy_continues_the_same_physics(clone):
    """A pickled or copied env continues the same episode bit for bit: the drive pickles
    no pymunk object and replays the episode's voltages into a fresh space (pymunk's own
    copies would lose the joints' warm-start impulses; see :mod:`amr_gym.plants.dynamic`).
    """
    env = gym.make("AMRTrack-v0", plant="dynamic", start_offset_px=10.0).unwrapped
    env.reset(seed=5)
    _rollout(env, 40)
    twin = clone(pickle.dumps(env)) if clone is pickle.loads else clone(env)
    ours, theirs = np.array(_rollout(env, 60, 1)), np.array(_rollout(twin, 60, 1))
    assert ours.shape == theirs.shape and len(ours) >= 10
    assert ours.tobytes() == theirs.tobytes()


_ROLLOUT = """
import hashlib
import gymnasium as gym
import amr_gym
from amr_gym.baselines import LeadCompensator
env = gym.make("AMRTrack-v0", plant="dynamic", measurement_noise_px=2.0, start_offset_px=20.0)
ctrl, digest = LeadCompensator(), hashlib.sha256()
obs, _ = env.reset(seed=3)
ctrl.reset()
for _ in range(200):
    obs, reward, terminated, truncated, info = env.step(ctrl.act(obs))
    digest.update(obs.tobytes() + repr(reward).encode() + repr(info["s_m"]).encode())
    if terminated or truncated:
        break
print(digest.hexdigest())
"""


def test_same_seed_same_trajectory_in_any_process(outputs_across_processes):
    digests = outputs_across_processes(_ROLLOUT)
    assert len(digests) == 1 and len(next(iter(digests))) == 64


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"mass": 0.0}, "mass must be a positive finite number, got 0.0"),
        ({"friction": float("nan")}, "friction must be a positive finite number"),
        ({"coulomb_torque": -1e-3}, "coulomb_torque must be a finite number >= 0"),
        ({"gear_ratio": True}, "gear_ratio must be a positive finite number, got True"),
        ({"cg_x": 0.1}, "centre of mass must lie between the axle and the caster"),
    ],
)
def test_bad_parameters_are_rejected_with_a_clear_message(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DynamicParameters(**kwargs)


def test_bad_drive_arguments_are_rejected():
    with pytest.raises(ValueError, match="substeps must be an integer >= 1, got 0"):
        RigidBodyDrive(substeps=0)
    with pytest.raises(TypeError, match="params must be DynamicParameters, got dict"):
        RigidBodyDrive(params={"mass": 3.0})


def test_analytic_linearisation_matches_sine_tests_of_the_simulation():
    """``turn_gain / (tau s + 1)`` (with the centre-of-mass term) against the pymunk
    simulation's first harmonic: within 3 % and 0.5 deg over 1-8 rad/s.
    """
    from amr_gym.workflow import dynamic_calibration as dcal

    params, robot = DynamicParameters(), RobotParameters()
    w = (1.0, 4.0, 8.0)
    measured = dcal.identified_turn_response(params, robot, w)
    analytic = np.array([complex(dcal.turn_tf(params, robot)(1j * wk)) for wk in w])
    ratio = measured / analytic
    assert_allclose(np.abs(ratio), 1.0, atol=0.03)
    assert np.all(np.abs(np.degrees(np.angle(ratio))) < 0.5)


def test_the_stated_conflict_g_ol_asks_for_an_unphysical_resistance():
    """The calibration's claim: with the camera and two frames of latency, matching
    ``G_ol`` within the band needs a circuit resistance below its physical bound.
    """
    from amr_gym.workflow import dynamic_calibration as dcal

    free = dcal.fit(2, ("gear_ratio", "resistance"), bounded=False)
    assert free.params.resistance < dcal.BOUNDS["resistance"][0]
    physical = dcal.fit(2, ("gear_ratio", "resistance"))
    assert physical.quality.crossover_deg > free.quality.crossover_deg + 10


@pytest.mark.parametrize("patched", [False, True], ids=["dry", "patch"])
def test_fast_path_is_the_public_path_bit_for_bit(monkeypatch, patched):
    """The sub-step loop on Chipmunk's accessors gives exactly the public API's results,
    with a friction patch under the robot's path too.
    """
    import amr_gym.plants.dynamic as dynamic
    from amr_gym.world.friction import FrictionPatch

    def run():
        drive = RigidBodyDrive()
        if patched:
            drive.friction_patches = (FrictionPatch(1.5, 0.0, 0.3, 2.0, 1.0, 0.05),)
        drive.reset(Pose(0.0, 0.0, 0.0))
        out = []
        for k in range(60):
            drive.step(0.8 * math.sin(0.3 * k))
            pose = drive.pose
            out.append((pose.x, pose.y, pose.theta, drive.turn_rate, *drive.rim_speeds))
            out[-1] += (*drive.grip_scales, drive.lateral_speed)
        return out

    fast = run()
    monkeypatch.setattr(dynamic, "FAST_PATH", False)
    assert run() == fast
    on_patch = [row for row in fast if row[6] < 1.0]
    assert bool(on_patch) == patched and all(abs(row[-1]) < 1e-6 for row in fast) != patched


def test_leaderboard_cli_runs_on_the_dynamic_plant(tmp_path):
    from amr_gym.cli import main

    argv = ["leaderboard", "--protocol", "tiny", "--no-builtins", "--no-progress"]
    code = main([*argv, "--plant", "dynamic", "--out", str(tmp_path), "lead"])
    text = (tmp_path / "leaderboard" / "leaderboard.md").read_text()
    assert code == 0 and "dynamic" in text and "| lead |" in text
    with pytest.raises(SystemExit) as exit_info:  # an argparse error, rc 2
        main([*argv, "--plant", "rigid", "--out", str(tmp_path), "lead"])
    assert exit_info.value.code == 2


@pytest.mark.parametrize("conditions", ["randomized", "shifted"])
def test_conditions_are_refused_not_silently_kinematic(conditions):
    # The kinematic plant's worlds would replace the rigid body by the unicycle; the
    # dynamic plant takes friction patches and noise only (tests/test_dynamic_slip.py).
    with pytest.raises(ValueError, match="plant='dynamic' does not apply these conditions: robot"):
        gym.make("AMRTrack-v0", plant="dynamic", conditions=conditions)
