"""The native vector env of AMRTrack-v1 against the scalar AMRTrack-v1, in lockstep."""

import gymnasium as gym
import numpy as np
import pytest

from amr_gym.baselines.classical import LeadCompensator
from amr_gym.envs.amr_track_vector_v1 import AMRTrackV1VectorEnv

NOISY = {"measurement_noise_px": 1.0, "start_offset_px": 10.0}
INFO_KEYS = ("centroid_px", "tracking_error_px", "lateral_error_m", "heading_error_rad")
INFO_KEYS += ("s_m", "line_visible", "lap_progress", "total_progress", "laps_completed", "dv")
INFO_KEYS += ("sensor_centroid_px", "line_detected")


class MixedPolicy:
    """Sub-env i: the lead compensator times ``gains[i]``, or ``-gains[i]`` volts if the
    gain is negative (the robot leaves the line), plus a seeded perturbation."""

    def __init__(self, gains, seed=0):
        self.gains, self.leads = gains, [LeadCompensator() for _ in gains]
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs):
        out = [
            (g * lead.act(o) if g > 0 else np.array([-g])) + 0.05 * self.rng.standard_normal()
            for g, lead, o in zip(self.gains, self.leads, obs, strict=True)
        ]
        return np.stack(out).astype(np.float32)


def _same_info(info, i, scalar, where):
    assert {k: info[k][i] for k in INFO_KEYS} == {k: scalar[k] for k in INFO_KEYS}, where
    assert info["lap_times"][i] == scalar["lap_times"], where
    terms = {k: info["reward_terms"][k][i] for k in scalar["reward_terms"]}
    assert terms == scalar["reward_terms"], where
    if "conditions" in scalar:
        assert info["_conditions"][i] and info["conditions"][i] == scalar["conditions"], where


def lockstep(plant, tracks, gains, steps, limit, mode="next_step", **kwargs):
    """The v1 vector env and one scalar v1 env per sub-env, side by side: bit-identical
    obs, rewards, ends and info (v1's keys); returns the ends and blind frames seen."""
    n = len(gains)
    venv = gym.make_vec(
        "AMRTrack-v1", num_envs=n, vectorization_mode="vector_entry_point", plant=plant,
        track=tracks, max_episode_steps=limit, autoreset_mode=mode, **kwargs,
    )  # fmt: skip
    assert isinstance(venv.unwrapped, AMRTrackV1VectorEnv)
    scalars = [
        gym.make("AMRTrack-v1", plant=plant, track=tracks[i % len(tracks)],
                 max_episode_steps=limit, **kwargs)
        for i in range(n)
    ]  # fmt: skip
    obs, info = venv.reset(seed=11)
    for i, env in enumerate(scalars):
        o, inf = env.reset(seed=11 + i)
        assert obs[i].tobytes() == o.tobytes()
        _same_info(info, i, inf, "reset")
    policy, restart = MixedPolicy(gains), [False] * n
    ends = {"lap": 0, "line_lost": 0, "time_limit": 0}
    for k in range(steps):
        action = policy(obs)
        obs, reward, term, trunc, info = venv.step(action)
        for i, env in enumerate(scalars):
            where = f"step {k}, sub-env {i}"
            if restart[i] and mode == "next_step":
                (o, inf), r, te, tr = env.reset(), 0.0, False, False
            else:
                o, r, te, tr, inf = env.step(action[i])
            if te or tr:
                ends["time_limit" if not te else "lap" if inf["line_visible"] else "line_lost"] += 1
            if mode == "same_step" and (te or tr):
                assert info["final_obs"][i].tobytes() == o.tobytes(), where
                final = {key: info["final_info"][key][i] for key in INFO_KEYS}
                assert final == {key: inf[key] for key in INFO_KEYS}, where
                o, inf = env.reset()
            assert obs[i].tobytes() == o.tobytes(), where
            assert (reward[i], term[i], trunc[i]) == (r, te, tr), where
            if not (mode == "same_step" and (te or tr)):
                _same_info(info, i, inf, where)
            if te or tr:
                policy.leads[i].reset()
            restart[i] = te or tr
    return ends


@pytest.mark.parametrize("plant", ["kinematic", "identified"])
def test_nominal_and_noisy_sub_env_i_is_the_scalar_v1(plant):
    ends = lockstep(plant, ["oval", "competition", "generated-3"], [1.0, 1.0, -1.5, 0.4],
                    300, 150, **NOISY)  # fmt: skip
    assert ends["line_lost"] >= 1 and ends["time_limit"] >= 1, ends


def test_nominal_without_noise_is_the_scalar_v1():
    ends = lockstep("kinematic", ["competition"], [1.0, -1.5], 200, 100)
    assert ends["line_lost"] >= 1, ends


def test_randomized_conditions_sub_env_i_is_the_scalar_v1():
    """World per task: the same drawn worlds (info["conditions"]) as the scalar v1."""
    ends = lockstep("kinematic", ["oval", "competition", "generated-5"], [1.0, 1.0, -1.5],
                    300, 150, conditions="randomized", **NOISY)  # fmt: skip
    assert ends["line_lost"] >= 1 and ends["time_limit"] >= 1, ends


def test_shifted_conditions_dropped_frames_sub_env_i_is_the_scalar_v1():
    """Late and lost frames: the kernel's ground truth of a dropped frame's pose."""
    ends = lockstep("kinematic", ["oval"], [1.0, -1.5], 200, 100, conditions="shifted")
    assert ends["line_lost"] >= 1, ends


@pytest.mark.parametrize("plant", ["kinematic", "identified"])
def test_same_step_autoreset_matches_the_scalar_v1(plant):
    ends = lockstep(plant, ["oval"], [1.0, -1.5], 250, 120, mode="same_step", **NOISY)
    assert ends["line_lost"] >= 1 and ends["time_limit"] >= 1, ends


def test_ground_truth_ends_before_the_sensor_loses_the_line():
    """Off the line: the episode ends on ground truth while the camera's frame, 100 ms
    late, still shows the line (v0's vector env ends 2 steps later)."""
    ends = {}
    for version in ("AMRTrack-v0", "AMRTrack-v1"):
        venv = gym.make_vec(
            version, num_envs=2, vectorization_mode="vector_entry_point", track="straight"
        )
        venv.reset(seed=0)
        step, term = 0, np.zeros(2, dtype=bool)
        while not term.all() and step < 200:
            _, reward, term, _, info = venv.step(np.full((2, 1), 1.5, dtype=np.float32))
            step += 1
        assert term.all() and (reward < -10.0).all() and not info["line_visible"].any()
        ends[version] = step, info
    assert ends["AMRTrack-v1"][0] == ends["AMRTrack-v0"][0] - 2
    assert ends["AMRTrack-v1"][1]["line_detected"].all()
    assert "line_detected" not in ends["AMRTrack-v0"][1]


def test_twenty_tracks_at_one_seed_give_the_scalar_v1s_distinct_worlds():
    import json

    tracks = [f"generated-{k}" for k in range(20)]
    venv = AMRTrackV1VectorEnv(num_envs=20, track=tracks, conditions="randomized")
    _, info = venv.reset(seed=[0] * 20)
    worlds = [json.dumps(w, sort_keys=True, default=str) for w in info["conditions"]]
    assert len(set(worlds)) >= 18
    scalar = gym.make("AMRTrack-v1", track=tracks[7], conditions="randomized")
    key = json.dumps(scalar.reset(seed=0)[1]["conditions"], sort_keys=True, default=str)
    assert key == worlds[7]


def test_serial_and_threaded_kernels_agree_on_v1():
    import numba

    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    outs = []
    for num_threads in (1, threads):
        env = AMRTrackV1VectorEnv(
            num_envs=4, track=["oval", "competition"], conditions="shifted",
            measurement_noise_px=1.0, num_threads=num_threads,
        )  # fmt: skip
        obs, _ = env.reset(seed=3)
        rows = [obs.copy()]
        for k in range(300):
            action = np.full((4, 1), 0.3 * np.sin(0.05 * k), dtype=np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            rows += [obs.copy(), reward.copy(), terminated.copy(), info["centroid_px"].copy()]
        outs.append(rows)
    assert all(np.array_equal(a, b) for a, b in zip(*outs, strict=True))
