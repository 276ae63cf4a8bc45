"""Inputs the env must refuse, with a message that says what was given and what is allowed
(issue 10, items 11, 12, 13 and 18)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from numpy.testing import assert_array_equal

import amr_gym  # noqa: F401  (registers the env)
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.envs.amr_track import AMRTrackEnv
from amr_gym.plants import RobotParameters
from amr_gym.world.camera import CameraParameters

REAL = "action must be a real number"


@pytest.fixture(scope="module")
def env():
    env = AMRTrackEnv(plant="identified", track="oval")
    env.reset(seed=0)
    return env


# ----------------------------------------------------------------------------------------
# item 11: actions
@pytest.mark.parametrize(
    "action, error, match",
    [
        (None, TypeError, "action must be a number, got None"),
        ("1.0", TypeError, f"{REAL}.*got str '1.0'"),
        (b"3.0", TypeError, f"{REAL}.*got bytes"),
        (True, TypeError, f"{REAL}.*got bool True"),
        (np.True_, TypeError, f"{REAL}.*dtype bool"),
        (np.array([True]), TypeError, f"{REAL}.*dtype bool"),
        ([True], TypeError, f"{REAL}.*dtype bool"),
        (["1.0"], TypeError, f"{REAL}.*dtype <U3"),
        (np.array([1.0], dtype=object), TypeError, f"{REAL}.*dtype object"),
        (np.ma.masked_array([1.0], mask=[True]), TypeError, "masked array"),
        (np.ma.masked_array([1.0], mask=[False]), TypeError, "masked array"),
        (np.datetime64(5, "s"), TypeError, f"{REAL}.*datetime64"),
        (np.array([5], dtype="timedelta64[s]"), TypeError, f"{REAL}.*timedelta64"),
        (1 + 2j, TypeError, f"{REAL}.*got complex"),
        (np.array([1.0 + 0j]), TypeError, f"{REAL}.*complex128"),
        (range(1), TypeError, f"{REAL}.*got range"),
        ({"dv": 1.0}, TypeError, f"{REAL}.*got dict"),
        (np.array([[1.0]]), ValueError, r"action must have shape \(1,\).*got shape \(1, 1\)"),
        (np.zeros(2, np.float32), ValueError, r"action must have shape \(1,\)"),
        (np.array([np.nan], np.float32), ValueError, "action must be finite, got nan"),
        (float("inf"), ValueError, "action must be finite, got inf"),
        (10**400, ValueError, "action must be finite, got inf"),
    ],
)
def test_step_refuses_what_is_not_a_real_number(env, action, error, match):
    with pytest.raises(error, match=match):
        env.step(action)


@pytest.mark.parametrize(
    "action",
    [
        1,
        1.0,
        np.float32(1.0),
        np.float16(1.0),
        np.int64(1),
        np.uint8(1),
        [1],
        (1.0,),
        np.array(1.0),
        np.array([1], np.int8),
        np.array([1.0], np.float64),
    ],
)
def test_step_takes_every_real_number_as_the_same_dv(action):
    results = []
    for act in (np.array([1.0], np.float32), action):
        env = AMRTrackEnv(plant="identified", track="oval")
        env.reset(seed=0)
        results.append(env.step(act))
    (obs_a, *rest_a), (obs_b, *rest_b) = results
    assert_array_equal(obs_a, obs_b)
    assert rest_a == rest_b and rest_b[3]["dv"] == 1.0


def test_wrapped_env_refuses_a_string_action():
    env = gym.make("AMRTrack-v0", plant="identified")
    env.reset(seed=0)
    with pytest.raises(TypeError, match=REAL):
        env.step("0.0")


# ----------------------------------------------------------------------------------------
# items 12, 13: constructor
@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"camera": {"width_px": 640}}, ValueError, "width_px must be the paper's 320"),
        ({"camera": {"width_px": 160}}, ValueError, "width_px must be the paper's 320"),
        ({"camera": {"focal_px": 1e300}}, ValueError, r"focal_px must be .* in \[1, 100000\]"),
        ({"camera": {"focal_px": 1e-300}}, ValueError, "^focal_px must be"),
        ({"camera": {"height": 1e-300}}, ValueError, r"height must be .* in \[0.01, 10\] m"),
        ({"camera": {"mount_x": 10.0}}, ValueError, r"mount_x must be a finite number in \[-1"),
        ({"camera": {"mount_x": -10.0}}, ValueError, r"mount_x must be a finite number in \[-1"),
        ({"camera": {"mount_x": -1.0}}, ValueError, "must see the floor ahead of the wheel"),
        ({"camera": {"min_line_pixels": 1e30}}, ValueError, "below the image's area"),
        ({"camera": {"height": True}}, ValueError, "height must be"),
        ({"camera": {}}, ValueError, r"camera=\{\} is empty: pass None"),
        ({"camera": 0}, TypeError, "camera must be None, a CameraParameters or a dict"),
        ({"camera": {"fov": 1.0}}, ValueError, "unknown CameraParameters field.*'fov'"),
        ({"robot": {"latency_frames": 10**9}}, ValueError, r"latency_frames .* \[0, 100\]"),
        ({"robot": "abc"}, TypeError, "robot must be None, a RobotParameters or a dict.*str"),
        ({"robot": {}}, ValueError, r"robot=\{\} is empty: pass None"),
        ({"robot": 0}, TypeError, "robot must be None, a RobotParameters or a dict.*int"),
        ({"robot": {"wheelbase": 0.5}}, ValueError, "unknown RobotParameters field.*wheelbase"),
        ({"robot": {"wheel_base": True}}, ValueError, "wheel_base must be a positive"),
        ({"robot": {"nominal_speed": 1e300}}, ValueError, "nominal_speed must be"),
        ({"laps": 2, "track": "straight"}, ValueError, "laps=2 on the open track 'straight'"),
        ({"laps": True}, ValueError, "laps must be an integer"),
        ({"physics_substeps": True}, ValueError, "physics_substeps must be an integer"),
        ({"physics_substeps": 10**9}, ValueError, "physics_substeps must be an integer >= 1 and"),
        ({"physics_substeps": 2.0}, ValueError, "physics_substeps must be an integer"),
    ],
)
def test_constructor_refuses(kwargs, error, match):
    with pytest.raises(error, match=match):
        AMRTrackEnv(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"camera": CameraParameters()},
        {"centroid_method": "fast"},
        {"physics_substeps": 10},
        {"camera": {"tilt": 1.0}, "physics_substeps": 5},
    ],
)
def test_the_identified_plant_refuses_camera_options(kwargs):
    with pytest.raises(ValueError, match="plant='identified' has no camera"):
        AMRTrackEnv(plant="identified", **kwargs)


def test_focal_length_error_does_not_blame_the_tilt():
    with pytest.raises(ValueError) as info:
        CameraParameters(focal_px=1e-300)
    assert "focal_px" in str(info.value) and "tilt" not in str(info.value)


def test_numpy_integers_are_integers_everywhere_and_bool_nowhere():
    env = AMRTrackEnv(laps=np.int64(2), physics_substeps=np.int32(5), track="oval")
    assert env.laps == 2 and env.sim.drive.substeps == 5
    assert type(env.sim.drive.substeps) is int
    robot = RobotParameters(latency_frames=np.int64(3), wheel_base=np.float64(0.44))
    assert robot == RobotParameters(latency_frames=3)
    assert type(robot.latency_frames) is int and type(robot.wheel_base) is float
    for field in ("wheel_base", "nominal_speed", "dead_zone", "latency_frames"):
        with pytest.raises(ValueError, match=field):
            RobotParameters(**{field: True})
    for field in ("width_px", "tilt", "min_line_pixels"):
        with pytest.raises(ValueError, match=field):
            CameraParameters(**{field: np.True_})


def test_default_camera_arguments_are_the_plants_defaults():
    """``None`` (the new defaults) and the old explicit defaults give the same rollout."""
    explicit = AMRTrackEnv(camera=CameraParameters(), centroid_method="fast", physics_substeps=10)
    rollouts = []
    for env in (AMRTrackEnv(), explicit):
        lead = LeadCompensator()
        obs, _ = env.reset(seed=0)
        out = [obs]
        for _ in range(300):
            obs, reward, terminated, _, _ = env.step(lead.act(obs))
            out += [obs, reward]
            assert not terminated
        rollouts.append(out)
    for a, b in zip(*rollouts, strict=True):
        assert_array_equal(a, b)


# ----------------------------------------------------------------------------------------
# item 18: a spec with robot= and camera= round-trips through JSON
@pytest.mark.parametrize(
    "kwargs",
    [
        {"robot": RobotParameters(wheel_base=0.5), "camera": CameraParameters(tilt=1.0)},
        {"robot": {"wheel_base": 0.5}, "camera": {"tilt": 1.0}},
    ],
)
def test_spec_round_trips_robot_and_camera(kwargs):
    env = gym.make("AMRTrack-v0", track="oval", **kwargs)
    again = gym.make(EnvSpec.from_json(env.spec.to_json()))
    for made in (env, again):
        assert made.unwrapped.robot == RobotParameters(wheel_base=0.5)
        assert made.unwrapped.sim.camera.params == CameraParameters(tilt=1.0)
    a, b = env.reset(seed=4), again.reset(seed=4)
    assert_array_equal(a[0], b[0])
    lead = LeadCompensator()
    for _ in range(50):
        action = lead.act(a[0])
        a, b = env.step(action), again.step(action)
        assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        if a[2]:
            break
    assert dataclasses.asdict(env.unwrapped.robot)["wheel_base"] == 0.5
