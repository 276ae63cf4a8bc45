"""AMRTrack-v0 on the kinematic plant (the default): spaces over whole episodes, both
observation modes, checkers, determinism, the paper's controllers, rendering."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from numpy.testing import assert_allclose, assert_array_equal

import amr_gym  # noqa: F401
from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator, PController
from amr_gym.bench.evaluation import run_episode
from amr_gym.envs.amr_track import AMRTrackEnv
from amr_gym.world.tracks import BUILTIN_TRACKS

ACTION_RANGE_WARNING = ".*symmetric and normalized"


class _LeadOnInfo:
    """The lead compensator fed with ``info["centroid_px"]`` (for image observations)."""

    def __init__(self):
        self.lead = LeadCompensator()

    def reset(self):
        self.lead.reset()

    def act(self, info):
        return self.lead.act(np.array([info["centroid_px"]]))


def test_kinematic_is_the_default_plant():
    env = gym.make("AMRTrack-v0")
    assert env.unwrapped.plant_name == "kinematic"
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs[0] == paper.REFERENCE_PX
    assert info["line_visible"]


def test_positive_dv_raises_the_centroid():
    env = gym.make("AMRTrack-v0", track="straight")
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.05], np.float32))
    for _ in range(5):
        obs, *_ = env.step(np.zeros(1, np.float32))
    assert obs[0] > paper.REFERENCE_PX + 1.0


def test_same_info_keys_as_the_identified_plant():
    _, kin = gym.make("AMRTrack-v0").reset(seed=0)
    _, ident = gym.make("AMRTrack-v0", plant="identified").reset(seed=0)
    assert set(kin) == set(ident)


@pytest.mark.parametrize(
    "track, obs_mode",
    [
        *[(t, "centroid") for t in (*BUILTIN_TRACKS, "generated-5")],
        *[(t, "image") for t in BUILTIN_TRACKS],
    ],
)
def test_obs_in_space_and_finite_over_full_episodes(track, obs_mode):
    env = gym.make("AMRTrack-v0", track=track, obs_mode=obs_mode, start_offset_px=30.0)
    controller = _LeadOnInfo()
    controller.reset()
    obs, info = env.reset(seed=1)
    keys = set(info)
    steps, done = 0, False
    while not done:
        assert env.observation_space.contains(obs)
        assert obs.dtype == env.observation_space.dtype
        assert np.all(np.isfinite(obs))
        obs, reward, terminated, truncated, info = env.step(controller.act(info))
        assert set(info) == keys and np.isfinite(reward)
        assert sum(info["reward_terms"].values()) == pytest.approx(reward)
        done = terminated or truncated
        steps += 1
    assert env.observation_space.contains(obs)
    assert info["laps_completed"] == 1, (track, steps, info["s_m"])


def test_image_observation_is_a_fresh_array():
    env = gym.make("AMRTrack-v0", obs_mode="image")
    first, _ = env.reset(seed=0)
    kept = first.copy()
    env.step(np.array([0.3], np.float32))
    assert_array_equal(first, kept)


@pytest.mark.parametrize("obs_mode", ["centroid", "image"])
def test_gymnasium_check_env(obs_mode):
    # Made outside: gym.make's "v0 is out of date" notice is not the checker's.
    env = gym.make("AMRTrack-v0", obs_mode=obs_mode).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=ACTION_RANGE_WARNING)
        check_env(env)


def test_sb3_check_env_image_without_image_warnings():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    # Made outside: gym.make's "v0 is out of date" notice is not the checker's.
    env = gym.make("AMRTrack-v0", obs_mode="image").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and "symmetric and normalized" in messages[0], messages


def test_sb3_cnn_policy_accepts_the_image():
    from stable_baselines3 import PPO

    env = gym.make("AMRTrack-v0", obs_mode="image")
    model = PPO("CnnPolicy", env, n_steps=16, batch_size=16, device="cpu")
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)


def test_same_seed_same_rollout_and_pickle_round_trip():
    def make():
        return gym.make("AMRTrack-v0", track="oval", start_offset_px=40.0, measurement_noise_px=2.0)

    a, b = make(), make()
    obs_a, _ = a.reset(seed=7)
    obs_b, _ = b.reset(seed=7)
    a.action_space.seed(3)
    actions = [a.action_space.sample() * 0.05 for _ in range(60)]
    for k, act in enumerate(actions):
        if k == 30:
            obs_a, _ = a.reset()
            obs_b, _ = b.reset()
        assert_array_equal(obs_a, obs_b)
        obs_a, *_ = a.step(act)
        obs_b, *_ = b.step(act)
    c = pickle.loads(pickle.dumps(a))
    for act in actions[:10]:
        assert_array_equal(a.step(act)[0], c.step(act)[0])


def _lap(controller, seed=0, **kwargs):
    env = gym.make("AMRTrack-v0", track="competition", **kwargs)
    return run_episode(controller, env, seed=seed).row


def _loop_entries():
    """Lap fractions where the reference line's curvature changes, from the track."""
    from amr_gym.world.tracks import make_track

    track = make_track("competition")
    ref = track.reference
    jumps = np.flatnonzero(np.abs(np.diff(ref.curvature)) > 0.1) + 1
    return np.sort(((ref.s[jumps] - track.start_s) / ref.length) % 1.0), ref.curvature[jumps]


@pytest.mark.parametrize("method", ["fast", "threshold"])
def test_p_loses_the_line_on_the_tight_loop_and_lead_completes(method):
    """Sec. V: P "was unable to complete a turn", the lead compensator completes it; on the
    default plant, with the idealised segmentation and with the paper's whole-image
    threshold."""
    p = _lap(PController(), centroid_method=method)
    lead = _lap(LeadCompensator(), centroid_method=method)
    assert p["end"] == "line_lost" and not p["completed"]
    # P is lost on entering the tight loop (the line's radius 1.75 m), within a few metres.
    fractions, kappas = _loop_entries()
    tight = fractions[np.argmax(np.abs(kappas))]
    assert tight < p["completion"] < tight + 0.1
    assert lead["end"] == "lap" and lead["completed"]
    assert lead["max_error_px"] < 0.85 * paper.IMAGE_WIDTH_PX / 2


@pytest.mark.slow
def test_p_loses_and_lead_completes_under_the_test_protocol_conditions():
    """The same with the protocol's camera noise and start offsets, on five seeds."""
    from amr_gym.bench import protocol

    kwargs = dict(protocol.CONDITIONS)
    for seed in protocol.EVAL_SEEDS:
        assert _lap(PController(), seed, **kwargs)["end"] == "line_lost"
        lead = _lap(LeadCompensator(), seed, **kwargs)
        assert lead["completed"] and lead["max_error_px"] < 0.85 * paper.IMAGE_WIDTH_PX / 2


def test_raster_path_drives_like_the_fast_path():
    fast = gym.make("AMRTrack-v0", track="oval", max_episode_steps=200)
    raster = gym.make("AMRTrack-v0", track="oval", max_episode_steps=200, centroid_method="raster")
    a = run_episode(LeadCompensator(), fast, seed=0)
    b = run_episode(LeadCompensator(), raster, seed=0)
    assert np.max(np.abs(a.centroid_px - b.centroid_px)) < 1.5


def test_render_shows_track_robot_and_camera_inset():
    env = gym.make("AMRTrack-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    renderer = env.unwrapped._renderer
    assert frame.shape[0] > renderer.height  # the panel below the map
    cam = env.unwrapped.sim.image()
    h = (renderer.width // 3) * cam.shape[0] // cam.shape[1]
    panel = frame[renderer.height + 8 : renderer.height + 8 + h, 8 : 8 + renderer.width // 3]
    assert panel.std() > 20  # the camera image, with its line, is there
    for _ in range(30):
        env.step(np.zeros(1, np.float32))
    assert env.render().shape == frame.shape


def test_record_video_writes_a_file(tmp_path):
    pytest.importorskip("moviepy")
    from amr_gym.cli.record_video import record

    path, info = record("lead", "oval", out=tmp_path / "videos", max_steps=30)
    assert path.exists() and path.stat().st_size > 1000


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"obs_mode": "rgb"}, "unknown obs_mode 'rgb'"),
        (
            {"obs_mode": "image", "plant": "identified"},
            "obs_mode='image' needs a plant with a camera",
        ),
        ({"centroid_method": "magic"}, "unknown centroid_method 'magic'"),
        ({"physics_substeps": 0}, "physics_substeps must be an integer >= 1"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AMRTrackEnv(**kwargs)


def test_substeps_change_little():
    def centroids(n):
        env = gym.make("AMRTrack-v0", track="oval", physics_substeps=n, max_episode_steps=300)
        return run_episode(LeadCompensator(), env, seed=0).centroid_px

    assert_allclose(centroids(5), centroids(20), atol=0.05)


_ROLLOUT = """
import hashlib, sys
import gymnasium as gym
import numpy as np
import amr_gym
from amr_gym.baselines import LeadCompensator
env = gym.make("AMRTrack-v0", track=sys.argv[1], measurement_noise_px=2.0,
               start_offset_px=20.0)
ctrl = LeadCompensator()
digest = hashlib.sha256()
for seed in (3, 4):
    obs, _ = env.reset(seed=seed)
    ctrl.reset()
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs))
        digest.update(obs.tobytes() + np.float64(reward).tobytes())
        if terminated or truncated:
            break
print(digest.hexdigest())
"""


@pytest.mark.parametrize("track", ["competition", "generated-3"])
def test_same_seed_same_trajectory_in_any_process(track):
    """Two fresh interpreters (different hash seeds) give bit-identical rollouts."""
    import os
    import subprocess
    import sys

    digests = set()
    for hash_seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        out = subprocess.run(
            [sys.executable, "-c", _ROLLOUT, track],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        digests.add(out.stdout.strip())
    assert len(digests) == 1 and len(next(iter(digests))) == 64
