"""The vector env's image paths (amr_gym/envs/_vector_camera.py) against the scalar env,
in lockstep: the raster and threshold centroids, the floor's disturbances (explicit and a
drawn condition's), image observations; AMRTrack-v0 and v1, both autoreset modes."""

import gymnasium as gym
import numpy as np
import pytest

from amr_gym.baselines.classical import LeadCompensator
from amr_gym.envs._vector_camera import RasterCameras
from amr_gym.world.camera import TrackCamera
from amr_gym.world.disturbances import resolve_disturbances
from amr_gym.world.geometry import Pose
from amr_gym.world.tracks import make_track

INFO_KEYS = ("centroid_px", "tracking_error_px", "lateral_error_m", "heading_error_rad")
INFO_KEYS += ("s_m", "line_visible", "lap_progress", "total_progress", "laps_completed", "dv")
V1_KEYS = ("sensor_centroid_px", "line_detected")
#: Sub-env i's controller: the lead times ``GAINS[i]`` on the centroid the scalar env
#: reports, or a constant ``-GAINS[i]`` volts (the robot leaves the line).
GAINS = [1.0, -1.2, 1.0, 0.5]
TRACKS = ["competition", "oval", "figure8-2", "generated-3"]


def _same_reset_info(info, i, scalar, where):
    for key in ("conditions", "disturbances"):
        if key in scalar:
            assert info[f"_{key}"][i] and info[key][i] == scalar[key], (where, key)
        else:
            assert key not in info or not info[f"_{key}"][i], (where, key)


def _same_info(info, i, scalar, keys, where):
    assert {k: info[k][i] for k in keys} == {k: scalar[k] for k in keys}, where
    assert info["lap_times"][i] == scalar["lap_times"], where
    terms = {k: info["reward_terms"][k][i] for k in scalar["reward_terms"]}
    assert terms == scalar["reward_terms"], where


def lockstep(env_id, steps=240, limit=110, mode="next_step", n=4, **kwargs):
    """The vector env and one scalar env per sub-env (seeded ``11 + i``), stepped with the
    same actions: bit-identical observations, rewards, ends, info; returns the ends seen."""
    venv = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", track=TRACKS,
        max_episode_steps=limit, autoreset_mode=mode, **kwargs,
    )  # fmt: skip
    scalars = [
        gym.make(env_id, track=TRACKS[i % len(TRACKS)], max_episode_steps=limit, **kwargs)
        for i in range(n)
    ]
    keys = INFO_KEYS + (V1_KEYS if env_id == "AMRTrack-v1" else ())
    obs, info = venv.reset(seed=11)
    assert venv.observation_space.contains(obs)
    centroids = []
    for i, env in enumerate(scalars):
        o, inf = env.reset(seed=11 + i)
        assert obs[i].dtype == o.dtype and obs[i].tobytes() == o.tobytes(), i
        _same_info(info, i, inf, keys, "reset")
        _same_reset_info(info, i, inf, "reset")
        centroids.append(inf["centroid_px"])
    leads = [LeadCompensator() for _ in range(n)]
    rng = np.random.default_rng(0)
    restart = [False] * n
    ends = {"lap": 0, "line_lost": 0, "time_limit": 0}
    for k in range(steps):
        action = np.stack(
            [
                (g * leads[i].act(np.array([centroids[i]])) if g > 0 else np.array([-g]))
                + 0.05 * rng.standard_normal()
                for i, g in enumerate(GAINS[:n])
            ]
        ).astype(np.float32)
        obs, reward, term, trunc, info = venv.step(action)
        for i, env in enumerate(scalars):
            where = f"step {k}, sub-env {i}"
            if restart[i] and mode == "next_step":
                (o, inf), r, te, tr = env.reset(), 0.0, False, False
                _same_reset_info(info, i, inf, where)
            else:
                o, r, te, tr, inf = env.step(action[i])
            if te or tr:
                ends["time_limit" if not te else "lap" if inf["line_visible"] else "line_lost"] += 1
            if mode == "same_step" and (te or tr):
                assert info["final_obs"][i].tobytes() == o.tobytes(), where
                final = {key: info["final_info"][key][i] for key in keys}
                assert final == {key: inf[key] for key in keys}, where
                o, inf = env.reset()
                _same_reset_info(info, i, inf, where)
            else:
                _same_info(info, i, inf, keys, where)
            assert obs[i].tobytes() == o.tobytes(), where
            assert (reward[i], term[i], trunc[i]) == (r, te, tr), where
            centroids[i] = inf["centroid_px"]
            if te or tr:
                leads[i].reset()
            restart[i] = te or tr
    return ends


RASTER_CASES = [
    {"centroid_method": "raster"},
    {"centroid_method": "raster", "conditions": "randomized"},
    {"centroid_method": "raster", "conditions": "shifted", "measurement_noise_px": 1.0},
    {"centroid_method": "raster", "disturbances": "paper", "start_offset_px": 10.0},
    {"centroid_method": "raster", "disturbances": "strong"},
]


@pytest.mark.parametrize("env_id", ["AMRTrack-v0", "AMRTrack-v1"])
@pytest.mark.parametrize("kwargs", RASTER_CASES, ids=lambda kw: ",".join(map(str, kw.values())))
def test_raster_sub_env_i_is_the_scalar_env(env_id, kwargs):
    ends = lockstep(env_id, **kwargs)
    assert ends["line_lost"] >= 2 and ends["time_limit"] >= 2, ends


@pytest.mark.parametrize("env_id", ["AMRTrack-v0", "AMRTrack-v1"])
def test_raster_same_step_autoreset_is_the_scalar_env(env_id):
    lockstep(env_id, mode="same_step", centroid_method="raster", conditions="randomized")


@pytest.mark.parametrize("env_id", ["AMRTrack-v0", "AMRTrack-v1"])
@pytest.mark.parametrize(
    "kwargs",
    [
        {"conditions": "randomized"},  # the fast centroid; the image shows the floor
        {"centroid_method": "raster", "disturbances": "paper"},
    ],
    ids=["fast-randomized", "raster-paper"],
)
@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_image_observations_are_the_scalar_envs(env_id, kwargs, mode):
    ends = lockstep(env_id, steps=150, limit=70, mode=mode, obs_mode="image", **kwargs)
    assert ends["line_lost"] >= 1 and ends["time_limit"] >= 1, ends


def test_image_observation_space_and_layout():
    venv = gym.make_vec("AMRTrack-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        obs_mode="image")  # fmt: skip
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 60, 80, 1) and obs.dtype == np.uint8
    assert venv.single_observation_space.shape == (60, 80, 1)
    # The line is white paint on a dark floor, in view at the start.
    assert obs.max() > 200 and np.median(obs) < 100


@pytest.mark.parametrize("env_id", ["AMRTrack-v0", "AMRTrack-v1"])
def test_threshold_centroid_is_the_scalar_envs(env_id):
    lockstep(env_id, steps=120, limit=60, n=3, centroid_method="threshold")


def test_v1_ground_truth_ends_while_the_raster_sensor_is_blind():
    """Under 'shifted' (strong floor), v1's raster frames go blind while ground truth
    sees the line (held observations), and the episodes end on ground truth."""
    venv = gym.make_vec("AMRTrack-v1", num_envs=4, vectorization_mode="vector_entry_point",
                        centroid_method="raster", conditions="shifted", track=TRACKS)  # fmt: skip
    lockstep("AMRTrack-v1", steps=200, limit=150, centroid_method="raster", conditions="shifted")
    obs, info = venv.reset(seed=11)
    blind = 0
    for _ in range(150):
        obs, _, term, _, info = venv.step(np.zeros((4, 1), dtype=np.float32))
        blind += int(np.sum(info["line_visible"] & ~info["line_detected"]))
    assert blind > 0


def test_raster_cameras_is_the_per_robot_measure():
    """The contract: RasterCameras.measure is TrackCamera.measure(..., 'raster') for the
    active robots and leaves the others as they were."""
    track = make_track("competition")
    plain, floored = TrackCamera(track), TrackCamera(track)
    params = resolve_disturbances("strong")
    floored.set_floor(params.draw(np.random.default_rng(1), track))
    cams = RasterCameras(3)
    cams.set(0, plain)
    cams.set(1, floored)
    cams.set(2, floored)
    start = track.start_pose(0.0)
    x = np.array([start.x, start.x, start.x + 0.01])
    y = np.array([start.y, start.y, start.y])
    theta = np.full(3, start.theta)
    s = np.full(3, track.start_s)
    lateral = np.array([0.0, 0.0, 0.01])
    frame = np.array([0, 3, 5], dtype=np.int64)
    c, area, seen = cams.measure(x, y, theta, s, lateral, frame, np.array([True, True, False]))
    for i, cam in enumerate((plain, floored)):
        m = cam.measure(Pose(x[i], y[i], theta[i]), s[i], lateral[i], "raster", int(frame[i]))
        assert (c[i], area[i], seen[i]) == (m.centroid_px, m.area_px, m.visible)
    assert (c[2], area[2], seen[2]) == (0.0, 0.0, False)
    c2, *_ = cams.measure(x, y, theta, s, lateral, frame, np.array([False, False, True]))
    m = floored.measure(Pose(x[2], y[2], theta[2]), s[2], lateral[2], "raster", 5)
    assert c2[2] == m.centroid_px and c2[0] == c[0]


@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_held_sub_envs_stay_as_they_are_and_the_others_run_on(mode):
    """hold(mask): the held sub-envs are not stepped (nor reset) until their reset; the
    others step exactly as without it."""
    kwargs = dict(num_envs=3, vectorization_mode="vector_entry_point", track=TRACKS[:3],
                  centroid_method="raster", conditions="randomized",
                  autoreset_mode=mode)  # fmt: skip
    held, free = gym.make_vec("AMRTrack-v0", **kwargs), gym.make_vec("AMRTrack-v0", **kwargs)
    held.reset(seed=5), free.reset(seed=5)
    mask = np.array([False, True, False])
    action = np.zeros((3, 1), dtype=np.float32)
    for k in range(30):
        if k == 10:
            held.unwrapped.hold(mask)
            frozen = held.unwrapped.poses[1].copy()
        o1, r1, t1, u1, i1 = held.step(action)
        o2, r2, t2, u2, i2 = free.step(action)
        assert o1[[0, 2]].tobytes() == o2[[0, 2]].tobytes()
        assert list(r1[[0, 2]]) == list(r2[[0, 2]])
        if k >= 10:
            assert r1[1] == 0.0 and not t1[1] and not u1[1]
            assert held.unwrapped.poses[1].tobytes() == frozen.tobytes()
    with pytest.raises(TypeError, match="must be a numpy bool array of shape"):
        held.unwrapped.hold([True, False, False])
    held.reset(seed=5, options={"reset_mask": mask})  # released by its reset
    held.step(action)
    assert held.unwrapped.poses[1].tobytes() != frozen.tobytes()


@pytest.mark.parametrize("centroid_method", ["fast", "raster"])
def test_step_without_info_is_step_less_its_info(centroid_method):
    """step_without_info: step's obs, rewards, ends and state bit for bit, the info's
    values read back (current_info, scored_centroid_px, last_dv); it refuses a step that
    would autoreset a sub-env (its reset info would be lost) and SAME_STEP, and a bad mask.
    """
    kwargs = dict(num_envs=3, vectorization_mode="vector_entry_point", track=TRACKS[:3],
                  centroid_method=centroid_method, conditions="randomized",
                  max_episode_steps=40)  # fmt: skip
    lean, full = gym.make_vec("AMRTrack-v1", **kwargs), gym.make_vec("AMRTrack-v1", **kwargs)
    lean.reset(seed=3), full.reset(seed=3)
    rng = np.random.default_rng(0)
    ended = np.zeros(3, dtype=bool)
    for _ in range(40):
        action = rng.uniform(-1.0, 1.0, (3, 1)).astype(np.float32)
        o1, r1, t1, u1 = lean.unwrapped.step_without_info(action)
        o2, r2, t2, u2, info = full.step(action)
        assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes()
        assert list(t1) == list(t2) and list(u1) == list(u2)
        assert lean.unwrapped.poses.tobytes() == full.unwrapped.poses.tobytes()
        assert lean.unwrapped.scored_centroid_px.tobytes() == info["centroid_px"].tobytes()
        assert lean.unwrapped.last_dv.tobytes() == info["dv"].tobytes()
        again = lean.unwrapped.current_info()
        for key in ("total_progress", "laps_completed", "line_visible", "s_m"):
            assert again[key].tobytes() == info[key].tobytes(), key
        assert list(again["lap_times"]) == list(info["lap_times"])
        done = (t1 | u1) & ~ended
        if done.any():  # the next step would reset them: refused, until they are held
            where = str(np.flatnonzero(done).tolist()).replace("[", r"\[").replace("]", r"\]")
            with pytest.raises(RuntimeError, match=f"sub-envs {where} finished and would be"):
                lean.unwrapped.step_without_info(action)
            lean.unwrapped.hold(done), full.unwrapped.hold(done)
            ended |= done
    assert ended.all()  # the time limit, if nothing else, ended all three
    lean.unwrapped.step_without_info(action)  # all held: nothing to reset
    with pytest.raises(TypeError, match="must be None or a numpy bool array of shape"):
        lean.unwrapped.current_info([True, False, True])
    same = gym.make_vec("AMRTrack-v1", **kwargs, autoreset_mode="same_step")
    same.reset(seed=3)
    with pytest.raises(RuntimeError, match="SAME_STEP resets in the step itself"):
        same.unwrapped.step_without_info(action)
