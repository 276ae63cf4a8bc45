"""AMRTrack-v1 (scalar): ground-truth termination and scores, blind frames as
observations, a world per (track, seed)."""

import json
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from amr_gym import paper
from amr_gym.baselines.classical import PController
from amr_gym.envs.amr_track_v1 import AMRTrackV1Env
from amr_gym.world.disturbances import FloorDisturbances, Patch

ACTION_RANGE_WARNING = ".*symmetric and normalized"
V1_KEYS = {
    "centroid_px", "tracking_error_px", "lateral_error_m", "heading_error_rad", "s_m",
    "line_visible", "lap_progress", "total_progress", "laps_completed", "lap_times", "dv",
    "reward_terms", "sensor_centroid_px", "line_detected",
}  # fmt: skip


def _world_key(info) -> str:
    return json.dumps(info["conditions"], sort_keys=True, default=str)


def test_registered_and_v0_points_to_v1():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the newest version makes without a word
        env = gym.make("AMRTrack-v1")
    assert isinstance(env.unwrapped, AMRTrackV1Env)
    assert env.spec.max_episode_steps == 6000 and env.spec.version == 1
    # v0 stays (bit for bit), with Gymnasium's usual notice that a newer version exists,
    # and nothing else.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym.make("AMRTrack-v0")
    messages = [(w.category, str(w.message)) for w in caught]
    assert len(messages) == 1, messages
    category, message = messages[0]
    assert category is DeprecationWarning
    assert "AMRTrack-v0 is out of date" in message and "`v1`" in message


@pytest.mark.parametrize("plant", ["identified", "kinematic"])
def test_gymnasium_check_env_without_warnings(plant):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=ACTION_RANGE_WARNING)
        check_env(gym.make("AMRTrack-v1", plant=plant).unwrapped)


def test_sb3_check_env_only_warns_about_the_action_range():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym.make("AMRTrack-v1").unwrapped)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and "symmetric and normalized" in messages[0], messages


def test_pickled_env_continues_the_same_rollout():
    env = gym.make("AMRTrack-v1", conditions="randomized", centroid_method="raster")
    obs, _ = env.reset(seed=4)
    controller = PController()
    for _ in range(20):
        obs, *_ = env.step(controller.act(obs))
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(40):
        a, b = env.step(controller.act(obs)), twin.step(controller.act(obs))
        assert a[0].tobytes() == b[0].tobytes() and a[1:4] == b[1:4] and a[4] == b[4]
        obs = a[0]


@pytest.mark.parametrize("method", ["fast", "raster"])
def test_twenty_tracks_at_one_seed_give_distinct_worlds(method):
    worlds = {}
    for version in ("AMRTrack-v0", "AMRTrack-v1"):
        keys = set()
        for k in range(20):
            env = gym.make(
                version, track=f"generated-{k}", conditions="randomized", centroid_method=method
            )
            keys.add(_world_key(env.reset(seed=0)[1]))
        worlds[version] = len(keys)
    assert worlds["AMRTrack-v0"] == 1  # v0: one world per seed
    assert worlds["AMRTrack-v1"] >= 18


def test_disturbance_floor_differs_between_tracks_at_one_seed():
    floors = set()
    for k in range(5):
        env = gym.make(
            "AMRTrack-v1", track=f"generated-{k}", disturbances="paper", centroid_method="raster"
        )
        floors.add(env.reset(seed=3)[1]["disturbances"]["seed"])
    assert len(floors) == 5


_SCRIPT = """
import json, sys, gymnasium as gym, amr_gym
env = gym.make("AMRTrack-v1", track=sys.argv[1], conditions="randomized")
_, info = env.reset(seed=int(sys.argv[2]))
print(json.dumps(info["conditions"], sort_keys=True, default=str))
"""


def test_same_track_and_seed_give_the_same_world_in_fresh_processes(outputs_across_processes):
    outputs = outputs_across_processes(_SCRIPT, "generated-4", "11")
    assert len(outputs) == 1
    env = gym.make("AMRTrack-v1", track="generated-4", conditions="randomized")
    assert _world_key(env.reset(seed=11)[1]) == outputs.pop()
    assert _world_key(env.reset(seed=12)[1]) != _world_key(env.reset(seed=11)[1])


def test_nominal_v1_sees_what_v0_sees_and_scores_the_current_pose():
    """Same trajectory and observations as v0; v1's centroid is the frame the controller
    gets ``latency_frames`` steps later (ideal frames, fast centroid: ground truth is the
    current frame)."""
    runs = {}
    for version in ("AMRTrack-v0", "AMRTrack-v1"):
        env = gym.make(version, start_offset_px=40.0, measurement_noise_px=2.0)
        obs, info = env.reset(seed=5)
        controller, rows = PController(), [(obs[0], info)]
        for _ in range(300):
            obs, _, terminated, truncated, info = env.step(controller.act(obs))
            rows.append((obs[0], info))
            assert not (terminated or truncated)
        runs[version] = rows
    v0, v1 = runs["AMRTrack-v0"], runs["AMRTrack-v1"]
    assert [o for o, _ in v0] == [o for o, _ in v1]
    assert [i["centroid_px"] for _, i in v0] == [i["sensor_centroid_px"] for _, i in v1]
    latency = 2
    assert [i["centroid_px"] for _, i in v0[latency + 1 :]] == [
        i["centroid_px"] for _, i in v1[1:-latency]
    ]
    assert all(set(i) == V1_KEYS and i["line_detected"] and i["line_visible"] for _, i in v1)
    for _, info in v1[1:]:  # (reset's terms are zero)
        error = info["tracking_error_px"]
        assert error == info["centroid_px"] - paper.REFERENCE_PX
        assert info["reward_terms"]["tracking"] == -min((error / 160.0) ** 2, 1.0)


def _shadow_floor(track, s_centre: float, length: float) -> FloorDisturbances:
    """A shadow of gain 0.4 (below the threshold: it cuts the line) across the reference
    line at ``s_centre``, ``length`` metres along it, 0.6 m wide."""
    x, y, heading, _ = track.reference.sample(s_centre)
    shadow = Patch("shadow", "rectangle", (x, y), (length, 0.6), heading, 0.4, 0.0)
    return FloorDisturbances(seed=0, shadows=(shadow,))


def _drive_straight(version: str, floor, steps: int = 80):
    env = gym.make(version, track="straight", centroid_method="raster")
    env.unwrapped.sim.set_floor(floor)
    obs, info = env.reset(seed=0)
    rows = [(obs[0], 0.0, False, info)]
    for _ in range(steps):
        obs, reward, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
        rows.append((obs[0], reward, terminated, info))
        if terminated:
            break
    return rows


def test_blind_frames_do_not_end_v1_but_end_v0():
    track = gym.make("AMRTrack-v1", track="straight").unwrapped.track
    floor = _shadow_floor(track, track.start_s + 1.5, 0.6)
    v0 = _drive_straight("AMRTrack-v0", floor)
    assert v0[-1][2] and not v0[-1][3]["line_visible"]  # v0: the blind frame ends it
    assert v0[-1][3]["lateral_error_m"] == pytest.approx(0.0, abs=1e-9)  # on the line
    v1 = _drive_straight("AMRTrack-v1", floor)
    assert len(v1) == 81 and not any(t for _, _, t, _ in v1)
    blind = [k for k, (_, _, _, i) in enumerate(v1) if not i["line_detected"]]
    assert 1 <= len(blind) < 10 and blind == list(range(blind[0], blind[-1] + 1))
    assert blind[0] == len(v0) - 1  # the step v0 ended at
    held = v1[blind[0] - 1][0]
    for k in blind:
        obs, reward, _, info = v1[k]
        assert obs == held and info["line_visible"]  # held; ground truth sees the line
        assert info["sensor_centroid_px"] > paper.IMAGE_WIDTH_PX or info["sensor_centroid_px"] < 0
        assert info["reward_terms"]["failure"] == 0.0
    assert v1[blind[-1] + 1][3]["line_detected"]  # the line is back after the shadow


def test_first_frame_blind_holds_the_reference():
    track = gym.make("AMRTrack-v1", track="straight").unwrapped.track
    floor = _shadow_floor(track, track.start_s + 0.3, 1.0)
    obs, _, _, info = _drive_straight("AMRTrack-v1", floor, steps=3)[0]
    assert obs == paper.REFERENCE_PX and not info["line_detected"] and info["line_visible"]


#: A hard left turn, volts.
DV = 1.5


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_robot_off_the_line_ends_v1_on_ground_truth(plant):
    """A hard left turn: ground truth loses the line ``latency_frames`` (2) steps before
    the controller's frame does (v0's end), with the failure reward."""
    ends = {}
    for version in ("AMRTrack-v0", "AMRTrack-v1"):
        env = gym.make(version, plant=plant, track="straight")
        env.reset(seed=0)
        step, terminated = 0, False
        while not terminated and step < 200:
            _, _, terminated, _, info = env.step(np.array([DV], dtype=np.float32))
            step += 1
        assert terminated and not info["line_visible"] and info["laps_completed"] == 0
        assert info["reward_terms"]["failure"] == -10.0
        ends[version] = (step, info)
    step, info = ends["AMRTrack-v1"]
    assert step == ends["AMRTrack-v0"][0] - 2
    assert abs(info["centroid_px"] - paper.REFERENCE_PX) > paper.REFERENCE_PX
    assert info["line_detected"]  # the camera, 100 ms late, still saw it
    assert abs(info["lateral_error_m"]) > 0.05


def test_identified_v1_is_v0_with_the_new_keys():
    rows = {}
    for version in ("AMRTrack-v0", "AMRTrack-v1"):
        env = gym.make(version, plant="identified", measurement_noise_px=3.0)
        obs, _ = env.reset(seed=2)
        out = []
        for _ in range(400):
            obs, reward, terminated, _, info = env.step(np.array([0.8], dtype=np.float32))
            out.append((obs[0], reward, terminated, info["centroid_px"], info["line_visible"]))
            if terminated:
                break
        rows[version] = out
        if version == "AMRTrack-v1":
            assert info["sensor_centroid_px"] == info["centroid_px"]
            assert info["line_detected"] == info["line_visible"]
    v0, v1 = rows["AMRTrack-v0"], rows["AMRTrack-v1"]
    assert v0[:-1] == v1[:-1] and v1[-1][2] and v0[-1][1:] == v1[-1][1:]
    # The last step's line is out of the image: v0 observes it clipped, v1 holds the last.
    assert v0[-1][0] == paper.IMAGE_WIDTH_PX and v1[-1][0] == v1[-2][0]
