"""A slippery floor patch on the dynamic plant (issue 12): the friction limit on the patch
against ``mu N``, nothing changed off it, the condition drawn, replayed, pickled and
refused where it does not apply; the plant's parameters through ``gym.make(dynamics=)``.
"""

import copy
import json
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import amr_gym  # noqa: F401  (registers the env)
from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.conditions import (
    PRESETS,
    Conditions,
    World,
    check_plant,
    world_from_info,
)
from amr_gym.plants.drivetrain import GRAVITY, DynamicParameters, steady_turn
from amr_gym.plants.dynamic import DynamicRobot, RigidBodyDrive
from amr_gym.world.friction import (
    FrictionPatch,
    FrictionPatchRanges,
    friction_scale,
    patch_on_track,
)
from amr_gym.world.geometry import Pose
from amr_gym.world.tracks import make_track

DV = 0.6
#: The tight loop of ``competition`` (curvature -0.57 1/m from s = 26.6 m to 33.1 m).
LOOP_S = 28.0


def _circle(scale: float | None, periods: int = 300):
    """Constant ``dV`` from the nominal speed on a floor entirely under a patch of
    ``scale`` (None: no patch): the centre of mass's velocities and the lateral slip."""
    drive = RigidBodyDrive()
    if scale is not None:
        drive.friction_patches = (FrictionPatch(0.0, 0.0, 0.0, 40.0, 40.0, scale),)
    drive.reset(Pose(0.0, 0.0, 0.0))
    velocity, lateral = [], []
    for _ in range(periods):
        drive.step_voltages(paper.V_NOMINAL + DV, paper.V_NOMINAL - DV)
        velocity.append(tuple(drive.chassis.velocity))  # pymunk: the centre of mass's
        lateral.append(drive.lateral_speed)
    return drive, np.array(velocity), np.array(lateral)


def test_a_patch_below_the_turns_demand_skids_it_and_friction_caps_the_acceleration():
    """The circle of ``dV = 0.6`` asks ``m v omega`` of lateral force (closed form
    :func:`steady_turn`); a patch whose ``mu_scale mu N`` cannot give it makes the tyres
    slide, and the centre of mass never accelerates more than the tyres' and the caster's
    friction limits allow, ``(2 mu_patch N_w + c_rr N_c) / m <= mu_patch g``; a patch above
    the demand changes nothing (but the last bits of the solver's iterates).
    """
    params = DynamicParameters()
    v, omega, lateral = steady_turn(
        params, RobotParameters().wheel_base, paper.V_NOMINAL + DV, paper.V_NOMINAL - DV
    )
    demand = lateral / params.mass / GRAVITY  # in g
    dry, v_dry, slip_dry = _circle(None)
    grippy, v_grippy, _ = _circle(2.0 * demand / params.friction)
    assert_allclose(v_grippy, v_dry, rtol=0, atol=1e-7)  # the solver's iterates differ
    scale = 0.5 * demand / params.friction
    wet, v_wet, slip_wet = _circle(scale)
    assert wet.grip_scales == (scale, scale) and dry.grip_scales == (1.0, 1.0)
    assert np.abs(slip_dry).max() < 1e-5 and slip_wet.min() < -0.3  # outwards
    accel = np.linalg.norm(np.diff(v_wet, axis=0), axis=1) / paper.TS
    bound = (2 * scale * params.friction * params.wheel_load + params.caster_drag) / params.mass
    assert accel.max() <= bound * (1 + 1e-9)
    assert bound <= scale * params.friction * GRAVITY
    assert accel[100:].mean() > 0.9 * bound  # sliding: it uses what friction gives
    dry_accel = np.linalg.norm(np.diff(v_dry, axis=0), axis=1) / paper.TS
    assert_allclose(dry_accel[100:].mean(), v * omega, rtol=0.02)  # the no-slip circle


def test_each_wheel_gets_the_friction_under_its_contact_point():
    """A patch under the left wheel only (the robot pointing along x, left is +y)."""
    drive = RigidBodyDrive()
    hb = 0.5 * drive.robot.wheel_base
    drive.friction_patches = (FrictionPatch(0.0, hb, 0.0, 1.0, 0.1, 0.25),)
    grip = drive.params.friction * drive.params.wheel_load
    assert drive.tyre_limits(0.0, 0.0, 0.0) == (grip, 0.25 * grip)
    assert drive.tyre_limits(0.0, 0.0, math.pi) == (0.25 * grip, grip)  # turned around
    assert drive.tyre_limits(2.0, 0.0, 0.0) == (grip, grip)


def test_overlapping_patches_take_the_most_slippery():
    patches = (FrictionPatch(0, 0, 0, 2, 2, 0.5), FrictionPatch(1, 0, 0, 2, 2, 0.2))
    assert [friction_scale(patches, x, 0.0) for x in (-0.5, 0.5, 1.5, 3.0)] == [0.5, 0.2, 0.2, 1]


def _lead_run(conditions=None, steps=900):
    """Lead on ``competition``, dynamic plant: per step the observation, the pose, the
    sideways slide, the tyres' smaller friction factor, the centre of mass's velocity."""
    kwargs = {} if conditions is None else {"conditions": conditions}
    env = gym.make("AMRTrack-v0", plant="dynamic", **kwargs)
    obs, _ = env.reset(seed=0)
    lead = LeadCompensator()
    lead.reset()
    drive = env.unwrapped.sim.drive
    rows = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(lead.act(obs))
        pose = drive.pose
        rows.append((float(obs[0]), reward, pose.x, pose.y, pose.theta, drive.lateral_speed))
        rows[-1] += (min(drive.grip_scales), max(drive.grip_scales), *drive.chassis.velocity)
        if terminated or truncated:
            break
    return np.array(rows), info


def _loop_world(mu_scale: float) -> World:
    patch = patch_on_track(make_track("competition"), LOOP_S, 3.0, 1.5, mu_scale)
    return World(RobotParameters(), friction_patches=(patch,))


def test_off_the_patch_nothing_changes_and_on_it_the_robot_skids():
    """Bit for bit the dry run until a wheel reaches the patch in the tight loop; there,
    with ``mu = 0.03`` (below the loop's demand), the robot slides sideways, leaves the
    dry path, and loses the line that it holds on the dry floor; its centre of mass never
    accelerates more than the patch's friction allows."""
    dry, dry_info = _lead_run(steps=1000)
    wet, wet_info = _lead_run(_loop_world(0.05), steps=1000)
    first = int(np.argmax(wet[:, 6] < 1.0))  # the first step that ends on the patch
    assert 300 < first < len(wet)
    # The step before may have had a sub-step on the patch; the ones before that not.
    assert wet[: first - 1].tobytes() == dry[: first - 1].tobytes()
    assert np.abs(dry[:, 5]).max() < 1e-6 and np.abs(wet[first:, 5]).max() > 0.2
    n = min(len(dry), len(wet))
    assert np.hypot(*(wet[:n, 2:4] - dry[:n, 2:4]).T).max() > 0.2  # metres off the path
    assert dry_info["laps_completed"] == 1 and wet_info["laps_completed"] == 0
    # Both wheels on the patch at both ends of a period: friction caps the acceleration.
    params, scale = DynamicParameters(), 0.05
    on = (wet[1:, 7] == scale) & (wet[:-1, 7] == scale)
    accel = np.hypot(*np.diff(wet[:, 8:10], axis=0).T)[on] / paper.TS
    bound = (2 * scale * params.friction * params.wheel_load + params.caster_drag) / params.mass
    assert on.sum() > 20 and accel.max() <= bound * (1 + 1e-9)
    assert accel.max() > 0.8 * bound  # and the slide uses it


def test_a_patch_the_robot_never_reaches_changes_nothing():
    far = World(RobotParameters(), friction_patches=(FrictionPatch(50, 50, 0, 1, 1, 0.01),))
    assert _lead_run(far, 200)[0].tobytes() == _lead_run(None, 200)[0].tobytes()


def test_the_slippery_preset_draws_a_patch_on_a_curve_and_reports_it_for_replay():
    env = gym.make("AMRTrack-v0", plant="dynamic", conditions="slippery")
    _, info = env.reset(seed=1)
    drawn = json.loads(json.dumps(info["conditions"]))
    (patch,) = drawn["friction_patches"]
    ranges = PRESETS["slippery"].friction_patches
    assert ranges.mu_scale[0] <= patch["mu_scale"] <= ranges.mu_scale[1]
    track = make_track("competition")
    local = track.local_coordinates(Pose(patch["x"], patch["y"], patch["heading"]))
    assert abs(local.lateral) < 1e-6 and abs(track.curvature_at(local.s)) > 0.3
    world = world_from_info(drawn)
    assert world.friction_patches == (FrictionPatch(**patch),)
    assert env.reset(seed=2)[1]["conditions"] != info["conditions"]
    assert env.reset(seed=1)[1]["conditions"] == info["conditions"]
    replay = gym.make("AMRTrack-v0", plant="dynamic", conditions=world)
    runs = []
    for e in (env, replay):
        obs, _ = e.reset(seed=1)
        lead, out = LeadCompensator(), []
        lead.reset()
        for _ in range(1000):
            obs, reward, terminated, truncated, _ = e.step(lead.act(obs))
            out.append((obs.tobytes(), reward, min(e.unwrapped.sim.drive.grip_scales)))
            if terminated or truncated:
                break
        runs.append(out)
    assert runs[0] == runs[1] and min(r[2] for r in runs[0]) < 1.0  # it met the patch


def test_existing_presets_draw_what_they_drew_and_report_no_patches():
    """The patches are drawn last: a preset without them draws the same numbers."""
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    cond = PRESETS["randomized"]
    with_track = cond.draw(rng_a, track=make_track("competition"))
    assert with_track == cond.draw(rng_b) and with_track.friction_patches == ()
    assert with_track.to_info()["friction_patches"] == ()


def _continue(env, lead, obs, steps=60):
    out = []
    for _ in range(steps):
        obs, reward, terminated, _, info = env.step(lead.act(obs))
        out.append((float(obs[0]), reward, info["lateral_error_m"], min(env.sim.drive.grip_scales)))
        if terminated:
            break
    return out


@pytest.mark.parametrize("clone", [pickle.loads, copy.deepcopy], ids=["pickle", "deepcopy"])
def test_a_copy_on_the_patch_continues_the_same_slide(clone):
    env = gym.make("AMRTrack-v0", plant="dynamic", conditions=_loop_world(0.05)).unwrapped
    obs, _ = env.reset(seed=0)
    lead = LeadCompensator()
    lead.reset()
    for _ in range(700):  # onto the patch (reached at step 696)
        obs, *_ = env.step(lead.act(obs))
    assert min(env.sim.drive.grip_scales) < 1.0
    state = (env, lead, obs)
    twin = clone(pickle.dumps(state)) if clone is pickle.loads else clone(state)
    ours, theirs = _continue(*state), _continue(*twin)
    assert ours == theirs and len(ours) > 10 and min(r[3] for r in ours) < 1.0


_ROLLOUT = """
import hashlib
import gymnasium as gym
import amr_gym
from amr_gym.baselines import LeadCompensator
env = gym.make("AMRTrack-v0", plant="dynamic", conditions="slippery", start_offset_px=10.0)
ctrl, digest = LeadCompensator(), hashlib.sha256()
for seed in (0, 1):
    obs, info = env.reset(seed=seed)
    digest.update(repr(info["conditions"]["friction_patches"]).encode())
    ctrl.reset()
    for _ in range(700):
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs))
        digest.update(obs.tobytes() + repr(reward).encode())
        if terminated or truncated:
            break
print(digest.hexdigest())
"""


def test_same_seed_same_slippery_episode_in_any_process(outputs_across_processes):
    digests = outputs_across_processes(_ROLLOUT)
    assert len(digests) == 1 and len(next(iter(digests))) == 64


def test_the_dynamic_plant_takes_measurement_noise_from_conditions():
    cond = Conditions(measurement_noise_px=(3.0, 3.0))
    env = gym.make("AMRTrack-v0", plant="dynamic", conditions=cond)
    obs, info = env.reset(seed=0)
    gaps = []
    for _ in range(50):
        obs, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        gaps.append(float(obs[0]) - info["centroid_px"])
    assert 1.5 < np.std(gaps) < 4.5


WET_WORLD = World(RobotParameters(), friction_patches=(FrictionPatch(0, 0, 0, 1, 1, 0.5),))
NOT_APPLIED = "plant='dynamic' does not apply these conditions: "


@pytest.mark.parametrize(
    "plant, conditions, message",
    [
        ("kinematic", "slippery", "plant='kinematic' has no tyre friction"),
        ("identified", "slippery", "plant='identified' has no tyre friction"),
        ("kinematic", WET_WORLD, "has no tyre friction"),
        (
            "dynamic",
            "randomized",
            NOT_APPLIED + "robot, asymmetry, battery, latency_jitter/frame_drop, disturbances",
        ),
        ("dynamic", Conditions(battery_start=(0.9, 0.9)), NOT_APPLIED + "battery "),
        ("dynamic", World(RobotParameters(wheel_base=0.5)), NOT_APPLIED + "robot "),
    ],
)
def test_conditions_a_plant_cannot_apply_are_refused(plant, conditions, message):
    with pytest.raises(ValueError, match=message):
        gym.make("AMRTrack-v0", plant=plant, conditions=conditions)


def test_the_plant_refuses_a_world_it_cannot_apply_at_reset_too():
    plant = DynamicRobot(make_track("oval"))
    with pytest.raises(ValueError, match="does not apply these conditions: asymmetry"):
        plant.reset(world=World(RobotParameters(), asymmetry=0.1))
    with pytest.raises(ValueError, match="this plant has no tyre friction"):
        check_plant(World(RobotParameters(), friction_patches=(patch_on_track(
            make_track("oval"), 1.0, 1.0, 1.0, 0.5),)), camera=True)  # fmt: skip


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"mu_scale": 0.0}, r"mu_scale must be a number in \(0.0, 1.0\], got 0.0"),
        ({"mu_scale": 1.5}, r"mu_scale must be a number in \(0.0, 1.0\], got 1.5"),
        ({"mu_scale": True}, "mu_scale must be a number in"),
        ({"length": -1.0}, r"length must be a number in \(0.0, 50.0\], got -1.0"),
        ({"width": 0.0}, r"width must be a number in \(0.0, 50.0\]"),
        ({"x": float("nan")}, "x must be a finite number, got nan"),
        ({"heading": "north"}, "heading must be a finite number, got 'north'"),
    ],
)
def test_bad_patches_are_rejected_with_a_clear_message(kwargs, message):
    base = dict(x=0.0, y=0.0, heading=0.0, length=1.0, width=1.0, mu_scale=0.5)
    with pytest.raises(ValueError, match=message):
        FrictionPatch(**{**base, **kwargs})


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            {"mu_scale": (0.0, 0.5)},
            r"mu_scale must be a \(low, high\) tuple of numbers with 0.0 < ",
        ),
        ({"mu_scale": (0.5, 1.2)}, "mu_scale must be a"),
        ({"count": (2, 1)}, r"count must be a \(low, high\) tuple of integers"),
        ({"count": (0.5, 1)}, "count must be a"),
        ({"length": 2.0}, r"length must be a \(low, high\) tuple"),
        (
            {"placement": "everywhere"},
            "unknown placement 'everywhere': expected one of uniform, cu",
        ),
    ],
)
def test_bad_patch_ranges_are_rejected_with_a_clear_message(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FrictionPatchRanges(**kwargs)


def test_bad_friction_patch_fields_of_worlds_and_conditions_are_rejected():
    patch = FrictionPatch(0, 0, 0, 1, 1, 0.5)
    with pytest.raises(TypeError, match="friction_patches must be a tuple of FrictionPatch"):
        World(RobotParameters(), friction_patches=[patch])
    with pytest.raises(TypeError, match="friction_patches must be a tuple of FrictionPatch"):
        Conditions(friction_patches={"mu_scale": 0.5})
    with pytest.raises(ValueError, match="friction_patches must be a list of dicts"):
        world_from_info({"robot": {}, "friction_patches": "wet"})
    curves = Conditions(friction_patches=FrictionPatchRanges(placement="curves"))
    with pytest.raises(ValueError, match="'straight', which has no curves"):
        gym.make("AMRTrack-v0", plant="dynamic", track="straight", conditions=curves)
    with pytest.raises(ValueError, match="placed along a track: pass track="):
        curves.draw(np.random.default_rng(0))


def test_conditions_without_patches_stay_nominal():
    assert Conditions(friction_patches=()).is_nominal
    assert Conditions(friction_patches=FrictionPatchRanges(count=(0, 0))).is_nominal
    assert not Conditions(friction_patches=FrictionPatchRanges()).is_nominal


# --- the dynamic plant's parameters through gym.make -------------------------------------


def _turn_rates(steps=3, **kwargs):
    env = gym.make("AMRTrack-v0", plant="dynamic", track="straight", **kwargs)
    env.reset(seed=0)
    drive = env.unwrapped.sim.drive
    out = []
    for _ in range(steps):
        env.step(np.array([0.5], dtype=np.float32))
        out.append(drive.turn_rate)
    return np.array(out), env.unwrapped.sim.params


@pytest.mark.parametrize("dynamics", [DynamicParameters(yaw_inertia=0.264), {"yaw_inertia": 0.264}])
def test_dynamics_keyword_sets_the_plants_parameters(dynamics):
    """Four times the yaw inertia: the turn rate after a step in ``dV`` rises more slowly,
    as the first-order closed form ``K (1 - exp(-t / tau))`` with the inertia's ``tau``
    says (within 3 %), to the same steady rate."""
    base, base_params = _turn_rates()
    heavy, heavy_params = _turn_rates(dynamics=dynamics)
    assert heavy_params == DynamicParameters(yaw_inertia=0.264)
    assert np.all(heavy < base)
    b = RobotParameters().wheel_base
    t = paper.TS * np.arange(1, 4)

    def predicted(p):
        return 1.0 - np.exp(-t / p.steering_time_constant(b))

    assert_allclose(heavy / base, predicted(heavy_params) / predicted(base_params), rtol=0.03)
    steady = []
    for params in (base_params, heavy_params):
        drive = RigidBodyDrive(params=params)
        for _ in range(100):
            drive.step(0.5)
        steady.append(drive.turn_rate)
    assert_allclose(steady[1], steady[0], rtol=3e-3)  # no steady effect (but 200 Hz steps)


def test_dynamics_keyword_more_friction_or_defaults_change_nothing_below_the_limit():
    assert _turn_rates(10, dynamics={"friction": 0.9})[0].tobytes() == _turn_rates(10)[0].tobytes()


@pytest.mark.parametrize(
    "plant, dynamics, error, message",
    [
        ("kinematic", {"mass": 3.0}, ValueError, "needs plant='dynamic', got plant='kinematic'"),
        (
            "dynamic",
            {"mas": 3.0},
            ValueError,
            "unknown DynamicParameters field.* in dynamics: 'mas'",
        ),
        ("dynamic", {"mass": -1.0}, ValueError, "mass must be a positive finite number, got -1.0"),
        ("dynamic", {}, ValueError, r"dynamics=\{\} is empty"),
        ("dynamic", "heavy", TypeError, "dynamics must be None, a DynamicParameters or a dict"),
    ],
)
def test_bad_dynamics_are_rejected_with_a_clear_message(plant, dynamics, error, message):
    with pytest.raises(error, match=message):
        gym.make("AMRTrack-v0", plant=plant, dynamics=dynamics)
