"""Conditions: nominal stays v0 bit for bit, the drawn world is reported and replayable,
the effects do what their closed forms say, draws are deterministic in any process, and
bad values fail at construction."""

from __future__ import annotations

import json
import math
import pickle
import warnings
from dataclasses import astuple

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from numpy.testing import assert_allclose, assert_array_equal

import amr_gym  # noqa: F401
from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.conditions import PRESETS, Conditions, World, world_from_info
from amr_gym.plants.ensemble import load_ensemble
from amr_gym.plants.kinematic import KinematicRobot
from amr_gym.world.tracks import make_track


def rollout(env, seed: int, steps: int = 400) -> list[tuple]:
    """(obs bytes, reward, terminated) of the lead compensator over ``steps`` steps,
    through a reset at the end of an episode."""
    lead = LeadCompensator()
    obs, info = env.reset(seed=seed)
    lead.reset()
    out = [(obs.tobytes(), json.dumps(info.get("conditions")))]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(lead.act(obs))
        out.append((obs.tobytes(), reward, terminated))
        if terminated or truncated:
            obs, info = env.reset()
            lead.reset()
            out.append((obs.tobytes(), json.dumps(info.get("conditions"))))
    return out


def test_nominal_is_the_default_and_draws_nothing():
    kwargs = dict(start_offset_px=10.0, measurement_noise_px=2.0)
    base = gym.make("AMRTrack-v0", **kwargs)
    for value in ("nominal", Conditions()):
        env = gym.make("AMRTrack-v0", conditions=value, **kwargs)
        assert env.unwrapped.conditions is None
        assert rollout(env, 4) == rollout(base, 4)
    _, info = base.reset(seed=0)
    assert "conditions" not in info


@pytest.mark.parametrize("asymmetry", [0.0, 1e-300])
def test_a_world_without_effects_is_the_nominal_robot_bit_for_bit(asymmetry):
    # 1e-300 takes the plant's motor path (battery level and gains applied), whose
    # arithmetic with gains of exactly 1.0 must then be the nominal arithmetic.
    world = World(robot=RobotParameters(), asymmetry=asymmetry)
    env = gym.make("AMRTrack-v0", conditions=world, start_offset_px=15.0)
    assert rollout(env, 2)[1:] == rollout(gym.make("AMRTrack-v0", start_offset_px=15.0), 2)[1:]


def test_spawning_the_world_leaves_the_env_stream_alone():
    kwargs = dict(start_offset_px=20.0)
    cond = Conditions(robots="ensemble", asymmetry=0.05, frame_drop=0.1)  # noise-free
    a = gym.make("AMRTrack-v0", conditions=cond, **kwargs)
    b = gym.make("AMRTrack-v0", **kwargs)
    a.reset(seed=9)
    b.reset(seed=9)
    assert a.unwrapped.np_random.bit_generator.state == b.unwrapped.np_random.bit_generator.state


def test_reset_reports_a_json_world_that_replays_bit_for_bit():
    env = gym.make("AMRTrack-v0", conditions="randomized", start_offset_px=10.0)
    _, info = env.reset(seed=3)
    drawn = json.loads(json.dumps(info["conditions"]))
    assert drawn["member"] is not None and drawn["disturbances"] == "paper"
    assert drawn["robot"] == json.loads(json.dumps(load_ensemble()[drawn["member"]].robot.__dict__))
    first = rollout(env, 3, steps=300)
    replay = gym.make("AMRTrack-v0", conditions=world_from_info(drawn), start_offset_px=10.0)
    again = rollout(replay, 3, steps=300)
    n = next((i for i, r in enumerate(first) if i and len(r) == 2), len(first))  # first episode
    assert first[1:n] == again[1:n]


def test_each_reset_draws_a_new_world_and_a_seed_repeats_it():
    env = gym.make("AMRTrack-v0", conditions="randomized")
    worlds = [env.reset(seed=0)[1]["conditions"]] + [env.reset()[1]["conditions"] for _ in range(5)]
    assert len({json.dumps(w) for w in worlds}) == 6
    assert env.reset(seed=0)[1]["conditions"] == worlds[0]


def test_shifted_lies_beyond_the_drawn_member_by_the_stated_factors():
    env = gym.make("AMRTrack-v0", conditions="shifted")
    spec = PRESETS["shifted"]
    for seed in range(20):
        w = env.reset(seed=seed)[1]["conditions"]
        member = load_ensemble()[w["member"]].robot
        assert spec.speed_scale[0] <= w["robot"]["nominal_speed"] / member.nominal_speed
        assert w["robot"]["nominal_speed"] / member.nominal_speed <= spec.speed_scale[1]
        lag = w["robot"]["motor_time_constant"] / member.motor_time_constant
        assert spec.motor_lag_scale[0] <= lag <= spec.motor_lag_scale[1]
        assert w["robot"]["latency_frames"] == member.latency_frames + 1


def test_asymmetric_motors_turn_at_the_closed_form_rate():
    robot = RobotParameters()
    plant = KinematicRobot(make_track("straight"), robot)
    plant.reset(world=World(robot=robot, asymmetry=0.04))
    for _ in range(5):
        plant.step(0.0)
    # v_r - v_l = a * k (V_nominal - dead_zone) = a * nominal_speed, from the start.
    assert_allclose(plant.drive.turn_rate, 0.04 * robot.nominal_speed / robot.wheel_base)


def test_battery_sag_slows_the_robot_as_the_level_says():
    robot = RobotParameters()
    world = World(robot=robot, battery_start=0.9, battery_sag_per_min=0.1)
    plant = KinematicRobot(make_track("straight"), robot)
    plant.reset(world=world)
    k = robot.motor_gain
    assert_allclose(plant.drive.speed, k * (0.9 * paper.V_NOMINAL - robot.dead_zone))
    for _ in range(400):  # 20 s
        plant.step(0.0)
    level = world.battery_level(400 * paper.TS - paper.TS)  # the last period's level
    assert_allclose(plant.drive.speed, k * (level * paper.V_NOMINAL - robot.dead_zone), rtol=1e-3)


def test_late_and_dropped_frames_reach_the_controller_in_order():
    robot = RobotParameters()
    world = World(robot=robot, latency_jitter=0.3, frame_drop=0.2, seed=5)
    plant = KinematicRobot(make_track("oval"), robot)
    plant.reset(world=world)
    poses, ages, captured = [plant.pose], [], []
    for step in range(1, 601):
        plant.step(0.05)
        poses.append(plant.pose)
        k = next(i for i in range(len(poses) - 1, -1, -1) if poses[i] == plant.frame_pose)
        captured.append(k)
        ages.append(step - k)
    ages = np.array(ages[10:])
    lat = robot.latency_frames
    assert ages.min() == lat and np.any(ages == lat + 1) and np.any(ages > lat + 1)
    assert np.all(np.diff(captured) >= 0)
    # A step brings a new frame when frame k - L arrives on time or frame k - L - 1 late.
    on_time, late = 1 - world.frame_drop - world.latency_jitter, world.latency_jitter
    expected = 1 - (1 - on_time) * (1 - late)
    assert abs(np.mean(np.diff(captured) > 0) - expected) < 0.05


def test_identified_plant_takes_the_drawn_robot_and_rejects_the_rest():
    cond = Conditions(robots="ensemble", measurement_noise_px=(1.0, 2.0))
    env = gym.make("AMRTrack-v0", plant="identified", conditions=cond)
    _, info = env.reset(seed=1)
    assert env.unwrapped.sim.plant.robot == world_from_info(info).robot
    with pytest.raises(ValueError, match="identified plant .* asymmetry, battery"):
        gym.make("AMRTrack-v0", plant="identified", conditions="randomized")


def test_checkers_and_pickle_under_randomized_conditions():
    # Made outside: gym.make's "v0 is out of date" notice is not the checker's.
    env = gym.make("AMRTrack-v0", conditions="randomized").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*symmetric and normalized")
        check_env(env)
    env = gym.make("AMRTrack-v0", conditions="randomized")
    obs, _ = env.reset(seed=2)
    lead = LeadCompensator()
    for _ in range(30):
        obs = env.step(lead.act(obs))[0]
    twin, twin_lead = pickle.loads(pickle.dumps((env, lead)))
    twin_obs = obs
    for _ in range(30):  # the lead keeps the line: no step after the end
        a = env.step(lead.act(obs))
        b = twin.step(twin_lead.act(twin_obs))
        obs, twin_obs = a[0], b[0]
        assert a[0].tobytes() == b[0].tobytes() and a[1] == b[1] and not a[2]
    assert env.reset()[1]["conditions"] == twin.reset()[1]["conditions"]


_ROLLOUT = """
import hashlib, json
import gymnasium as gym, numpy as np
import amr_gym
from amr_gym.baselines.classical import LeadCompensator
for preset in ("randomized", "shifted"):
    env = gym.make("AMRTrack-v0", conditions=preset, start_offset_px=5.0)
    lead, digest = LeadCompensator(), hashlib.sha256()
    obs, info = env.reset(seed=7)
    digest.update(json.dumps(info["conditions"], sort_keys=True).encode())
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(lead.act(obs))
        digest.update(obs.tobytes() + np.float64(reward).tobytes())
        if terminated or truncated:
            obs, info = env.reset()
            digest.update(json.dumps(info["conditions"], sort_keys=True).encode())
    print(preset, digest.hexdigest())
"""


def test_same_seed_same_world_and_rollout_in_any_process(outputs_across_processes):
    outputs = outputs_across_processes(_ROLLOUT, hash_seeds=("1", "77"))
    assert len(outputs) == 1
    lines = next(iter(outputs)).splitlines()
    assert [line.split()[0] for line in lines] == ["randomized", "shifted"]
    assert len({line.split()[1] for line in lines}) == 2


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(conditions="stormy"), "unknown conditions 'stormy': expected one of nominal"),
        (dict(conditions=3), "conditions must be a preset name, a Conditions or a World"),
        (dict(conditions="randomized", robot=RobotParameters()), "do not pass robot="),
    ],
)
def test_bad_env_arguments(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        gym.make("AMRTrack-v0", **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(robots="random"), "unknown robots 'random': expected one of nominal, ensemble"),
        (dict(speed_scale=(1.2, 1.1)), r"speed_scale must be a \(low, high\) tuple"),
        (dict(motor_lag_scale=(0.0, 1.0)), "motor_lag_scale must be .* 0.2 <= low"),
        (dict(wheel_base_scale=1.1), "wheel_base_scale must be a"),
        (dict(extra_latency_frames=(0.5, 1)), "extra_latency_frames must be .* of integers"),
        (dict(asymmetry=-0.1), r"asymmetry must be a number in \[0.0, 0.5\]"),
        (dict(frame_drop=0.9), r"frame_drop must be a number in \[0.0, 0.5\]"),
        (dict(latency_jitter=math.nan), "latency_jitter must be a number"),
        (dict(battery_start=(0.2, 1.0)), "battery_start must be"),
        (dict(measurement_noise_px=(1.0, math.inf)), "measurement_noise_px must be"),
        (dict(disturbances="fog"), "unknown disturbances 'fog': expected None or one of none"),
    ],
)
def test_bad_condition_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Conditions(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(robot=None), "robot must be a RobotParameters"),
        (dict(frame_drop=1.0), "frame_drop must be a number"),
        (dict(seed=-1), "seed must be an integer >= 0"),
        (dict(battery_start=1.2), "battery_start must be a number"),
    ],
)
def test_bad_world_values(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        World(**{"robot": RobotParameters(), **kwargs})


def test_world_from_info_without_conditions_says_so():
    with pytest.raises(ValueError, match="info has no 'conditions'"):
        world_from_info({"centroid_px": 160.0})


def test_a_camera_with_other_params_measures_like_a_fresh_one():
    from amr_gym.world.camera import TrackCamera

    track = make_track("competition")
    member = load_ensemble()[-1].camera
    shared, fresh = TrackCamera(track).with_params(member), TrackCamera(track, member)
    for s in np.linspace(0.0, track.reference.length, 25, endpoint=False):
        for lateral in (-0.05, 0.0, 0.08):
            pose = track.reference.pose_at(s, lateral, 0.1)
            for method in ("fast", "raster"):
                a = shared.measure(pose, s, lateral, method)
                b = fresh.measure(pose, s, lateral, method)
                assert_array_equal(astuple(a), astuple(b))  # NaN rows compare equal


def test_randomized_draws_its_disturbance_preset_into_the_floor():
    # The preset named by the world is drawn from its disturbance seed: reset reports the
    # floor, the raster centroid sees it, and the same seed repeats the episode.
    from amr_gym.world.disturbances import resolve_disturbances

    env = gym.make("AMRTrack-v0", conditions="randomized", centroid_method="raster")
    _, info = env.reset(seed=5)
    world = info["conditions"]
    floor = resolve_disturbances(world["disturbances"]).from_seed(
        world["disturbance_seed"], env.unwrapped.track
    )
    assert info["disturbances"] == floor.describe()
    assert env.unwrapped.sim.camera.floor is not None
    first = rollout(env, 5, steps=200)
    assert first == rollout(env, 5, steps=200)
    nominal_floor = gym.make(
        "AMRTrack-v0",
        conditions=world_from_info(world | {"disturbances": None}),
        centroid_method="raster",
    )
    assert rollout(nominal_floor, 5, steps=200) != first
