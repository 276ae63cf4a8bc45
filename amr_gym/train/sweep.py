"""A PPO hyperparameter search with Ray Tune: Optuna's TPE proposes, ASHA stops the
trials that fall behind, the validation tracks score (never the test tracks).

Usage::

    python -m amr_gym.train.sweep --trials 16 --out results/sweep            # Ray here
    python -m amr_gym.train.sweep --trials 64 --ray HEAD:6379 --runs /shared/runs/sweep
    python -m amr_gym.train.ppo --config results/sweep/best_config.json --out runs/best

Every trial is :func:`amr_gym.train.ppo.train` of the base config (default
``amr_gym/train/configs/ppo.json``) with the sampled values of :data:`SPACE`, one seed,
``--max-steps`` environment steps, one CPU. After every ``--eval-every`` steps it
evaluates on the protocol's validation tracks and reports to Tune ``score`` =
100 x laps completed - RMS error in px (the trainer's best-model order, laps first, as
one number), ``completed``, ``rms_error_px`` and ``timesteps``; ASHA (time attribute
``timesteps``, grace period ``--eval-every``) stops the trials whose score trails at a
rung. A trial's score is the best it reported (its best model is the one the trainer
keeps). The first trial is the base config itself (Optuna's ``points_to_evaluate``), so
the best found is at least as good as the shipped config at the sweep's budget.

Writes, all or nothing, ``<out>/best_config.json`` (the base config with the best
trial's values: ``python -m train.ppo --config`` reads it), ``<out>/trials.csv``
(every trial's values, best score, steps it ran, wall-clock) and ``<out>/sweep.json``
(the settings, the wall-clock of the whole sweep, the machine's load before and after).
Trial run directories and Tune's files go under ``--runs`` (default ``runs/sweep``, not
committed); Ray's logs to ``/tmp/ray/session_latest/logs``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from amr_gym.train.ppo import DEFAULT_CONFIG, apply_override, load_config
from amr_gym.utils import atomic

#: The searched hyperparameters: dotted config key -> (kind, arguments).
SPACE: dict[str, tuple[str, tuple]] = {
    "ppo.learning_rate": ("loguniform", (1e-4, 1e-3)),
    "ppo.n_epochs": ("choice", (5, 10, 20)),
    "ppo.batch_size": ("choice", (128, 256, 512)),
    "ppo.gamma": ("uniform", (0.97, 0.995)),
    "ppo.gae_lambda": ("uniform", (0.9, 0.98)),
    "ppo.clip_range": ("uniform", (0.1, 0.3)),
    "policy.log_std_init": ("uniform", (-3.0, -1.0)),
}

TRIAL_COLUMNS = ("trial", *SPACE, "score", "completed", "rms_error_px", "timesteps", "wall_s")


def _get(config: dict[str, Any], key: str) -> Any:
    node = config
    for part in key.split("."):
        node = node[part]
    return node


def tune_space(space: dict[str, tuple[str, tuple]] = SPACE) -> dict[str, Any]:
    """:data:`SPACE` as Ray Tune search domains."""
    from ray import tune

    makers = {"loguniform": tune.loguniform, "uniform": tune.uniform}
    out = {}
    for key, (kind, args) in space.items():
        out[key] = tune.choice(list(args)) if kind == "choice" else makers[kind](*args)
    return out


def base_point(base: dict[str, Any], space: dict[str, tuple[str, tuple]] = SPACE) -> dict:
    """The base config's values of the searched keys (the first trial); raises
    ``ValueError`` if one lies outside the space.
    """
    point = {key: _get(base, key) for key in space}
    for key, (kind, args) in space.items():
        value = point[key]
        inside = value in args if kind == "choice" else args[0] <= value <= args[1]
        if not inside:
            allowed = f"one of {list(args)}" if kind == "choice" else f"in [{args[0]}, {args[1]}]"
            raise ValueError(
                f"the base config's {key} = {value!r} is outside the search space "
                f"(expected {allowed}): the first trial must be the base config"
            )
    return point


def with_values(base: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with ``values`` (dotted keys) set; unknown keys fail."""
    config = json.loads(json.dumps(base))
    for key, value in values.items():
        apply_override(config, f"{key}={json.dumps(value)}")
    return config


def score(row: dict[str, float]) -> float:
    """One number, higher is better: laps completed first, then RMS error."""
    return 100.0 * float(row["completed"]) - float(row["rms_error_px"])


def trial(values: dict[str, Any], setup: dict[str, Any]) -> None:
    """A Tune function trainable: one PPO training, reporting every validation."""
    from ray import tune

    config = with_values(setup["base"], values)
    config["total_timesteps"] = int(setup["max_steps"])
    config["eval_every"] = int(setup["eval_every"])
    config["checkpoint_every"] = int(setup["max_steps"])
    run_dir = Path(setup["runs"]) / "trials" / tune.get_context().get_trial_id()
    best = [-float("inf")]

    def report(steps: int, row: dict[str, float]) -> None:
        best[0] = max(best[0], score(row))
        tune.report({"timesteps": steps, "score": score(row), "best_score": best[0], **row})

    from amr_gym.train.ppo import train

    train(config, run_dir, progress_bar=False, on_eval=report)


def sweep(
    *,
    trials: int = 16,
    max_steps: int = 300_000,
    eval_every: int = 40_000,
    reduction_factor: int = 3,
    concurrent: int = 2,
    base_config: str | Path = DEFAULT_CONFIG,
    runs: str | Path = "runs/sweep",
    address: str | None = None,
    search_seed: int = 0,
) -> list[dict[str, Any]]:
    """Run the search; returns one row per trial (best first, :data:`TRIAL_COLUMNS`)."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    from amr_gym.utils import engine

    base = load_config(base_config)
    runs = Path(runs).resolve()
    setup = {"base": base, "max_steps": max_steps, "eval_every": eval_every, "runs": str(runs)}
    shipped = base_point(base)
    search = OptunaSearch(points_to_evaluate=[shipped], seed=search_seed)
    scheduler = ASHAScheduler(
        time_attr="timesteps",
        max_t=max_steps,
        grace_period=eval_every,
        reduction_factor=reduction_factor,
    )
    with engine.ray_session(address):
        tuner = tune.Tuner(
            tune.with_resources(tune.with_parameters(trial, setup=setup), {"cpu": 1}),
            param_space=tune_space(),
            tune_config=tune.TuneConfig(
                metric="score",
                mode="max",
                search_alg=ConcurrencyLimiter(search, max_concurrent=concurrent),
                scheduler=scheduler,
                num_samples=trials,
            ),
            run_config=tune.RunConfig(name="ppo", storage_path=str(runs / "tune"), verbose=1),
        )
        grid = tuner.fit()
    rows = []
    for result in grid:  # type: ignore[attr-defined]
        frame = result.metrics_dataframe
        if result.error is not None or frame is None or frame.empty:
            continue
        best = frame.loc[frame["score"].idxmax()]
        rows.append(
            {
                "trial": result.metrics["trial_id"],
                **{key: result.config[key] for key in SPACE},
                "score": float(best["score"]),
                "completed": float(best["completed"]),
                "rms_error_px": float(best["rms_error_px"]),
                "timesteps": int(frame["timesteps"].max()),
                "wall_s": float(result.metrics.get("time_total_s", float("nan"))),
            }
        )
    if not rows:
        raise RuntimeError("no trial of the sweep reported a validation score")
    return sorted(rows, key=lambda r: -r["score"])


def write(
    rows: list[dict[str, Any]],
    out: Path,
    base_config: str | Path = DEFAULT_CONFIG,
    record: dict[str, Any] | None = None,
) -> Path:
    """``best_config.json`` (the base with the best trial's values), ``trials.csv`` and,
    if given, ``record`` as ``sweep.json``; returns the config's path.
    """
    from amr_gym.bench import scoring

    best = with_values(load_config(base_config), {key: rows[0][key] for key in SPACE})
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_text(out / "best_config.json", json.dumps(best, indent=2) + "\n")
    atomic.write_text(out / "trials.csv", scoring.to_csv(rows, TRIAL_COLUMNS))
    if record is not None:
        atomic.write_text(out / "sweep.json", json.dumps(record, indent=2) + "\n")
    return out / "best_config.json"


def main(argv: list[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.sweep``."""
    parser = argparse.ArgumentParser(
        prog="python -m amr_gym.train.sweep", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--trials", type=int, default=16)
    parser.add_argument("--max-steps", type=int, default=300_000, help="budget of one trial")
    parser.add_argument("--eval-every", type=int, default=40_000, help="= ASHA's grace period")
    parser.add_argument("--reduction-factor", type=int, default=3, help="ASHA's")
    parser.add_argument("--concurrent", type=int, default=2, help="trials at a time")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="base config")
    parser.add_argument("--out", type=Path, default=Path("results/sweep"))
    parser.add_argument("--runs", type=Path, default=Path("runs/sweep"))
    parser.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default="local",
        metavar="ADDRESS",
        help="Ray here (default) or the cluster at ADDRESS (HOST:PORT of `ray start --head`)",
    )
    args = parser.parse_args(argv)
    from amr_gym.utils.engine import EngineError, check_address

    for name in ("trials", "max_steps", "eval_every", "concurrent"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.eval_every > args.max_steps:
        parser.error(f"--eval-every ({args.eval_every}) exceeds --max-steps ({args.max_steps})")
    settings = {k: getattr(args, k) for k in ("trials", "max_steps", "eval_every", "concurrent")}
    settings["reduction_factor"] = args.reduction_factor
    load_before = os.getloadavg()
    try:
        check_address(args.ray)
        start = time.time()
        rows = sweep(
            trials=args.trials,
            max_steps=args.max_steps,
            eval_every=args.eval_every,
            reduction_factor=args.reduction_factor,
            concurrent=args.concurrent,
            base_config=args.config,
            runs=args.runs,
            address=args.ray,
        )
    except ValueError as exc:
        parser.error(str(exc))
    except EngineError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    wall = time.time() - start
    record = {
        **settings,
        "base_config": Path(args.config).name,
        "wall_s": wall,
        "load_before": list(load_before),
        "load_after": list(os.getloadavg()),
        "cpus": os.cpu_count(),
        "steps_run": sum(r["timesteps"] for r in rows),
    }
    path = write(rows, args.out, args.config, record)
    print(f"{len(rows)} trials in {wall:.0f} s; best score {rows[0]['score']:.2f}")
    print(f"wrote {path} and {args.out / 'trials.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
