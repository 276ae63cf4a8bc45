"""AMRTrack-v0 on the identified plant: API, checkers, determinism, bad input."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from numpy.testing import assert_allclose, assert_array_equal

import amr_gym
from amr_gym import paper
from amr_gym.envs.amr_track import DV_MAX, AMRTrackEnv
from amr_gym.world.tracks import BUILTIN_TRACKS

PLANT = "identified"
#: The one warning both checkers may give: the action is in volts, not in [-1, 1].
ACTION_RANGE_WARNING = ".*symmetric and normalized"


def test_registered_on_import_and_by_module_path():
    assert "AMRTrack-v0" in gym.registry
    assert gym.spec("AMRTrack-v0").max_episode_steps == amr_gym.MAX_EPISODE_STEPS
    env = gym.make("amr_gym:AMRTrack-v0", plant=PLANT)
    assert isinstance(env.unwrapped, AMRTrackEnv)


def test_gymnasium_check_env_without_warnings():
    # Made outside: gym.make's "v0 is out of date" notice is not the checker's.
    env = gym.make("AMRTrack-v0", plant=PLANT).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=ACTION_RANGE_WARNING)
        check_env(env)


def test_sb3_check_env_only_warns_about_the_action_range():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    # Made outside: gym.make's "v0 is out of date" notice is not the checker's.
    env = gym.make("AMRTrack-v0", plant=PLANT).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and "symmetric and normalized" in messages[0], messages


def test_default_start_is_exactly_on_the_reference():
    env = gym.make("AMRTrack-v0", plant=PLANT)
    obs, info = env.reset(seed=123)
    assert obs.dtype == np.float32 and obs.shape == (1,)
    assert obs[0] == paper.REFERENCE_PX
    assert info["tracking_error_px"] == 0.0
    # At rest on a straight with dV = 0 the line stays centred.
    for _ in range(10):
        obs, *_ = env.step(np.zeros(1, np.float32))
    assert_allclose(obs, [paper.REFERENCE_PX])


def test_positive_dv_raises_the_centroid():
    env = gym.make("AMRTrack-v0", plant=PLANT, track="straight")
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.1], np.float32))
    obs, *_ = env.step(np.array([0.1], np.float32))
    assert obs[0] > paper.REFERENCE_PX


def _rollout(env, seed, steps, action_seed):
    env.action_space.seed(action_seed)
    out = []
    obs, info = env.reset(seed=seed)
    out.append(obs.copy())
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0.02)
        out.append(np.concatenate([obs, [reward, terminated, truncated]]))
        if terminated or truncated:
            obs, info = env.reset()
            out.append(obs.copy())
    return out


def _noisy_env():
    return gym.make(
        "AMRTrack-v0", plant=PLANT, track="oval", start_offset_px=40.0, measurement_noise_px=3.0
    )


def test_same_seed_same_rollout_across_a_reset():
    a = _rollout(_noisy_env(), seed=7, steps=400, action_seed=1)
    b = _rollout(_noisy_env(), seed=7, steps=400, action_seed=1)
    assert any(len(x) == 1 for x in a[1:]), "the rollout should span a reset"
    for x, y in zip(a, b, strict=True):
        assert_array_equal(x, y)
    c = _rollout(_noisy_env(), seed=8, steps=400, action_seed=1)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=False))


def test_pickled_env_continues_identically():
    env = _noisy_env()
    env.reset(seed=3)
    for _ in range(20):
        env.step(np.array([0.01], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(50):
        a = env.step(np.array([-0.02], np.float32))
        b = clone.step(np.array([-0.02], np.float32))
        assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        if a[2]:  # the line is lost (step 54): stepping on would need a reset
            break


@pytest.mark.parametrize("track", [*BUILTIN_TRACKS, "generated-2"])
def test_whole_episodes_stay_in_space_with_constant_info_keys(track):
    # The PID, which holds every built-in track (the lead loses generated-2's tightest
    # curve on this plant).
    from amr_gym.baselines import PIDController

    env = gym.make("AMRTrack-v0", plant=PLANT, track=track, measurement_noise_px=2.0)
    ctrl = PIDController()
    obs, info = env.reset(seed=0)
    keys = set(info)
    steps = 0
    while True:
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert np.all(np.isfinite(obs))
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs))
        steps += 1
        assert set(info) == keys
        assert isinstance(reward, float) and np.isfinite(reward)
        assert_allclose(sum(info["reward_terms"].values()), reward, rtol=1e-12)
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["laps_completed"] == 1 and info["line_visible"]


def test_lap_completion_terminates_with_the_nominal_lap_time():
    from amr_gym.baselines import LeadCompensator

    env = gym.make("AMRTrack-v0", plant=PLANT, track="oval", laps=2)
    ctrl = LeadCompensator()
    obs, info = env.reset(seed=0)
    while True:
        obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
        if terminated or truncated:
            break
    robot = env.unwrapped.robot
    nominal = env.unwrapped.track.lap_length / robot.nominal_speed
    assert info["laps_completed"] == 2 and terminated
    assert_allclose(info["lap_times"], [nominal, nominal], atol=paper.TS + 1e-9)


def test_losing_the_line_terminates_as_failure():
    env = gym.make("AMRTrack-v0", plant=PLANT, track="straight")
    env.reset(seed=0)
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(np.array([0.05], np.float32))
        if terminated:
            break
    assert terminated and not truncated and not info["line_visible"]
    assert info["reward_terms"]["failure"] < 0
    assert obs[0] == paper.IMAGE_WIDTH_PX  # clipped into the space


def test_time_limit_truncates_not_terminates():
    from amr_gym.baselines import LeadCompensator

    env = gym.make("AMRTrack-v0", plant=PLANT, max_episode_steps=50)
    ctrl = LeadCompensator()
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, _, terminated, truncated, _ = env.step(ctrl.act(obs))
    assert truncated and not terminated


def test_out_of_range_actions_are_clipped():
    env = gym.make("AMRTrack-v0", plant=PLANT)
    env.reset(seed=0)
    *_, info = env.step(np.array([100.0], np.float32))
    assert info["dv"] == DV_MAX
    assert DV_MAX == paper.V_MAX - paper.V_NOMINAL


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([np.nan], np.float32), "action must be finite, got nan"),
        (np.array([np.inf], np.float32), "action must be finite, got inf"),
        (np.zeros(2, np.float32), r"shape \(1,\).*got shape \(2,\)"),
        (np.zeros((1, 1), np.float32), r"got shape \(1, 1\)"),
    ],
)
def test_bad_actions_raise(action, match):
    env = gym.make("AMRTrack-v0", plant=PLANT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"track": "moon"}, ValueError, "unknown track 'moon'"),
        ({"track": 3}, TypeError, "track must be a name or a Track"),
        ({"plant": "magic"}, ValueError, "unknown plant 'magic'"),
        ({"laps": 0}, ValueError, "laps must be an integer >= 1, got 0"),
        ({"laps": 1.5}, ValueError, "laps must be an integer"),
        ({"start_offset_px": -1.0}, ValueError, r"start_offset_px must be a number in \[0.0, 160"),
        ({"start_offset_px": 500.0}, ValueError, "start_offset_px"),
        ({"measurement_noise_px": float("nan")}, ValueError, "measurement_noise_px"),
        ({"render_mode": "human"}, ValueError, "unknown render_mode 'human'"),
    ],
)
def test_bad_keywords_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        AMRTrackEnv(**{"plant": PLANT, **kwargs})


def test_rgb_array_render():
    env = gym.make("AMRTrack-v0", plant=PLANT, render_mode="rgb_array")
    assert env.metadata["render_fps"] == 20
    env.reset(seed=0)
    first = env.render()
    for _ in range(40):
        env.step(np.array([0.0], np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape == first.shape
    assert np.any(frame != first)  # the robot moved and left a trail
