"""The native vector env (amr_gym/envs/amr_track_vector.py) against the scalar env, and
its SB3 adapter (amr_gym/train/vec_env.py)."""

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import amr_gym
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.baselines.ppo import FeatureConfig, PolicyFeatures
from amr_gym.envs.amr_track_vector import AMRTrackVectorEnv
from amr_gym.plants import RobotParameters
from amr_gym.plants.conditions import PRESETS, Conditions, World
from amr_gym.world.tracks import BUILTIN_TRACKS

NOISY = {"measurement_noise_px": 1.0, "start_offset_px": 10.0}
#: Every built-in track, and a generated one (another point count).
TRACKS = [*BUILTIN_TRACKS, "generated-3"]
INFO_KEYS = ("centroid_px", "tracking_error_px", "lateral_error_m", "heading_error_rad")
INFO_KEYS += ("s_m", "line_visible", "lap_progress", "total_progress", "laps_completed", "dv")


class MixedPolicy:
    """Sub-env i: the lead compensator scaled by ``gains[i]`` (1 completes laps), or a
    constant ``-gains[i]`` volts if negative (loses the line), plus a seeded
    perturbation; restarts with the episode.
    """

    def __init__(self, gains, seed=0):
        self.gains = gains
        self.leads = [LeadCompensator() for _ in gains]
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs):
        out = [
            (g * lead.act(o) if g > 0 else np.array([-g])) + 0.05 * self.rng.standard_normal()
            for g, lead, o in zip(self.gains, self.leads, obs, strict=True)
        ]
        return np.stack(out).astype(np.float32)

    def restart(self, i):
        self.leads[i].reset()


def assert_same_conditions(info, scalar_info, i, where):
    """The world sub-env i drew at its reset is the scalar env's (or neither drew one)."""
    if "conditions" in scalar_info:
        assert info["_conditions"][i], where
        assert info["conditions"][i] == scalar_info["conditions"], where
    else:
        assert "conditions" not in info or not info["_conditions"][i], where


def lockstep(plant, tracks, gains, steps, max_episode_steps, mode="next_step", **kwargs):
    """Step the vector env and one scalar gym.make env per sub-env side by side; assert
    bit-identical obs, rewards, terminations, truncations and info; return the ends seen.
    """
    n = len(gains)
    venv = gym.make_vec(
        "AMRTrack-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        plant=plant,
        track=tracks,
        max_episode_steps=max_episode_steps,
        autoreset_mode=mode,
        **kwargs,
    )
    conditions = kwargs.pop("conditions", "nominal")
    each = conditions if isinstance(conditions, list) else [conditions]
    scalars = [
        gym.make(
            "AMRTrack-v0",
            plant=plant,
            track=tracks[i % len(tracks)],
            max_episode_steps=max_episode_steps,
            conditions=each[i % len(each)],
            **kwargs,
        )
        for i in range(n)
    ]
    obs, info = venv.reset(seed=11)
    for i, env in enumerate(scalars):
        o, inf = env.reset(seed=11 + i)
        assert obs[i].tobytes() == o.tobytes()
        assert all(info[k][i] == inf[k] for k in INFO_KEYS)
        assert_same_conditions(info, inf, i, "reset")
    policy = MixedPolicy(gains)
    restart = [False] * n
    ends = {"lap": 0, "line_lost": 0, "time_limit": 0}
    for k in range(steps):
        action = policy(obs)
        obs, reward, term, trunc, info = venv.step(action)
        assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
        for i, env in enumerate(scalars):
            where = f"step {k}, sub-env {i} ({tracks[i % len(tracks)]})"
            if restart[i] and mode == "next_step":
                o, inf = env.reset()
                r, te, tr = 0.0, False, False
                assert_same_conditions(info, inf, i, where)
            else:
                o, r, te, tr, inf = env.step(action[i])
            if te or tr:
                end = "time_limit" if not te else ("lap" if inf["line_visible"] else "line_lost")
                ends[end] += 1
            if mode == "same_step" and (te or tr):
                assert info["_final_obs"][i], where
                assert info["final_obs"][i].tobytes() == o.tobytes(), where
                final = {key: info["final_info"][key][i] for key in INFO_KEYS}
                assert final == {key: inf[key] for key in INFO_KEYS}, where
                o, inf = env.reset()
                assert_same_conditions(info, inf, i, where)
            assert obs[i].tobytes() == o.tobytes(), where
            assert (reward[i], term[i], trunc[i]) == (r, te, tr), where
            if not (mode == "same_step" and (te or tr)):
                assert {key: info[key][i] for key in INFO_KEYS} == {
                    key: inf[key] for key in INFO_KEYS
                }, where
                assert info["lap_times"][i] == inf["lap_times"], where
                terms = {key: info["reward_terms"][key][i] for key in inf["reward_terms"]}
                assert terms == inf["reward_terms"], where
            if te or tr:
                policy.restart(i)
            restart[i] = te or tr
    return ends


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["kinematic", "identified"])
def test_sub_env_i_is_the_scalar_env_bit_for_bit(plant):
    """Every built-in track (and a generated one), noise and start offsets on, whole
    episodes with resets: laps, lost lines and time limits all occur.
    """
    gains = [1.0, 1.0, 1.0, 1.0, -1.5, 1.0, 0.4, 1.0]
    ends = lockstep(plant, TRACKS, gains, 900, 420, **NOISY)
    assert min(ends.values()) >= 1, ends


@pytest.mark.parametrize("plant", ["kinematic", "identified"])
def test_same_step_autoreset_matches_the_scalar_env(plant):
    ends = lockstep(plant, ["oval"], [1.0, -1.5], 250, 120, mode="same_step", **NOISY)
    assert ends["line_lost"] >= 1 and ends["time_limit"] >= 1, ends


def test_registered_time_limit_truncates_like_the_scalar_env():
    venv = gym.make_vec("AMRTrack-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.unwrapped.max_episode_steps == gym.spec("AMRTrack-v0").max_episode_steps
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    limit = amr_gym.MAX_EPISODE_STEPS
    ends = lockstep("identified", ["oval"], [1.0, 1.0], limit, limit, laps=100)
    assert ends == {"lap": 0, "line_lost": 0, "time_limit": 2}


def test_seeds_list_and_reset_mask():
    env = AMRTrackVectorEnv(num_envs=3, plant="identified", **NOISY)
    obs, _ = env.reset(seed=[5, 6, 7])
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, again)
    assert env.np_random_seed == (5, 6, 7)
    env.step(np.zeros((3, 1)))
    moved = env._measured.copy()
    obs, info = env.reset(seed=[9, 9, 9], options={"reset_mask": np.array([False, True, False])})
    assert info["_centroid_px"].tolist() == [False, True, False]
    assert obs[0, 0] == np.float32(moved[0]) and env.np_random_seed == (5, 9, 7)


def test_info_follows_gymnasium_vector_conventions():
    env = AMRTrackVectorEnv(num_envs=4, plant="kinematic", track=["oval", "competition"])
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.full((4, 1), 0.1, np.float32))
    for key in INFO_KEYS + ("lap_times", "reward_terms"):
        assert info[f"_{key}"].dtype == np.bool_ and info[f"_{key}"].all()
    assert info["laps_completed"].dtype == np.int64 and info["line_visible"].dtype == np.bool_
    terms = info["reward_terms"]
    total = terms["progress"] + terms["tracking"] + terms["effort"] + terms["failure"]
    np.testing.assert_array_equal(total, reward)
    assert [t.name for t in (env.track_of(i) for i in range(4))] == ["oval", "competition"] * 2


def test_tracks_from_a_family_and_a_list():
    env = AMRTrackVectorEnv(num_envs=5, plant="identified", track="generated-10..12")
    names = [env.track_of(i).name for i in range(5)]
    assert names == ["generated-10", "generated-11", "generated-12", "generated-10", "generated-11"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        # Images and the raster centroid are batched now (tests/test_vector_env_raster.py).
        ({"render_mode": "rgb_array"}, 'vectorization_mode="sync"'),
        ({"num_envs": 0}, "num_envs must be an integer >= 1"),
        ({"autoreset_mode": "later"}, "unknown autoreset_mode 'later'"),
        ({"track": []}, "track list is empty"),
        ({"track": "generated-5..2"}, "empty track family"),
        ({"track_sampling": "shuffle"}, "unknown track_sampling"),
        ({"max_episode_steps": 0}, "max_episode_steps must be None or an integer >= 1"),
        ({"laps": 0}, "laps must be an integer >= 1"),
        ({"plant": "bicycle"}, "unknown plant 'bicycle'"),
    ],
)
def test_bad_arguments_raise_clearly(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        AMRTrackVectorEnv(**{"num_envs": 2, **kwargs})


def test_bad_actions_raise_clearly():
    env = AMRTrackVectorEnv(num_envs=2, plant="identified")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 1\)"):
        env.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="finite, got nan for sub-env 1"):
        env.step(np.array([[0.0], [np.nan]]))


def test_batch_features_are_the_policy_features():
    config = FeatureConfig(history=4, action_limit_v=1.0, integral_decay=0.9)
    from amr_gym.train.vec_env import BatchFeatures

    batch, single = BatchFeatures(3, config), [PolicyFeatures(config) for _ in range(3)]
    rng = np.random.default_rng(1)
    for k in range(20):
        c = rng.uniform(0, 320, 3)
        if k == 9:  # episode 1 restarts
            batch.reset(np.array([False, True, False]))
            single[1].reset()
        got = batch.observe(c)
        want = np.stack([f.observe(np.array([ci])) for f, ci in zip(single, c, strict=True)])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-7)
        a = rng.uniform(-1.5, 1.5, 3)
        dv = batch.record(a)
        np.testing.assert_allclose(
            dv, [f.record(ai) for f, ai in zip(single, a, strict=True)], atol=1e-12
        )


def test_sb3_vec_env_learns_and_answers_attributes():
    from stable_baselines3 import PPO

    from amr_gym.train.vec_env import AMRTrackVecEnv

    venv = AMRTrackVecEnv(
        4, ["generated-0", "generated-1"], {"plant": "kinematic", **NOISY}, FeatureConfig(), 50
    )
    venv.seed(3)
    first = venv.reset()
    venv.seed(3)
    np.testing.assert_array_equal(venv.reset(), first)
    assert venv.get_attr("np_random_seed") == [3, 4, 5, 6]
    assert {t.name for t in venv.get_attr("track")} <= {"generated-0", "generated-1"}
    assert venv.get_attr("laps", indices=[0, 2]) == [1, 1]
    with pytest.raises(AttributeError, match="no per-sub-env method 'render'"):
        venv.env_method("render")
    from stable_baselines3.common.utils import check_for_correct_spaces
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    check_for_correct_spaces(venv, venv.observation_space, venv.action_space)
    checked = VecCheckNan(VecMonitor(venv), raise_exception=True)
    model = PPO("MlpPolicy", checked, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps == 256


def test_failure_weight_charges_the_step_the_line_is_lost_and_no_other():
    """Sub-env 0 steers off the line at full dV, sub-env 1 drives straight on: the
    failure weight changes the reward of sub-env 0's last step by exactly its value and
    nothing else (an independent run without it is the reference)."""
    from amr_gym.train.vec_env import AMRTrackVecEnv

    rewards = []
    for weight in (0.0, 50.0):
        shaping = {"error_weight": 1.0, "failure_weight": weight}
        venv = AMRTrackVecEnv(
            2, ["oval"], {"plant": "kinematic"}, FeatureConfig(action_limit_v=3.5), 50,
            shaping, env_id="AMRTrack-v1",
        )  # fmt: skip
        venv.seed(0)
        venv.reset()
        got = []
        for _ in range(6):
            _, r, done, _ = venv.step(np.array([[1.0], [0.0]], dtype=np.float32))
            got.append((r.copy(), done.copy()))
        rewards.append(got)
    lost = [k for k, (_, done) in enumerate(rewards[0]) if done[0]]
    assert lost and not any(done[1] for _, done in rewards[0])
    for k, ((a, _), (b, _)) in enumerate(zip(*rewards, strict=True)):
        want = a - np.array([50.0 if k in lost else 0.0, 0.0], dtype=np.float32)
        np.testing.assert_allclose(b, want, rtol=0, atol=1e-4)
    with pytest.raises(ValueError, match="unknown shaping weights: crash .*failure_weight"):
        AMRTrackVecEnv(2, ["oval"], {"plant": "kinematic"}, shaping={"crash": 1.0})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"plant": "dynamic"}, "plant='dynamic' is not batched"),
        # Served now (tests/test_vector_env_raster.py); what the scalar env refuses of them:
        ({"disturbances": "paper"}, "centroid_method='fast' does not see them"),
        ({"plant": "identified", "centroid_method": "raster"}, "has no camera"),
        ({"plant": "identified", "obs_mode": "image"}, "needs a plant with a camera"),
        ({"conditions": "randomized", "plant": "identified"}, "identified plant has no motors"),
        ({"conditions": []}, "conditions list is empty"),
        ({"conditions": "windy"}, "unknown conditions 'windy'"),
    ],
)
def test_what_is_not_batched_says_so(kwargs, match):
    # Never a silent kinematic kernel for the rigid body, nor a nominal robot for a drawn one.
    with pytest.raises(ValueError, match=match):
        gym.make_vec("AMRTrack-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


# ---------------------------------------------------------------------- conditions
def drawn_world(preset, seed=4):
    """A fixed World drawn from ``preset`` (the same world every episode)."""
    return PRESETS[preset].draw(np.random.default_rng(seed))


#: Robot and noise only: what the identified plant takes of a world.
IDENTIFIED_CONDITIONS = Conditions(
    robots="ensemble",
    speed_scale=(0.9, 1.1),
    wheel_base_scale=(0.9, 1.1),
    measurement_noise_px=(0.5, 3.0),
)


@pytest.mark.parametrize(
    ("plant", "conditions"),
    [
        ("kinematic", "randomized"),
        ("kinematic", "shifted"),
        ("identified", IDENTIFIED_CONDITIONS),
    ],
)
def test_conditions_sub_env_i_is_the_scalar_env(plant, conditions):
    """Each sub-env draws its own world at each reset, as the scalar env does: same
    obs, rewards, ends, info and info["conditions"], resets included.
    """
    ends = lockstep(plant, ["oval", "competition"], [1.0, 1.0, -1.5], 300, 150,
                    conditions=conditions, **NOISY)  # fmt: skip
    assert ends["line_lost"] >= 1 and ends["time_limit"] >= 1, ends


@pytest.mark.slow
@pytest.mark.parametrize(
    ("plant", "conditions"),
    [
        ("kinematic", "randomized"),
        ("kinematic", "shifted"),
        ("kinematic", "fixed-shifted"),
        ("identified", IDENTIFIED_CONDITIONS),
        ("identified", "fixed-robot"),
    ],
)
def test_conditions_on_every_track_bit_for_bit(plant, conditions):
    if conditions == "fixed-shifted":  # late and lost frames, asymmetry, sag, latency + 1
        conditions = drawn_world("shifted")
        assert not (conditions.frames_ideal or conditions.motors_ideal)
    elif conditions == "fixed-robot":
        world = drawn_world("randomized")
        conditions = World(robot=world.robot, member=world.member, measurement_noise_px=2.0)
    gains = [1.0, 1.0, 1.0, 1.0, -1.5, 1.0, 0.4, 1.0]
    ends = lockstep(plant, TRACKS, gains, 700, 300, conditions=conditions, **NOISY)
    assert ends["line_lost"] >= 1 and ends["time_limit"] + ends["lap"] >= 1, ends


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_a_list_of_conditions_one_per_sub_env(mode):
    conditions = ["randomized", "nominal", drawn_world("shifted", seed=7)]
    ends = lockstep("kinematic", ["oval"], [1.0, 1.0, 1.0, -1.5], 250, 120, mode=mode,
                    conditions=conditions, **NOISY)  # fmt: skip
    assert ends["line_lost"] >= 1, ends


@dataclass(frozen=True)
class WindyWorld(World):
    """A world with an effect the batch kernels do not know."""

    wind: float = 0.0


def test_a_world_field_the_kernels_do_not_know_raises():
    calm = WindyWorld(robot=RobotParameters())
    AMRTrackVectorEnv(num_envs=2, conditions=calm)  # at its default: nothing to apply
    with pytest.raises(ValueError, match="WindyWorld field 'wind' is not batched yet"):
        AMRTrackVectorEnv(num_envs=2, conditions=WindyWorld(robot=RobotParameters(), wind=1.0))


def test_ppo_trains_on_the_vector_env_under_conditions():
    """``train.ppo``'s native VecEnv with ``env.conditions = {"conditions": "randomized"}``:
    every sub-env draws its own robot at each reset (the DR training of issue 14).
    """
    from stable_baselines3 import PPO

    from amr_gym.train import ppo

    config = ppo.load_config()
    config["n_envs"], config["env"]["train_tracks"] = 4, 2
    config["env"]["conditions"] = {**config["env"]["conditions"], "conditions": "randomized"}
    venv = ppo.make_vec_env(config, seed=0, run_dir=None)
    inner = venv.venv.vector_env
    assert config["vec_env"] == "native" and inner.conditions == [PRESETS["randomized"]] * 4
    venv.reset()
    members = {d["member"] for d in inner._world_info}
    assert len(members) == 4, members  # four robots of the ensemble
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64


@pytest.mark.parametrize("plant", ["kinematic", "identified"])
def test_serial_and_threaded_kernels_give_the_same_trajectories(plant):
    """One kernel thread runs the serial twins of the batch kernels, more threads the
    ``prange`` ones: the same observations, rewards and ends, bit for bit."""
    import numba

    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    outs = []
    for num_threads in (1, threads):
        env = gym.make_vec(
            "AMRTrack-v0", num_envs=6, vectorization_mode="vector_entry_point", plant=plant,
            track=["competition", "oval", "generated-3"], conditions="randomized"
            if plant == "kinematic" else "nominal", measurement_noise_px=1.0,
            num_threads=num_threads,
        )  # fmt: skip
        obs, _ = env.reset(seed=11)
        rows = [obs.copy()]
        for k in range(400):
            action = np.full((6, 1), 0.05 * np.sin(0.05 * k), dtype=np.float32)
            obs, reward, terminated, truncated, _ = env.step(action)
            rows += [obs.copy(), reward.copy(), terminated.copy(), truncated.copy()]
        env.close()
        outs.append(rows)
    assert all(np.array_equal(a, b) for a, b in zip(*outs, strict=True))
