"""The raw env's lifecycle (issue 10, items 14, 15, 16 and 22): it steps only inside an
episode, validates reset options, keeps a bounded render history, and reports lap times
without accumulated rounding.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import amr_gym  # noqa: F401  (registers the env)
from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.envs.amr_track import RENDER_HISTORY, AMRTrackEnv
from amr_gym.plants.identified import IdentifiedRobot
from amr_gym.world.tracks import make_track


def _lose_the_line(env: AMRTrackEnv) -> dict:
    env.reset(seed=0)
    for _ in range(1000):
        _, _, terminated, _, info = env.step(np.array([3.5], np.float32))
        if terminated:
            return info
    raise AssertionError("a full dV did not lose the line")


@pytest.mark.parametrize("plant", ["identified", "kinematic"])
def test_step_after_termination_raises_until_reset(plant):
    env = AMRTrackEnv(plant=plant, track="oval", render_mode="rgb_array")
    info = _lose_the_line(env)
    assert not info["line_visible"]
    for _ in range(3):  # every further step, not only the first
        with pytest.raises(gym.error.ResetNeeded, match="after the episode terminated.*reset"):
            env.step(np.array([3.5], np.float32))
    assert env.render().ndim == 3  # the last frame can still be drawn
    obs, info = env.reset(seed=1)
    assert info["line_visible"] and env.observation_space.contains(obs)
    env.step(np.array([0.0], np.float32))


def test_step_after_the_last_lap_raises():
    env = AMRTrackEnv(plant="identified", track="oval")
    lead = LeadCompensator()
    obs, _ = env.reset(seed=0)
    terminated = False
    while not terminated:
        obs, _, terminated, _, info = env.step(lead.act(obs))
    assert info["laps_completed"] == 1
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        env.step(lead.act(obs))


def test_the_identified_plant_is_not_stepped_past_a_lost_line():
    robot = IdentifiedRobot(make_track("oval"))
    while robot.line_visible:
        robot.step(3.5)
    with pytest.raises(RuntimeError, match="the line has left the image.*reset"):
        robot.step(0.0)
    robot.reset()
    robot.step(0.0)
    assert robot.line_visible


@pytest.mark.parametrize("call", ["step", "render"])
def test_step_and_render_before_the_first_reset_raise(call):
    env = AMRTrackEnv(plant="identified", render_mode="rgb_array")
    args = (np.array([0.0], np.float32),) if call == "step" else ()
    with pytest.raises(gym.error.ResetNeeded, match=rf"{call}\(\) before reset\(\)"):
        getattr(env, call)(*args)


@pytest.mark.parametrize("call", ["step", "render"])
def test_step_and_render_after_close_raise(call):
    env = AMRTrackEnv(plant="identified", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([0.0], np.float32))
    env.close()
    args = (np.array([0.0], np.float32),) if call == "step" else ()
    with pytest.raises(gym.error.ClosedEnvironmentError, match=rf"{call}\(\) on a closed"):
        getattr(env, call)(*args)
    env.reset(seed=0)  # a new episode opens it again
    env.step(np.array([0.0], np.float32))


@pytest.mark.parametrize(
    "options, error, match",
    [
        ("fast", TypeError, "options must be None or a dict, got str"),
        ([("seed", 1)], TypeError, "options must be None or a dict, got list"),
        ({"start_offset_px": 10.0}, ValueError, "unknown reset option.*'start_offset_px'.*none"),
    ],
)
def test_reset_validates_options(options, error, match):
    env = AMRTrackEnv(plant="identified")
    with pytest.raises(error, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("options", [None, {}])
def test_reset_takes_no_options(options):
    env = AMRTrackEnv(plant="identified")
    a, _ = env.reset(seed=0, options=options)
    b, _ = AMRTrackEnv(plant="identified").reset(seed=0)
    assert a == b


def _long_run(steps: int) -> AMRTrackEnv:
    env = AMRTrackEnv(plant="identified", track="oval", laps=10**6, render_mode="rgb_array")
    lead = LeadCompensator()
    obs, _ = env.reset(seed=0)
    for _ in range(steps):
        obs, _, terminated, _, _ = env.step(lead.act(obs))
        assert not terminated
    return env


def test_render_history_keeps_the_last_points():
    env = _long_run(RENDER_HISTORY + 500)
    assert len(env._trail) == len(env._centroids) == RENDER_HISTORY
    assert env._trail[-1] == (env.sim.pose.x, env.sim.pose.y)
    assert env.render().ndim == 3


@pytest.mark.slow
def test_render_history_is_bounded_over_200k_steps():
    env = _long_run(200_000)
    assert len(env._trail) == len(env._centroids) == RENDER_HISTORY
    assert env._trail.maxlen == env._centroids.maxlen == RENDER_HISTORY
    assert env.render().ndim == 3


def test_lap_times_are_whole_periods_without_drift():
    env = AMRTrackEnv(plant="identified", track="oval", laps=3)
    lead = LeadCompensator()
    obs, info = env.reset(seed=0)
    terminated, steps, ends = False, 0, []
    while not terminated:
        obs, _, terminated, _, info = env.step(lead.act(obs))
        steps += 1
        if info["laps_completed"] > len(ends):
            ends.append(steps)
    assert info["laps_completed"] == 3
    periods = [int(n) for n in np.diff([0, *ends])]
    for lap_time, n in zip(info["lap_times"], periods, strict=True):
        # What a user reads: n periods of 0.05 s, printed as such (33.9, not 33.90000000000021).
        assert lap_time == round(n * paper.TS, 9)
        assert repr(lap_time) == repr(round(n * paper.TS, 6))
