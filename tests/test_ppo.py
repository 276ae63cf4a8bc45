"""PPO: the shared pre-processing, the training pipeline on a tiny budget, the shipped
model."""

import csv
import json
import warnings

import gymnasium as gym
import numpy as np
import pytest

import amr_gym  # noqa: F401
from amr_gym import paper
from amr_gym.baselines.ppo import SHIPPED_MODEL, FeatureConfig, PolicyFeatures, PPOPolicy
from amr_gym.bench.evaluation import evaluate
from amr_gym.bench.protocol import CONDITIONS, TRAIN_TRACKS, tiny_protocol

pytest.importorskip("stable_baselines3")

from amr_gym.train import ppo as train_ppo  # noqa: E402
from amr_gym.train.wrappers import PolicyObservation, TrackSamplingEnv, make_training_env  # noqa: E402


def test_features_fill_history_and_scale():
    f = PolicyFeatures(FeatureConfig(history=3, action_limit_v=0.5, integral_decay=0.5))
    x0 = f.observe(np.array([200.0], dtype=np.float32))
    assert x0.dtype == np.float32 and x0.shape == (7,)
    np.testing.assert_allclose(x0[:3], [0.25, 0.25, 0.25])  # (200 - 160) / 160, repeated
    np.testing.assert_allclose(x0[3:6], 0.0)
    np.testing.assert_allclose(x0[6], 0.125)  # 0.5 * 0 + 0.5 * 0.25
    assert f.record(np.array([2.0])) == pytest.approx(0.5)  # clipped to 1, times 0.5 V
    x1 = f.observe(np.array([160.0]))
    np.testing.assert_allclose(x1[:3], [0.0, 0.25, 0.25])
    np.testing.assert_allclose(x1[3:6], [1.0, 0.0, 0.0])
    f.reset()
    np.testing.assert_allclose(f.observe(np.array([160.0])), 0.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"history": 0}, "history"),
        ({"action_limit_v": 4.0}, "action_limit_v"),
        ({"integral_decay": 1.0}, "integral_decay"),
    ],
)
def test_bad_feature_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FeatureConfig(**kwargs)


def test_track_sampling_is_seeded():
    def rollout(seed):
        env = make_training_env(TRAIN_TRACKS[:5], dict(CONDITIONS), FeatureConfig(), 50)
        obs, _ = env.reset(seed=seed)
        name = env.unwrapped.current.track.name
        out = [obs]
        for _ in range(30):
            obs, _, terminated, truncated, _ = env.step(np.array([0.1], dtype=np.float32))
            out.append(obs)
            if terminated or truncated:  # stepping on would need a reset
                break
        return name, np.array(out)

    (n1, a), (n2, b) = rollout(3), rollout(3)
    assert n1 == n2 and np.array_equal(a, b)
    drawn = set()
    env = TrackSamplingEnv(TRAIN_TRACKS[:5], {})
    for seed in range(60):
        env.reset(seed=seed)
        drawn.add(env.current.track.name)
    assert drawn == set(TRAIN_TRACKS[:5])


def test_training_env_passes_the_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make_training_env(TRAIN_TRACKS[:2], dict(CONDITIONS), FeatureConfig(), 100)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # The env's box is dV in volts by design (the wrapper normalises it to [-1, 1]).
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space")
        check_env(TrackSamplingEnv(TRAIN_TRACKS[:2], dict(CONDITIONS)), skip_render_check=True)
        warnings.resetwarnings()
        warnings.simplefilter("error")
        # The wrapper is the policy's view by design: the "wrapped env" notice only.
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)


def test_shaping_terms():
    env = PolicyObservation(
        gym.make("AMRTrack-v0", track="straight").unwrapped,
        FeatureConfig(action_limit_v=1.0),
        error_weight=1.0,
        effort_weight=0.5,
        smoothness_weight=0.5,
    )
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    expected = -abs(info["tracking_error_px"]) / 160.0 - 0.5 * 0.25 - 0.5 * 0.25
    assert info["shaping"] == pytest.approx(expected)
    assert reward == pytest.approx(sum(info["reward_terms"].values()) + expected)
    assert info["dv"] == pytest.approx(0.5)


def test_default_shaping_keeps_surviving_a_tight_curve_worth_more_than_giving_up():
    """A step 100 px off at 0.3 V (a tight curve, held) must earn more than the 0 of an
    ended episode, or PPO learns to lose the line there (train/wrappers.py)."""
    config = train_ppo.load_config()
    w, limit = config["shaping"], config["features"]["action_limit_v"]
    error_px, dv = 100.0, 0.3
    env_reward = 1.0 - (error_px / 160.0) ** 2 - 0.1 * (dv / paper.DV_MAX) ** 2
    shaping = -w["error_weight"] * error_px / 160.0 - w["effort_weight"] * (dv / limit) ** 2
    assert env_reward + shaping > 0.0


def _tiny_config():
    config = train_ppo.load_config()
    config.update(total_timesteps=256, n_envs=2, eval_every=128, checkpoint_every=128)
    config["ppo"].update(n_steps=64, batch_size=64, n_epochs=1)
    config["env"].update(train_tracks=3, max_episode_steps=100)
    config["eval"].update(tracks=1, seeds=[0])
    return config


def test_tiny_training_saves_loads_evaluates_and_resumes(tmp_path):
    config = _tiny_config()
    summary = train_ppo.train(config, tmp_path, progress_bar=False)
    assert summary["timesteps"] == 256 and summary["wall_clock_s"] > 0
    for name in (
        "model.zip",
        "best_model.zip",
        "config.json",
        "eval.csv",
        "monitor.csv",
        "curve.png",
        "summary.json",
    ):
        assert (tmp_path / name).is_file(), name
    assert train_ppo.latest_checkpoint(tmp_path)[1] == 256
    assert (
        json.loads((tmp_path / "config.json").read_text())["env"]["plant"] == tiny_protocol().plant
    )

    policy = PPOPolicy(tmp_path / "model.zip")
    assert policy.features.config == FeatureConfig.from_dict(config["features"])
    rows = evaluate(policy, tracks=["straight"], seeds=[0], env_kwargs={"laps": 1}, name="tiny-ppo")
    assert rows[0]["policy"] == "tiny-ppo" and rows[0]["steps"] > 0
    assert np.isfinite(rows[0]["rms_error_px"])

    config["total_timesteps"] = 384
    resumed = train_ppo.train(config, tmp_path, resume=True, progress_bar=False)
    assert resumed["resumed"] and resumed["timesteps"] == 384
    assert (tmp_path / "resume_256.monitor.csv").is_file()
    assert (tmp_path / "monitor.csv").is_file()  # the first segment is kept
    with (tmp_path / "eval.csv").open() as fh:
        steps = [int(r["timesteps"]) for r in csv.DictReader(fh)]
    assert steps == sorted(steps) and steps[-1] == 384


def test_policy_matches_the_training_wrapper(tmp_path):
    # Train and deploy share one pre-processing: the same model acts the same through
    # the training wrapper and through PPOPolicy on the raw env.
    config = _tiny_config()
    config.update(total_timesteps=128, eval_every=10**6, checkpoint_every=10**6)
    train_ppo.train(config, tmp_path, progress_bar=False)
    policy = PPOPolicy(tmp_path / "model.zip")
    features = policy.features.config
    wrapped = PolicyObservation(gym.make("AMRTrack-v0", track="oval", **CONDITIONS), features)
    raw = gym.make("AMRTrack-v0", track="oval", **CONDITIONS)
    feats, _ = wrapped.reset(seed=5)
    obs, _ = raw.reset(seed=5)
    policy.reset()
    for _ in range(200):
        a, _ = policy.model.predict(feats, deterministic=True)
        dv = policy.act(obs)
        feats, _, t1, _, i1 = wrapped.step(a)
        obs, _, t2, _, i2 = raw.step(dv)
        assert i1["dv"] == pytest.approx(i2["dv"], abs=1e-6)
        assert t1 == t2
        if t1:
            break


def test_overrides_are_checked():
    config = train_ppo.load_config()
    train_ppo.apply_override(config, "ppo.learning_rate=1e-4")
    assert config["ppo"]["learning_rate"] == pytest.approx(1e-4)
    with pytest.raises(KeyError, match="no key 'lerning_rate'"):
        train_ppo.apply_override(config, "ppo.lerning_rate=1e-4")
    with pytest.raises(ValueError, match="key=value"):
        train_ppo.apply_override(config, "ppo.learning_rate")


@pytest.mark.skipif(not SHIPPED_MODEL.exists(), reason="no shipped model")
def test_shipped_model_completes_the_competition_track():
    policy = PPOPolicy(SHIPPED_MODEL)
    row = evaluate(
        policy,
        tracks=["competition"],
        seeds=[0],
        env_kwargs={"plant": tiny_protocol().plant, **CONDITIONS},
    )[0]
    assert row["completed"] == 1.0
    assert row["rms_error_px"] < 0.5 * paper.IMAGE_WIDTH_PX


def test_same_seed_same_training(tmp_path):
    config = _tiny_config()
    config.update(total_timesteps=128, eval_every=10**6, checkpoint_every=10**6)
    params = []
    for run in ("a", "b"):
        train_ppo.train(config, tmp_path / run, progress_bar=False)
        policy = PPOPolicy(tmp_path / run / "model.zip")
        assert policy.training["plant"] == tiny_protocol().plant
        assert policy.training["seed"] == config["seed"]
        params.append([p.detach().numpy().copy() for p in policy.model.policy.parameters()])
    for a, b in zip(params[0], params[1], strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_default_config_learns_to_beat_lead(tmp_path, request):
    # The real learning check (about a minute): the default config, 300k of its 1M steps
    # (every seed tried had 100 % validation laps by then).
    if "slow" not in (request.config.getoption("markexpr") or ""):
        pytest.skip("a few minutes of training: run with -m slow")
    from amr_gym.baselines import LeadCompensator
    from amr_gym.bench.protocol import VALIDATION_TRACKS

    config = train_ppo.load_config()
    config["total_timesteps"] = 300_000
    train_ppo.train(config, tmp_path, progress_bar=False)
    policy = PPOPolicy(tmp_path / "best_model.zip")
    kwargs = {"plant": tiny_protocol().plant, **CONDITIONS}
    ppo = evaluate(policy, tracks=VALIDATION_TRACKS, seeds=[0], env_kwargs=kwargs)
    lead = evaluate(LeadCompensator(), tracks=VALIDATION_TRACKS, seeds=[0], env_kwargs=kwargs)
    assert all(r["completed"] == 1.0 for r in ppo)
    assert np.mean([r["rms_error_px"] for r in ppo]) < np.mean([r["rms_error_px"] for r in lead])
    assert np.mean([r["rms_dv"] for r in ppo]) < 2.0 * np.mean([r["rms_dv"] for r in lead])


def test_ship_copies_atomically_refuses_a_torn_model_and_replaces_a_symlink(tmp_path):
    from amr_gym.baselines.ppo import SHIPPED_MODEL
    from amr_gym.train import seeds

    run = tmp_path / "runs" / "seed3"
    run.mkdir(parents=True)
    (run / "best_model.zip").write_bytes(SHIPPED_MODEL.read_bytes())
    for name in ("config.json", "curve.png", "summary.json", "eval.csv"):
        (run / name).write_text(name)
    outside = tmp_path / "outside.zip"
    outside.write_text("precious")
    dest, model = tmp_path / "results", tmp_path / "weights" / "ppo.zip"
    dest.mkdir()
    model.parent.mkdir()
    model.symlink_to(outside)
    seeds.ship(3, tmp_path / "runs", dest, model_dest=model)
    assert model.read_bytes() == SHIPPED_MODEL.read_bytes() and not model.is_symlink()
    assert outside.read_text() == "precious" and (dest / "eval.csv").read_text() == "eval.csv"
    (run / "best_model.zip").write_bytes(SHIPPED_MODEL.read_bytes()[:5000])
    with pytest.raises(SystemExit, match="not shipping .*best_model.zip"):
        seeds.ship(3, tmp_path / "runs", dest, model_dest=model)
    assert model.read_bytes() == SHIPPED_MODEL.read_bytes()


def test_resume_skips_a_torn_checkpoint_and_never_rolls_back_a_finished_run(tmp_path, capsys):
    """Issue 10, items 3 and 4."""
    config = _tiny_config()
    train_ppo.train(config, tmp_path, progress_bar=False)
    files = ("model.zip", "eval.csv", "summary.json", "best_model.zip")
    before = {name: (tmp_path / name).read_bytes() for name in files}
    again = train_ppo.train(config, tmp_path, resume=True, progress_bar=False)
    assert "is finished (256 of 256 steps): nothing to resume" in capsys.readouterr().out
    assert {name: (tmp_path / name).read_bytes() for name in files} == before
    assert again["final_validation"] and again["timesteps"] == 256
    # a kill -9 during an in-place save left the newest checkpoint torn (69 of 167 KB)
    newest = tmp_path / "checkpoints" / "ckpt_256_steps.zip"
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size * 4 // 10])
    assert train_ppo.latest_checkpoint(tmp_path)[1] == 128
    config["total_timesteps"] = 384
    resumed = train_ppo.train(config, tmp_path, resume=True, progress_bar=False)
    out = capsys.readouterr().out
    assert "skipping checkpoint ckpt_256_steps.zip" in out and "resuming from ckpt_128" in out
    assert resumed["timesteps"] == 384 and resumed["resumed"]


def test_model_saves_leave_no_temporary_files(tmp_path):
    config = _tiny_config()
    config.update(total_timesteps=128, eval_every=10**6, checkpoint_every=64)
    train_ppo.train(config, tmp_path, progress_bar=False)
    hidden = [p.name for p in tmp_path.rglob(".*") if p.is_file()]
    assert hidden == []
    assert train_ppo.checkpoint_problem(tmp_path / "model.zip") is None
