"""Tiny end-to-end trainings of the learned entries' configs (issue 14, item 5)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from amr_gym.baselines.learned import CNNPolicy, RecurrentPolicy  # noqa: E402
from amr_gym.baselines.loader import load_entry  # noqa: E402
from amr_gym.baselines.ppo import PPOPolicy  # noqa: E402
from amr_gym.baselines.sb3_zip import load_safe  # noqa: E402
from amr_gym.bench import protocol  # noqa: E402
from amr_gym.train import learned, ppo  # noqa: E402

CONFIGS = ("ppo_dr", "ppo_cnn", "rppo")
TINY = [
    "n_envs=2",
    "env.train_tracks=2",
    "env.max_episode_steps=64",
    "ppo.n_steps=64",
    "ppo.batch_size=64",
    "ppo.n_epochs=1",
    "eval_every=128",
    "eval.tracks=1",
]


def _config(name: str):
    config = ppo.load_config(learned.CONFIGS / f"{name}.json", TINY)
    config["total_timesteps"] = 128
    return config


@pytest.mark.parametrize("name", CONFIGS)
def test_the_configs_train_on_training_tracks_under_randomized_conditions(name):
    config = ppo.load_config(learned.CONFIGS / f"{name}.json")
    assert config["env"]["conditions"]["conditions"] == "randomized"
    assert config["vec_env"] == "dummy" and config["torch_threads"] == 1
    tracks = set(ppo.train_tracks(config))
    validation = set(protocol.VALIDATION_TRACKS[: config["eval"]["tracks"]])
    assert tracks <= set(protocol.TRAIN_TRACKS)
    assert not (tracks | validation) & set(protocol.TEST_TRACKS)
    assert not tracks & validation


@pytest.mark.parametrize("name", [*CONFIGS, "ppo"])
def test_no_learned_entry_saw_a_track_protocol_v2_tests_on(name):
    """Every learned entry of protocol v2 (the shipped PPO's config included) trained and
    selected on tracks that no v2 tier scores."""
    from amr_gym.bench import protocol_v2

    path = ppo.DEFAULT_CONFIG if name == "ppo" else learned.CONFIGS / f"{name}.json"
    config = ppo.load_config(path)
    seen = set(ppo.train_tracks(config)) | set(
        protocol.VALIDATION_TRACKS[: config["eval"]["tracks"]]
    )
    tested = set(protocol_v2.tested_tracks())
    assert len(seen) > 100 and len(tested) > 50
    assert not seen & tested


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "kind", "cls"),
    [("ppo_dr", "mlp", PPOPolicy), ("ppo_cnn", "cnn", CNNPolicy), ("rppo", "recurrent", None)],
)
def test_a_tiny_training_runs_end_to_end_and_ships(tmp_path, name, kind, cls):
    config = _config(name)
    run = tmp_path / name
    if name == "ppo_dr":
        summary = ppo.train(config, run, progress_bar=False)
    else:
        assert learned.main(["--config", str(learned.CONFIGS / f"{name}.json"), "--out", str(run),
                         "--no-progress", "--total-timesteps", "128",
                         *[f"--set={item}" for item in TINY]]) == 0  # fmt: skip
        summary = json.loads((run / "summary.json").read_text())
        assert summary["learner"] == config["learner"]
        assert len(summary["load_average_start"]) == 3
    assert summary["timesteps"] == 128 and summary["wall_clock_s"] > 0
    assert (run / "curve.png").stat().st_size > 0
    rows = (run / "eval.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,wall_s,completed,rms_error_px")
    shipped = learned.ship(run / "best_model.zip", tmp_path / "shipped.zip")
    with zipfile.ZipFile(shipped) as archive:
        assert "policy.optimizer.pth" not in archive.namelist()
    model = load_safe(shipped)
    assert model.kind == kind
    assert model.amr_training["seed"] == 0 and model.amr_training["plant"] == "kinematic"
    entry = load_entry(f"tiny={shipped}")
    assert isinstance(entry.controller, cls or RecurrentPolicy)
    entry.controller.reset()
    obs = (
        np.zeros((60, 80, 1), dtype=np.uint8)
        if kind == "cnn"
        else np.array([160.0], dtype=np.float32)
    )
    action = entry.controller.act(obs)
    assert action.shape == (1,) and action.dtype == np.float32


def test_learner_and_obs_mode_are_checked():
    config = _config("ppo_cnn")
    config["learner"] = "dqn"
    with pytest.raises(ValueError, match="learner must be one of cnn, recurrent, got 'dqn'"):
        learned.train(config, "unused")
    config = _config("ppo_cnn")
    config["env"]["conditions"]["obs_mode"] = "centroid"
    with pytest.raises(ValueError, match="learner 'cnn' needs env.conditions.obs_mode='image'"):
        learned.make_vec_env(config, 0, None)
