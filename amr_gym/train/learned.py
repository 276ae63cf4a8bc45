"""Train the pixel PPO (``learner: "cnn"``) and the recurrent PPO (``learner:
"recurrent"``, sb3-contrib) of :mod:`amr_gym.baselines.learned`.

Usage::

    python -m amr_gym.train.learned --config amr_gym/train/configs/ppo_cnn.json --out runs/cnn
    python -m amr_gym.train.learned --config amr_gym/train/configs/rppo.json --out runs/rppo

The domain-randomised MLP PPO (``configs/ppo_dr.json``) needs nothing of this module: it
is :mod:`amr_gym.train.ppo` with the env's ``conditions="randomized"``.

The config is :mod:`amr_gym.train.ppo`'s (``key.sub=value`` overrides, the env's
``conditions`` section passed as env keyword arguments, e.g. ``obs_mode="image"``) plus
``learner``; its ``features`` section is an
:class:`~amr_gym.baselines.learned.ImageFeatureConfig` for ``"cnn"`` and a
:class:`~amr_gym.baselines.ppo.FeatureConfig` for ``"recurrent"``; its ``policy`` section
holds ``net_arch``, ``log_std_init`` and ``features_dim`` and ``share_features_extractor``
(cnn; false: the value loss, on returns of a few hundred, does not shape the actor's conv
features) or ``lstm_hidden_size`` (recurrent). The training envs are SB3's DummyVecEnv of
Python envs (the native vector env batches neither images nor conditions).

A run directory holds ``config.json``, ``monitor.csv``, ``eval.csv`` (validation every
``eval_every`` steps on the first ``eval.tracks`` validation tracks, under the training
conditions), ``best_model.zip`` (best validation: laps completed, then RMS error),
``model.zip`` (final), ``curve.png`` and ``summary.json`` (env-steps, wall-clock, the
machine's load average). ``max_wall_s`` (null: none) ends the training after that many
seconds, at the end of a step; the summary then has fewer ``timesteps`` than
``total_timesteps`` (the learning-rate schedule still runs over ``total_timesteps``).
Files are written all or nothing. No resume: the budgets are minutes.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from amr_gym.baselines.learned import (
    IMAGE_FEATURES_ATTRIBUTE,
    CNNPolicy,
    ImageFeatureConfig,
    ImageFeatures,
    RecurrentPolicy,
)
from amr_gym.baselines.ppo import FEATURES_ATTRIBUTE, FeatureConfig
from amr_gym.bench import protocol
from amr_gym.train import ppo
from amr_gym.train.wrappers import PolicyObservation, TrackSamplingEnv, make_training_env
from amr_gym.utils import atomic

CONFIGS = Path(__file__).resolve().parent / "configs"
#: The learners of this module.
LEARNERS = ("cnn", "recurrent")


class ImageObservation(PolicyObservation):
    """:class:`~amr_gym.train.wrappers.PolicyObservation` with the camera-image stack of
    :class:`~amr_gym.baselines.learned.ImageFeatures` as observation (same action scale and
    shaping). The env must have ``obs_mode="image"``.
    """

    def __init__(self, env: gym.Env, features: ImageFeatureConfig, **shaping: float) -> None:
        super().__init__(env, None, **shaping)
        self.features = ImageFeatures(features)  # type: ignore[assignment]
        self.observation_space = spaces.Box(0, 255, shape=features.shape, dtype=np.uint8)


def learner(config: dict[str, Any]) -> str:
    """The config's learner, checked."""
    kind = config.get("learner")
    if kind not in LEARNERS:
        raise ValueError(f"learner must be one of {', '.join(LEARNERS)}, got {kind!r}")
    return kind


def features_of(config: dict[str, Any]) -> ImageFeatureConfig | FeatureConfig:
    """The pre-processing of the config's learner."""
    if learner(config) == "cnn":
        return ImageFeatureConfig.from_dict(config["features"])
    return FeatureConfig.from_dict(config["features"])


def make_vec_env(config: dict[str, Any], seed: int, run_dir: Path | None):
    """``n_envs`` training envs (DummyVecEnv) with a VecMonitor writing ``monitor.csv``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    tracks, kwargs = ppo.train_tracks(config), ppo.env_kwargs(config)
    steps = int(config["env"]["max_episode_steps"])
    shaping = {k: float(v) for k, v in config["shaping"].items()}
    features = features_of(config)
    if learner(config) == "cnn":
        if kwargs.get("obs_mode") != "image":
            raise ValueError("learner 'cnn' needs env.conditions.obs_mode='image'")

        def factory():
            env = gym.wrappers.TimeLimit(TrackSamplingEnv(tracks, kwargs), steps)
            return ImageObservation(env, features, **shaping)

    else:

        def factory():
            return make_training_env(tracks, kwargs, features, steps, shaping)

    venv = DummyVecEnv([factory] * int(config["n_envs"]))
    venv.seed(seed)
    monitor = None if run_dir is None else str(run_dir / "monitor.csv")
    return VecMonitor(venv, filename=monitor)


def make_model(config: dict[str, Any], venv, seed: int):
    """A fresh PPO (``CnnPolicy`` with :class:`~amr_gym.baselines.learned_cnn.SmallCNN`) or
    RecurrentPPO (``MlpLstmPolicy``) from the config's ``ppo`` and ``policy`` sections.
    """
    policy = config["policy"]
    arch = list(policy["net_arch"])
    kwargs: dict[str, Any] = {
        "net_arch": dict(pi=arch, vf=list(arch)),
        "log_std_init": float(policy["log_std_init"]),
    }
    hyper = dict(config["ppo"])
    if hyper.pop("lr_schedule", "constant") == "linear":
        hyper["learning_rate"] = ppo._linear(float(hyper["learning_rate"]))
    common = dict(seed=seed, device="cpu", verbose=0, **hyper)
    if learner(config) == "cnn":
        from stable_baselines3 import PPO

        from amr_gym.baselines.learned_cnn import SmallCNN

        kwargs["features_extractor_class"] = SmallCNN
        kwargs["features_extractor_kwargs"] = {"features_dim": int(policy["features_dim"])}
        kwargs["share_features_extractor"] = bool(policy["share_features_extractor"])
        return PPO("CnnPolicy", venv, policy_kwargs=kwargs, **common)
    from sb3_contrib import RecurrentPPO

    kwargs["lstm_hidden_size"] = int(policy["lstm_hidden_size"])
    return RecurrentPPO("MlpLstmPolicy", venv, policy_kwargs=kwargs, **common)


def controller(config: dict[str, Any], model, name: str = "policy"):
    """The model behind the controller protocol (the shipped entry's class)."""
    features = features_of(config)
    if isinstance(features, ImageFeatureConfig):
        setattr(model, IMAGE_FEATURES_ATTRIBUTE, features.to_dict())
        return CNNPolicy(model, name=name)
    setattr(model, FEATURES_ATTRIBUTE, features.to_dict())
    return RecurrentPolicy(model, name=name)


def training_record(config: dict[str, Any]) -> dict[str, Any]:
    """What a saved model records about its training (plain JSON)."""
    return {
        **ppo.training_record(config),
        "learner": learner(config),
        "train_tracks": f"protocol.TRAIN_TRACKS[:{int(config['env']['train_tracks'])}]",
        "env_kwargs": {k: v for k, v in ppo.env_kwargs(config).items() if k != "plant"},
    }


def save(config: dict[str, Any], model, path: Path) -> Path:
    """Save ``model`` with its features and training record, all or nothing."""
    controller(config, model)  # sets the feature attribute
    model.amr_training = training_record(config)
    with atomic.atomic_path(path) as tmp:
        model.save(str(tmp), exclude=["tensorboard_log", "_last_obs", "_last_lstm_states"])
    return path


def ship(source: str | Path, target: str | Path) -> Path:
    """Copy a model zip without its optimiser state (``policy.optimizer.pth``, half or
    more of the file; nothing needed to act), all or nothing; the copy must load without
    unpickling (:func:`amr_gym.baselines.sb3_zip.load_safe`) or it is not written.
    """
    import zipfile

    from amr_gym.baselines.sb3_zip import load_safe

    load_safe(source)
    with zipfile.ZipFile(source) as src, atomic.atomic_path(target) as tmp:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename != "policy.optimizer.pth":
                    dst.writestr(item.filename, src.read(item.filename))
    return Path(target)


def ship_run(run_dir: str | Path, results: str | Path, weights: str | Path) -> dict[str, Any]:
    """Ship a run: its ``best_model.zip`` to ``weights`` (:func:`ship`), and its
    ``config.json``, ``eval.csv``, ``curve.png`` and ``summary.json`` to ``results``. A run
    stopped before its end (no ``summary.json``) gets one from ``eval.csv``, marked
    ``"stopped_early"``. The summary records which validation row was selected.
    """
    import csv

    run_dir, results = Path(run_dir), Path(results)
    with (run_dir / "eval.csv").open(encoding="utf-8") as fh:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    if not rows:
        raise ValueError(f"{run_dir}: no validation rows in eval.csv")
    path = run_dir / "summary.json"
    if path.exists():
        summary = json.loads(path.read_text(encoding="utf-8"))
    else:
        config = json.loads((run_dir / "config.json").read_text(encoding="utf-8"))
        summary = {
            "stopped_early": True,
            "seed": int(config["seed"]),
            "timesteps": int(rows[-1]["timesteps"]),
            "total_timesteps": int(config["total_timesteps"]),
            "wall_clock_s": rows[-1]["wall_s"],
            "note": "stopped by hand for CPU time; timesteps and wall-clock at the last validation",
        }
    best = max(rows, key=lambda r: (r["completed"], -r["rms_error_px"]))
    summary["selected"] = best
    ppo.plot_curve(run_dir)
    ship(run_dir / "best_model.zip", weights)
    for name in ("config.json", "eval.csv", "curve.png"):
        atomic.copy_file(run_dir / name, results / name)
    atomic.write_text(results / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def validation_scores(config: dict[str, Any], model) -> dict[str, float]:
    """Mean completion, RMS error and RMS dV on the first ``eval.tracks`` validation tracks
    (``eval.seeds``) under the training conditions.
    """
    from amr_gym.bench.evaluation import evaluate

    rows = evaluate(
        controller(config, model),
        tracks=list(protocol.VALIDATION_TRACKS[: int(config["eval"]["tracks"])]),
        seeds=list(config["eval"]["seeds"]),
        env_kwargs=ppo.env_kwargs(config),
        name=learner(config),
    )
    return {
        "completed": float(np.mean([r["completed"] for r in rows])),
        "rms_error_px": float(np.mean([r["rms_error_px"] for r in rows])),
        "rms_dv": float(np.mean([r["rms_dv"] for r in rows])),
        "return": float(np.mean([r["return"] for r in rows])),
    }


def _callback(config: dict[str, Any], run_dir: Path):
    from stable_baselines3.common.callbacks import BaseCallback

    every = int(config["eval_every"])
    max_wall = config.get("max_wall_s")

    class Validate(BaseCallback):
        """Validation every ``eval_every`` steps; keeps the best model."""

        def __init__(self) -> None:
            super().__init__()
            self.next_eval = every
            self.best: tuple[float, float] | None = None
            self.t0 = time.time()

        def _on_step(self) -> bool:
            if self.model.num_timesteps >= self.next_eval:
                self.next_eval += every
                self.evaluate()
            return max_wall is None or time.time() - self.t0 < float(max_wall)

        def evaluate(self) -> dict[str, float]:
            t = self.model.num_timesteps
            row = validation_scores(config, self.model)
            ppo.append_csv(
                run_dir / "eval.csv", {"timesteps": t, "wall_s": time.time() - self.t0, **row}
            )
            print(f"{t} steps, {time.time() - self.t0:.0f} s: validation {row}", flush=True)
            score = (row["completed"], -row["rms_error_px"])
            if self.best is None or score > self.best:
                self.best = score
                save(config, self.model, run_dir / "best_model.zip")
            return row

    return Validate()


def train(
    config: dict[str, Any], run_dir: str | Path, *, progress_bar: bool = True
) -> dict[str, Any]:
    """Train one seed of the config's learner; returns the summary (``summary.json``)."""
    import torch

    torch.set_num_threads(int(config.get("torch_threads", 1)))
    config = copy.deepcopy(config)
    learner(config)
    config["env"]["plant"] = ppo.env_kwargs(config)["plant"]
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("eval.csv", "best_model.zip", "model.zip", "summary.json"):
        (run_dir / stale).unlink(missing_ok=True)
    atomic.write_text(run_dir / "config.json", json.dumps(config, indent=2) + "\n")
    seed = int(config["seed"])
    venv = make_vec_env(config, seed, run_dir)
    model = make_model(config, venv, seed)
    callback = _callback(config, run_dir)
    load_start = os.getloadavg()
    start = time.time()
    model.learn(int(config["total_timesteps"]), callback=callback, progress_bar=progress_bar)
    wall = time.time() - start
    save(config, model, run_dir / "model.zip")
    final = callback.evaluate()
    summary = {
        "learner": config["learner"],
        "seed": seed,
        "plant": config["env"]["plant"],
        "timesteps": int(model.num_timesteps),
        "total_timesteps": int(config["total_timesteps"]),
        "wall_clock_s": wall,
        "steps_per_s": model.num_timesteps / wall if wall else math.nan,
        "torch_threads": torch.get_num_threads(),
        "n_envs": int(config["n_envs"]),
        "load_average_start": list(load_start),
        "load_average_end": list(os.getloadavg()),
        "final_validation": final,
    }
    atomic.write_text(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    ppo.plot_curve(run_dir)
    venv.close()
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.learned``."""
    return ppo.training_main(
        argv,
        "amr_gym.train.learned",
        __doc__,
        train,
        config_help="JSON config file (with 'learner')",
    )


if __name__ == "__main__":
    raise SystemExit(main())
