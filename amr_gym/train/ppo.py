"""Train PPO (stable-baselines3) on AMRTrack-v0 over the protocol's training tracks.

Usage::

    python -m amr_gym.train.ppo --seed 0 --out runs/ppo-seed0
    python -m amr_gym.train.ppo --set ppo.learning_rate=1e-4
    python -m amr_gym.train.ppo --out runs/ppo-seed0 --resume     # continue an interrupted run

A run directory holds ``config.json`` (the resolved config), ``checkpoints/`` (every
``checkpoint_every`` steps, with the step count in the name), ``tb/`` (TensorBoard),
``monitor.csv`` (training episodes; ``resume_<steps>.monitor.csv`` after a resume),
``eval.csv`` (periodic evaluation on the validation tracks), ``best_model.zip`` (best on
validation), ``model.zip`` (final), ``curve.png`` and ``summary.json`` (wall-clock,
steps/s, final validation scores).

Every file is written all or nothing (:mod:`amr_gym.utils.atomic`). A fresh start (no
``--resume``) in an existing run directory clears its checkpoints and records. Resume
continues from the newest intact checkpoint with its step count (a torn or invalid zip
is skipped, with a message); ``--resume`` on a finished run (``summary.json`` at the
budget and an intact ``model.zip``) does nothing and exits 0, so the run is never rolled
back; the optimiser state is
in the checkpoint, the environments' random streams restart from the seed, so a resumed
run is a valid continuation, not a bit-identical replay of the uninterrupted one.

Torch runs on one thread per process (``torch_threads`` in the config). The training envs
are the native vector env by default (``vec_env: "native"``, all ``n_envs`` robots in one
compiled call, :mod:`amr_gym.train.vec_env`); ``vec_env: "dummy"`` is the former
DummyVecEnv of Python envs. The default hyperparameters (32 envs x 128 steps, batch 256,
10 epochs: the gradient steps per sample of the 4-env config they replace) were compared
on the validation tracks only; see ``results/ppo/README.md``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import io
import json
import math
import re
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.baselines.ppo import FEATURES_ATTRIBUTE, FeatureConfig, PPOPolicy
from amr_gym.bench import protocol
from amr_gym.utils import atomic

#: The default config file.
DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "ppo.json"

_CHECKPOINT = re.compile(r"^ckpt_(\d+)_steps\.zip$")


# ----------------------------------------------------------------------------- config
def load_config(
    path: str | Path = DEFAULT_CONFIG, overrides: list[str] | None = None
) -> dict[str, Any]:
    """A JSON config with ``key.sub=value`` overrides (values parsed as JSON, else str)."""
    config = json.loads(Path(path).read_text(encoding="utf-8"))
    for item in overrides or []:
        apply_override(config, item)
    return config


def apply_override(config: dict[str, Any], item: str) -> None:
    """Set ``a.b.c=value`` in ``config``; the key must exist already (typos fail)."""
    if "=" not in item:
        raise ValueError(f"override {item!r} is not of the form key=value")
    key, raw = item.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    node = config
    parts = key.split(".")
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            raise KeyError(f"override {item!r}: no section {part!r} in the config")
        node = node[part]
    if parts[-1] not in node:
        raise KeyError(
            f"override {item!r}: no key {parts[-1]!r} in section "
            f"{'.'.join(parts[:-1]) or 'top level'}; known: {', '.join(node)}"
        )
    node[parts[-1]] = value


def train_tracks(config: dict[str, Any]) -> list[str]:
    """The training tracks: the first ``env.train_tracks`` of the protocol's split."""
    n = int(config["env"]["train_tracks"])
    if not 1 <= n <= len(protocol.TRAIN_TRACKS):
        raise ValueError(f"env.train_tracks must be in [1, {len(protocol.TRAIN_TRACKS)}], got {n}")
    return list(protocol.TRAIN_TRACKS[:n])


def env_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of every training env (plant, laps, noise)."""
    env = config["env"]
    plant = env.get("plant") or protocol.default_plant()
    return {"plant": plant, "laps": 1, **env["conditions"]}


def training_record(config: dict[str, Any]) -> dict[str, Any]:
    """What a saved model records about its training."""
    return {
        "plant": env_kwargs(config)["plant"],
        "seed": int(config["seed"]),
        "env_id": protocol.ENV_ID,
        "protocol_version": protocol.PROTOCOL_VERSION,
    }


# ----------------------------------------------------------------------------- build
def make_vec_env(config: dict[str, Any], seed: int, run_dir: Path | None, start_steps: int = 0):
    """``n_envs`` training envs with a VecMonitor (episodes go to ``monitor.csv``, or to
    ``resume_<steps>.monitor.csv`` for a run resumed at ``start_steps``).

    ``config["vec_env"]``: ``"native"`` (default) steps them all in one compiled call
    (:class:`amr_gym.train.vec_env.AMRTrackVecEnv`, ``env_threads`` threads);
    ``"dummy"`` is SB3's DummyVecEnv of Python envs (:func:`make_training_env`).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from amr_gym.train.wrappers import make_training_env

    features = FeatureConfig.from_dict(config["features"])
    tracks, kwargs = train_tracks(config), env_kwargs(config)
    steps = int(config["env"]["max_episode_steps"])
    shaping = {k: float(v) for k, v in config["shaping"].items()}
    kind = config.get("vec_env", "native")
    if kind == "native":
        from amr_gym.train.vec_env import AMRTrackVecEnv

        venv = AMRTrackVecEnv(
            int(config["n_envs"]),
            tracks,
            kwargs,
            features,
            steps,
            shaping,
            num_threads=config.get("env_threads"),
        )
    elif kind == "dummy":

        def factory():
            return make_training_env(tracks, kwargs, features, steps, shaping)

        venv = DummyVecEnv([factory] * int(config["n_envs"]))  # type: ignore[assignment]
    else:
        raise ValueError(f"unknown vec_env {kind!r}: expected 'native' or 'dummy'")
    venv.seed(seed)
    monitor = None
    if run_dir is not None:
        name = "monitor.csv" if start_steps == 0 else f"resume_{start_steps}.monitor.csv"
        monitor = str(run_dir / name)
    return VecMonitor(venv, filename=monitor)


def make_model(config: dict[str, Any], venv, seed: int, tb_dir: str | None):
    """A fresh PPO model from the config's ``ppo`` and ``policy`` sections."""
    from stable_baselines3 import PPO

    policy = config["policy"]
    policy_kwargs = {
        "net_arch": dict(pi=list(policy["net_arch"]), vf=list(policy["net_arch"])),
        "log_std_init": float(policy["log_std_init"]),
    }
    ppo = dict(config["ppo"])
    if ppo.pop("lr_schedule", "constant") == "linear":
        ppo["learning_rate"] = _linear(float(ppo["learning_rate"]))
    return PPO(
        "MlpPolicy",
        venv,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=tb_dir,
        policy_kwargs=policy_kwargs,
        **ppo,
    )


def _linear(initial: float):
    """SB3 schedule: ``initial`` at the start, 0 at the end (``progress_remaining``)."""

    def schedule(progress_remaining: float) -> float:
        return initial * progress_remaining

    return schedule


def checkpoint_problem(path: Path) -> str | None:
    """Why a model zip is not an intact SB3 save (torn, truncated, not a zip), or None."""
    try:
        with zipfile.ZipFile(path) as archive:
            missing = {"data", "policy.pth", "policy.optimizer.pth"} - set(archive.namelist())
            if missing:
                return f"missing {', '.join(sorted(missing))}"
            bad = archive.testzip()
            if bad is not None:
                return f"member {bad} is corrupt"
            json.loads(archive.read("data"))
    except (OSError, zipfile.BadZipFile, ValueError, EOFError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


def latest_checkpoint(run_dir: Path, *, verbose: bool = False) -> tuple[Path, int] | None:
    """The newest intact checkpoint of a run and its step count, or None; torn ones
    (e.g. left by a kill during an in-place save of an older version) are skipped.
    """
    found = []
    for path in (Path(run_dir) / "checkpoints").glob("ckpt_*_steps.zip"):
        match = _CHECKPOINT.match(path.name)
        if match:
            found.append((int(match.group(1)), path))
    for steps, path in sorted(found, reverse=True):
        problem = checkpoint_problem(path)
        if problem is None:
            return path, steps
        if verbose:
            print(f"skipping checkpoint {path.name}: {problem}")
    return None


def _finished(run_dir: Path, total: int) -> dict[str, Any] | None:
    """The summary of a run that reached ``total`` steps and has its final model."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    done = int(summary.get("timesteps", 0)) >= total
    return summary if done and checkpoint_problem(run_dir / "model.zip") is None else None


# ----------------------------------------------------------------------------- callbacks
def _callbacks(config: dict[str, Any], run_dir: Path, features: FeatureConfig, on_eval=None):
    from stable_baselines3.common.callbacks import BaseCallback

    eval_every = int(config["eval_every"])
    ckpt_every = int(config["checkpoint_every"])
    val_tracks = list(protocol.VALIDATION_TRACKS[: int(config["eval"]["tracks"])])
    val_seeds = list(config["eval"]["seeds"])
    kwargs = env_kwargs(config)
    training = training_record(config)

    class Periodic(BaseCallback):
        """Validation episodes, best model and checkpoints, by total timesteps."""

        def __init__(self) -> None:
            super().__init__()
            self.next_eval = 0
            self.next_ckpt = 0
            self.best: tuple[float, float] | None = None
            self.t0 = time.time()

        def _on_training_start(self) -> None:
            t = self.model.num_timesteps
            # A resumed run keeps the best validation score logged before the checkpoint.
            if (run_dir / "eval.csv").exists() and (run_dir / "best_model.zip").exists():
                with (run_dir / "eval.csv").open(encoding="utf-8") as fh:
                    scores = [
                        (float(r["completed"]), -float(r["rms_error_px"]))
                        for r in csv.DictReader(fh)
                    ]
                self.best = max(scores) if scores else None
            self.next_eval = (t // eval_every + 1) * eval_every
            self.next_ckpt = (t // ckpt_every + 1) * ckpt_every

        def _on_step(self) -> bool:
            t = self.model.num_timesteps
            if t >= self.next_eval:
                self.next_eval += eval_every
                self.evaluate(t)
            if t >= self.next_ckpt:
                self.next_ckpt += ckpt_every
                save_model(
                    self.model, run_dir / "checkpoints" / f"ckpt_{t}_steps.zip", features, training
                )
            return True

        def evaluate(self, t: int) -> dict[str, float]:
            row = validation_scores(self.model, features, val_tracks, val_seeds, kwargs)
            for key, value in row.items():
                self.logger.record(f"eval/{key}", value)
            self.logger.dump(t)
            append_csv(
                run_dir / "eval.csv", {"timesteps": t, "wall_s": time.time() - self.t0, **row}
            )
            score = (row["completed"], -row["rms_error_px"])
            if self.best is None or score > self.best:
                self.best = score
                save_model(self.model, run_dir / "best_model.zip", features, training)
            if on_eval is not None:
                on_eval(t, row)
            return row

    return Periodic()


def validation_scores(model, features: FeatureConfig, tracks, seeds, kwargs) -> dict:
    """Mean completion, RMS error and RMS dV of the deterministic policy."""
    from amr_gym.bench.batched import evaluate_batched

    rows = evaluate_batched(  # all episodes at once, one predict() per step
        PPOPolicy(model, features), tracks=tracks, seeds=seeds, env_kwargs=kwargs, name="PPO"
    )
    return {
        "completed": float(np.mean([r["completed"] for r in rows])),
        "rms_error_px": float(np.mean([r["rms_error_px"] for r in rows])),
        "rms_dv": float(np.mean([r["rms_dv"] for r in rows])),
        "return": float(np.mean([r["return"] for r in rows])),
    }


def save_model(
    model, path: Path, features: FeatureConfig, training: dict[str, Any] | None = None
) -> Path:
    """Save with the feature config inside the zip (read back by :class:`PPOPolicy`) and,
    if given, what it was trained on (attribute ``amr_training``: plant, seed).
    """
    setattr(model, FEATURES_ATTRIBUTE, features.to_dict())
    if training is not None:
        model.amr_training = dict(training)
    with atomic.atomic_path(path) as tmp:  # all or nothing: a kill leaves the old file
        model.save(str(tmp), exclude=["tensorboard_log"])
    return path


def append_csv(path: Path, row: dict[str, Any]) -> None:
    """Append a row, writing the header for a new file (the file is rewritten atomically:
    a kill never leaves half a row).
    """
    old = path.read_text(encoding="utf-8") if path.exists() else ""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(row), lineterminator="\r\n")
    if not old:
        writer.writeheader()
    writer.writerow(row)
    atomic.write_text(path, old + buf.getvalue())


# ----------------------------------------------------------------------------- train
def train(
    config: dict[str, Any],
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress_bar: bool = True,
    on_eval: Callable[[int, dict[str, float]], None] | None = None,
) -> dict[str, Any]:
    """Train one seed; returns the summary written to ``summary.json``. ``on_eval(steps,
    scores)`` is called after each validation evaluation (e.g. to report to Ray Tune).
    """
    import torch

    run_dir = Path(run_dir)
    if resume:
        finished = _finished(run_dir, int(config["total_timesteps"]))
        if finished is not None:
            print(
                f"{run_dir} is finished ({finished['timesteps']} of "
                f"{config['total_timesteps']} steps): nothing to resume, the run is left as "
                "it is (raise --total-timesteps to train on)"
            )
            return finished
    torch.set_num_threads(int(config.get("torch_threads", 1)))
    config = copy.deepcopy(config)
    config["env"]["plant"] = env_kwargs(config)["plant"]
    seed = int(config["seed"])
    features = FeatureConfig.from_dict(config["features"])
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic.write_text(run_dir / "config.json", json.dumps(config, indent=2) + "\n")
    tb_dir = str(run_dir / "tb")
    found = latest_checkpoint(run_dir, verbose=True) if resume else None
    if resume and found is None:
        print(f"no checkpoint under {run_dir / 'checkpoints'}: starting afresh")
    if found is not None:
        _truncate_evals(run_dir / "eval.csv", found[1])
    else:  # a fresh start clears the records of an earlier run in the same directory
        stale = [
            run_dir / "eval.csv",
            run_dir / "best_model.zip",
            *run_dir.glob("resume_*.monitor.csv"),
            *run_dir.glob("checkpoints/ckpt_*.zip"),
        ]
        for path in stale:
            path.unlink(missing_ok=True)
    venv = make_vec_env(config, seed, run_dir, found[1] if found is not None else 0)
    if found is not None:
        from stable_baselines3 import PPO

        path, steps = found
        model = PPO.load(str(path), env=venv, device="cpu", tensorboard_log=tb_dir)
        print(f"resuming from {path.name} at {steps} steps")
    else:
        model = make_model(config, venv, seed, tb_dir)
    training = training_record(config)
    previous_wall = _previous_wall(run_dir) if found is not None else 0.0
    callback = _callbacks(config, run_dir, features, on_eval)
    callback.t0 = time.time() - previous_wall
    total = int(config["total_timesteps"])
    remaining = max(total - model.num_timesteps, 0)
    start = time.time()
    if remaining:
        model.learn(
            remaining,
            callback=callback,
            progress_bar=progress_bar,
            reset_num_timesteps=found is None,
            tb_log_name="PPO",
        )
    wall = time.time() - start + previous_wall
    save_model(model, run_dir / "model.zip", features, training)
    final = callback.evaluate(model.num_timesteps) if remaining else {}
    summary = {
        "seed": seed,
        "plant": config["env"]["plant"],
        "timesteps": int(model.num_timesteps),
        "wall_clock_s": wall,
        "steps_per_s": model.num_timesteps / wall if wall else math.nan,
        "torch_threads": torch.get_num_threads(),
        "n_envs": int(config["n_envs"]),
        "final_validation": final,
        "resumed": found is not None,
    }
    atomic.write_text(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    plot_curve(run_dir)
    venv.close()
    return summary


def _truncate_evals(path: Path, steps: int) -> None:
    """Drop validation rows logged after the checkpoint a run resumes from."""
    if not path.exists():
        return
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    kept = [r for r in rows if int(float(r["timesteps"])) <= steps]
    buf = io.StringIO()
    if kept:
        writer = csv.DictWriter(buf, fieldnames=list(kept[0]), lineterminator="\r\n")
        writer.writeheader()
        writer.writerows(kept)
    atomic.write_text(path, buf.getvalue())


def _monitor_segments(run_dir: Path) -> list[tuple[int, np.ndarray]]:
    """(first step, episodes as rows of r, l, t) of every monitor file of a run."""
    files = [(0, run_dir / "monitor.csv")] + sorted(
        (int(p.name.split("_")[1].split(".")[0]), p) for p in run_dir.glob("resume_*.monitor.csv")
    )
    out = []
    for start, path in files:
        if path.exists():
            data = np.genfromtxt(path, delimiter=",", skip_header=2, ndmin=2)
            if data.size:
                out.append((start, data))
    return out


def _previous_wall(run_dir: Path) -> float:
    path = run_dir / "eval.csv"
    if not path.exists():
        return 0.0
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return float(rows[-1]["wall_s"]) if rows else 0.0


def plot_curve(run_dir: Path) -> Path | None:
    """``curve.png``: training episode return and validation RMS error / completion."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    segments = _monitor_segments(run_dir)
    returns, steps = [], []
    for i, (start, data) in enumerate(segments):
        t = start + np.cumsum(data[:, 1])
        end = segments[i + 1][0] if i + 1 < len(segments) else np.inf
        keep = t <= end  # episodes after the checkpoint a later segment resumed from
        returns.append(data[keep, 0])
        steps.append(t[keep])
    if returns and sum(len(r) for r in returns):
        r, t = np.concatenate(returns), np.concatenate(steps)
        ax1.plot(t, r, ".", ms=2, alpha=0.4, label="episode return")
        k = min(50, len(r))
        ax1.plot(t[k - 1 :], np.convolve(r, np.ones(k) / k, mode="valid"), label=f"mean of {k}")
    ax1.set_ylabel("training return")
    ax1.legend(loc="lower right")
    evals = run_dir / "eval.csv"
    if evals.exists():
        with evals.open(encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        t = np.array([float(r["timesteps"]) for r in rows])
        ax2.plot(t, [float(r["rms_error_px"]) for r in rows], "o-", label="RMS error, px")
        ax2b = ax2.twinx()
        ax2b.plot(
            t, [float(r["completed"]) for r in rows], "s--", color="C2", label="laps completed"
        )
        ax2b.set_ylim(-0.05, 1.05)
        ax2b.set_ylabel("laps completed (dashed)")
        ax2.set_yscale("log")
        ax2.legend(loc="upper right")
    ax2.set_ylabel("validation RMS error, px (log)")
    ax2.set_xlabel("environment steps")
    fig.suptitle(f"PPO on AMRTrack-v0 ({run_dir.name})")
    fig.tight_layout()
    out = run_dir / "curve.png"
    atomic.save_figure(out, fig, dpi=90)
    plt.close(fig)
    return out


def training_main(
    argv: list[str] | None,
    module: str,
    doc: str | None,
    train,
    *,
    config_default: str | None = None,
    config_help: str = "JSON config",
) -> int:
    """The command line of a training module without ``--resume``
    (``python -m amr_gym.train.learned``, ``...train.dr``): ``--config`` (required unless
    ``config_default``), ``--set``, ``--seed``, ``--total-timesteps``, ``--out``,
    ``--no-progress``; runs ``train(config, out, progress_bar=...)`` and prints its summary.
    """
    parser = argparse.ArgumentParser(
        prog=f"python -m {module}", description=(doc or "").split("\n")[0]
    )
    if config_default is None:
        parser.add_argument("--config", required=True, help=config_help)
    else:
        parser.add_argument("--config", default=config_default, help=config_help)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--seed", type=int, help="training seed (overrides the config)")
    parser.add_argument("--total-timesteps", type=int, help="budget (overrides the config)")
    parser.add_argument("--out", required=True, help="run directory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    config = load_config(args.config, args.set)
    if args.seed is not None:
        config["seed"] = args.seed
    if args.total_timesteps is not None:
        config["total_timesteps"] = args.total_timesteps
    summary = train(config, args.out, progress_bar=not args.no_progress)
    print(json.dumps(summary, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.ppo``."""
    parser = argparse.ArgumentParser(
        prog="python -m amr_gym.train.ppo", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="JSON config file")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config entry, e.g. ppo.learning_rate=1e-4",
    )
    parser.add_argument("--seed", type=int, help="training seed (overrides the config)")
    parser.add_argument("--total-timesteps", type=int, help="budget (overrides the config)")
    parser.add_argument("--out", required=True, help="run directory")
    parser.add_argument(
        "--resume", action="store_true", help="continue from the newest checkpoint in --out"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    config_path = (
        Path(args.out) / "config.json"
        if args.resume and (Path(args.out) / "config.json").exists()
        else Path(args.config)
    )
    config = load_config(config_path, args.set)
    if args.seed is not None:
        config["seed"] = args.seed
    if args.total_timesteps is not None:
        config["total_timesteps"] = args.total_timesteps
    summary = train(config, args.out, resume=args.resume, progress_bar=not args.no_progress)
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
