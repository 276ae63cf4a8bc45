"""Train the delay-covering learned entries of issue 22 on ``AMRTrack-v1``: PPO on a
history of centroids and actions (``PPO-hist``), the residual on LQG-delay
(``PPO-residual``) and a recurrent PPO (``RPPO-hist``), under a declared world
distribution.

Usage::

    python -m amr_gym.train.dr --config amr_gym/train/configs/ppo_hist.json --out runs/hist0
    python -m amr_gym.train.dr --config amr_gym/train/configs/ppo_residual.json --out runs/res0
    python -m amr_gym.train.dr --config amr_gym/train/configs/rppo_hist.json --out runs/rh0

What differs from :mod:`amr_gym.train.ppo` (whose model, saving and curve code this
reuses):

- the env is the native vector env of ``AMRTrack-v1`` (ground-truth termination and
  scores), fast centroid, tracks drawn from v2's training split
  (:data:`~amr_gym.bench.protocol_v2.V2_TRAIN_TRACKS`, seeds 0-499 of the five training
  families), never a validation or test track;
- ``env.conditions.conditions`` declares the training distribution in the config: a
  :class:`~amr_gym.plants.conditions.Conditions` as a JSON object, or a list of them
  cycled over the sub-envs (each sub-env draws a world from its own at every reset).
  The fast centroid does not see floor or light disturbances, so the distribution has
  none;
- ``features.residual_limit_v`` present: the residual entry
  (:class:`~amr_gym.baselines.residual.ResidualConfig`), else the history of
  :class:`~amr_gym.baselines.ppo.FeatureConfig`;
- ``learner: "recurrent"``: sb3-contrib's RecurrentPPO (``MlpLstmPolicy``) on the same
  env (``RPPO-hist``, and the ablations of ``results/learned/README.md``);
- selection: every ``eval_every`` steps the deterministic policy drives the validation
  worlds (:data:`VALIDATION_WORLDS` on :func:`validation_tracks`, v3's validation split,
  batched); the checkpoint of lowest mean lap-equivalent error is ``best_model.zip``.

A run directory holds ``config.json``, ``monitor.csv``, ``eval.csv``, ``best_model.zip``,
``model.zip``, ``curve.png`` and ``summary.json``, each written all or nothing.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.baselines.ppo import FEATURES_ATTRIBUTE, FeatureConfig, PPOPolicy
from amr_gym.baselines.residual import RESIDUAL_ATTRIBUTE, ResidualConfig, ResidualPolicy
from amr_gym.bench import protocol_v2
from amr_gym.plants.conditions import PRESETS, Conditions
from amr_gym.train import ppo
from amr_gym.utils import atomic

CONFIGS = Path(__file__).resolve().parent / "configs"
ENV_ID = "AMRTrack-v1"

#: Env keywords of every validation episode (v1's noise and start offset).
VALIDATION_BASE: dict[str, Any] = {"measurement_noise_px": 1.0, "start_offset_px": 10.0}

#: The worlds of model selection: the randomised robots (without the floor and light
#: disturbances the fast centroid does not see) and the issue's shifts of the nominal robot
#: (latency in total frames; the nominal robot has 2).
VALIDATION_WORLDS: dict[str, Conditions] = {
    "randomized": dataclasses.replace(PRESETS["randomized"], disturbances=None),
    "nominal": Conditions(),
    "latency 4": Conditions(extra_latency_frames=(2, 2)),
    "latency 5": Conditions(extra_latency_frames=(3, 3)),
    "lag x3": Conditions(motor_lag_scale=(3.0, 3.0)),
    "speed x1.3": Conditions(speed_scale=(1.3, 1.3)),
    "lag x2 + latency 4": Conditions(motor_lag_scale=(2.0, 2.0), extra_latency_frames=(2, 2)),
}


def validation_tracks(count: int) -> list[str]:
    """``count`` tracks of v3's validation split (v2's, seeds 2000-2009 of the training
    families), spread evenly over the families.
    """
    tracks = protocol_v2.V2_VALIDATION_TRACKS
    if not 1 <= count <= len(tracks):
        raise ValueError(f"eval.tracks must be in [1, {len(tracks)}], got {count}")
    step = len(tracks) / count
    return [tracks[int(i * step)] for i in range(count)]


def conditions_of(value: Any) -> Conditions | list[Conditions] | str:
    """A config's ``conditions``: a preset name, a Conditions as a JSON object (lists are
    ranges), or a list of them.

    Raises:
        ValueError: an unknown field or a bad range (the Conditions' own message).
    """
    if isinstance(value, str):
        return value
    if isinstance(value, list):
        return [conditions_of(v) for v in value]  # type: ignore[misc]
    if not isinstance(value, dict):
        raise ValueError(f"conditions must be a preset name, an object or a list, got {value!r}")
    unknown = set(value) - set(Conditions.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown conditions field(s): {', '.join(sorted(unknown))}")
    fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
    return Conditions(**fields)


def env_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    """The training env's keywords (the conditions resolved)."""
    kwargs = ppo.env_kwargs(config)
    if "conditions" in kwargs:
        kwargs["conditions"] = conditions_of(kwargs["conditions"])
    return kwargs


def train_tracks(config: dict[str, Any]) -> list[str]:
    """The first ``env.train_tracks`` of every training family of v2's split, interleaved."""
    n = int(config["env"]["train_tracks"])
    seeds = protocol_v2.V2_TRAIN_SEEDS
    if not 1 <= n <= len(seeds):
        raise ValueError(f"env.train_tracks must be in [1, {len(seeds)}] per family, got {n}")
    return [f"{f}-{s}" for s in seeds[:n] for f in protocol_v2.V2_TRAIN_FAMILIES]


def features_of(config: dict[str, Any]) -> FeatureConfig | ResidualConfig:
    """The history features, or the residual's when ``residual_limit_v`` is set."""
    data = config["features"]
    if "residual_limit_v" in data:
        return ResidualConfig.from_dict(data)
    return FeatureConfig.from_dict(data)


def make_vec_env(config: dict[str, Any], seed: int, run_dir: Path | None):
    """The native v1 vector env with the config's distribution, in a VecMonitor."""
    from stable_baselines3.common.vec_env import VecMonitor

    from amr_gym.train.vec_env import AMRTrackVecEnv

    features = features_of(config)
    n = int(config["n_envs"])
    batch = features.batch(n) if isinstance(features, ResidualConfig) else None
    venv = AMRTrackVecEnv(
        n,
        train_tracks(config),
        env_kwargs(config),
        features if isinstance(features, FeatureConfig) else None,
        int(config["env"]["max_episode_steps"]),
        {k: float(v) for k, v in config["shaping"].items()},
        num_threads=config.get("env_threads", 1),
        env_id=ENV_ID,
        batch_features=batch,
    )
    venv.seed(seed)
    return VecMonitor(venv, filename=None if run_dir is None else str(run_dir / "monitor.csv"))


def make_model(config: dict[str, Any], venv, seed: int):
    """PPO (:func:`amr_gym.train.ppo.make_model`) or, for ``learner: "recurrent"``,
    RecurrentPPO with ``policy.lstm_hidden_size``.
    """
    if config.get("learner", "mlp") != "recurrent":
        return ppo.make_model(config, venv, seed, None)
    from sb3_contrib import RecurrentPPO

    policy = config["policy"]
    hyper = dict(config["ppo"])
    if hyper.pop("lr_schedule", "constant") == "linear":
        hyper["learning_rate"] = ppo._linear(float(hyper["learning_rate"]))
    kwargs = {
        "net_arch": dict(pi=list(policy["net_arch"]), vf=list(policy["net_arch"])),
        "log_std_init": float(policy["log_std_init"]),
        "lstm_hidden_size": int(policy["lstm_hidden_size"]),
    }
    return RecurrentPPO(
        "MlpLstmPolicy", venv, seed=seed, device="cpu", verbose=0, policy_kwargs=kwargs, **hyper
    )


def controller(config: dict[str, Any], model, name: str = "policy"):
    """The model behind the controller protocol (the entry's class), its features set."""
    features = features_of(config)
    if isinstance(features, ResidualConfig):
        setattr(model, RESIDUAL_ATTRIBUTE, features.to_dict())
        return ResidualPolicy(model, name=name)
    setattr(model, FEATURES_ATTRIBUTE, features.to_dict())
    if config.get("learner", "mlp") == "recurrent":
        from amr_gym.baselines.learned import RecurrentPolicy

        return RecurrentPolicy(model, name=name)
    return PPOPolicy(model, name=name)


def training_record(config: dict[str, Any]) -> dict[str, Any]:
    """What a saved model records about its training (plain JSON)."""
    return {
        "seed": int(config["seed"]),
        "env_id": ENV_ID,
        "learner": config.get("learner", "mlp"),
        "train_tracks": f"V2_TRAIN_TRACKS, seeds 0-{int(config['env']['train_tracks']) - 1}",
        "env_kwargs": config["env"]["conditions"],
        "total_timesteps": int(config["total_timesteps"]),
    }


def save(config: dict[str, Any], model, path: Path) -> Path:
    """Save with the features and the training record, all or nothing."""
    controller(config, model)
    model.amr_training = training_record(config)
    with atomic.atomic_path(path) as tmp:
        model.save(str(tmp), exclude=["tensorboard_log", "_last_obs", "_last_lstm_states"])
    return path


def validation_worlds(config: dict[str, Any]) -> dict[str, Conditions]:
    """The config's ``eval.worlds`` (names of :data:`VALIDATION_WORLDS`; default all)."""
    names = config["eval"].get("worlds", list(VALIDATION_WORLDS))
    unknown = [n for n in names if n not in VALIDATION_WORLDS]
    if unknown or not names:
        raise ValueError(
            f"eval.worlds: unknown or no world(s) {unknown}; known: {', '.join(VALIDATION_WORLDS)}"
        )
    return {n: VALIDATION_WORLDS[n] for n in names}


def validation_rows(
    policy, tracks: list[str], worlds: dict[str, Conditions] | None = None
) -> list[dict]:
    """The policy's episode rows on every track under every validation world (world-major
    order: all tracks of the first world, then of the next), batched in one vector env.
    """
    from amr_gym.bench.batched import run_batched

    worlds = VALIDATION_WORLDS if worlds is None else worlds
    episodes = [(t, 0) for _ in worlds for t in tracks]
    conds = [worlds[w] for w in worlds for _ in tracks]
    kwargs = {**VALIDATION_BASE, "conditions": conds}
    return [
        ep.row
        for ep in run_batched(policy, episodes, name="policy", env_kwargs=kwargs, env_id=ENV_ID)
    ]


def validate(
    policy, tracks: list[str], worlds: dict[str, Conditions] | None = None
) -> dict[str, float]:
    """The policy on every track under every validation world, batched in one vector env:
    mean laps completed, RMS error and lap-equivalent error (all worlds), and the
    lap-equivalent error per world.
    """
    from amr_gym.bench.stats import lap_equivalent_error

    worlds = VALIDATION_WORLDS if worlds is None else worlds
    names = list(worlds)
    rows = validation_rows(policy, tracks, worlds)
    rms = np.array([r["rms_error_px"] for r in rows])
    done = np.array([float(r["completed"]) for r in rows])
    completion = np.array([min(float(r["completion"]), 1.0) for r in rows])
    lap_eq = lap_equivalent_error(rms, completion)
    out = {
        "completed": float(done.mean()),
        "rms_error_px": float(rms.mean()),
        "lap_equivalent_px": float(lap_eq.mean()),
    }
    k = len(tracks)
    for i, name in enumerate(names):
        out[f"lap_eq[{name}]"] = float(lap_eq[i * k : (i + 1) * k].mean())
    return out


def train(config: dict[str, Any], run_dir: str | Path, *, progress_bar: bool = True) -> dict:
    """Train one seed (module doc); returns the summary written to ``summary.json``."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    config = copy.deepcopy(config)
    torch.set_num_threads(int(config.get("torch_threads", 1)))
    seed = int(config["seed"])
    atomic.write_text(run_dir / "config.json", json.dumps(config, indent=2) + "\n")
    for stale in ("eval.csv", "best_model.zip", "summary.json"):
        (run_dir / stale).unlink(missing_ok=True)
    venv = make_vec_env(config, seed, run_dir)
    model = make_model(config, venv, seed)
    tracks = validation_tracks(int(config["eval"]["tracks"]))
    worlds = validation_worlds(config)
    every = int(config["eval_every"])
    t0 = time.time()
    best: dict[str, Any] = {}
    last = [-1]  # the steps of the last validation

    def evaluate(steps: int) -> dict[str, float]:
        last[0] = steps
        row = validate(controller(config, model), tracks, worlds)
        atomic_row = {"timesteps": steps, "wall_s": time.time() - t0, **row}
        ppo.append_csv(run_dir / "eval.csv", atomic_row)
        if not best or row["lap_equivalent_px"] < best["lap_equivalent_px"]:
            best.clear()
            best.update(atomic_row)
            save(config, model, run_dir / "best_model.zip")
        return row

    class Periodic(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = every

        def _on_step(self) -> bool:
            if self.model.num_timesteps >= self.next:
                self.next += every
                evaluate(self.model.num_timesteps)
            return True

    model.learn(int(config["total_timesteps"]), callback=Periodic(), progress_bar=progress_bar)
    wall = time.time() - t0
    if last[0] != model.num_timesteps:
        evaluate(model.num_timesteps)
    save(config, model, run_dir / "model.zip")
    summary = {
        "seed": seed,
        "timesteps": int(model.num_timesteps),
        "wall_clock_s": wall,
        "steps_per_s": model.num_timesteps / wall if wall else math.nan,
        "torch_threads": torch.get_num_threads(),
        "n_envs": int(config["n_envs"]),
        "selected": best,
        "selection": "lowest mean lap-equivalent error on the validation worlds",
    }
    atomic.write_text(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    with warnings.catch_warnings():  # a run too short to finish an episode: no returns
        warnings.filterwarnings("ignore", "genfromtxt: Empty input file", UserWarning)
        ppo.plot_curve(run_dir)
    venv.close()
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.dr``."""
    return ppo.training_main(
        argv, "amr_gym.train.dr", __doc__, train, config_default=str(CONFIGS / "ppo_hist.json")
    )


if __name__ == "__main__":
    raise SystemExit(main())
