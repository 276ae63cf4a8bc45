"""Train several PPO seeds, score each on the test protocol, and ship one.

Usage::

    python -m amr_gym.train.seeds --seeds 0 1 2 3 4 --jobs 2 --runs runs/ppo
    python -m amr_gym.train.seeds --seeds 0 1 2 3 4 --runs runs/ppo --score-only
    python -m amr_gym.train.seeds --seeds 0 1 2 3 4 --runs /shared/runs/ppo --ray HEAD:6379

Each seed is ``python -m amr_gym.train.ppo`` in its own process (``--jobs`` at a time, one torch
thread each) with run directory ``<runs>/seed<N>``; an existing run is resumed. Then the
validation-selected model of every seed (``best_model.zip``, chosen on the validation
tracks, never on the test tracks) is scored on the leaderboard's protocol next to the
lead compensator, and ``results/ppo/`` gets:

- ``seeds.csv``: one row per seed (completion, RMS error, RMS dV, effort / lead,
  training wall-clock), and ``seeds.md``: the mean over seeds with a 95 % bootstrap CI;
- ``model.zip``, ``config.json``, ``curve.png``, ``summary.json``, ``eval.csv`` of the
  shipped seed (``--ship``, default the first seed).

With ``--ray`` (Ray on this machine) or ``--ray ADDRESS`` (a cluster), each seed is a
Ray task (:func:`train_seed`, through :mod:`amr_gym.utils.engine`) requesting
``--cpus`` CPUs and ``--memory-gb`` of memory, training into its own run directory. A
task lost with its worker or node is run again (``--retries`` times) and resumes from
the newest checkpoint in that directory, not from scratch; ``attempts.jsonl`` of the run
records every attempt (process, host, the step it resumed from). On a cluster of several
machines ``--runs`` must be a directory every node sees at the same path (NFS or the
like), or a retry on another node starts afresh. The scoring and shipping stay here.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from amr_gym.bench import scoring
from amr_gym.bench.protocol import default_protocol
from amr_gym.train.ppo import DEFAULT_CONFIG
from amr_gym.utils import atomic

RESULTS = Path(__file__).resolve().parents[2] / "results" / "ppo"  # the checkout's results/ppo

SEED_COLUMNS = (
    "seed",
    "completed",
    "rms_error_px",
    "rms_dv",
    "effort_vs_lead",
    "max_error_px",
    "timesteps",
    "wall_clock_s",
    "plant",
)


def train_seeds(seeds, runs: Path, config: str, jobs: int, overrides: list[str]) -> float:
    """Run the trainings, ``jobs`` at a time; returns the wall-clock, seconds."""
    start = time.time()
    pending = list(seeds)
    running: list[tuple[int, subprocess.Popen]] = []
    while pending or running:
        while pending and len(running) < jobs:
            seed = pending.pop(0)
            out = runs / f"seed{seed}"
            out.mkdir(parents=True, exist_ok=True)
            cmd = [
                sys.executable,
                "-m",
                "amr_gym.train.ppo",
                "--config",
                config,
                "--seed",
                str(seed),
                "--out",
                str(out),
                "--no-progress",
                "--resume",
            ]
            for item in overrides:
                cmd += ["--set", item]
            log = (out / "train.log").open("a")
            running.append((seed, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)))
            print(f"seed {seed}: started ({' '.join(cmd[1:])})", flush=True)
        time.sleep(2.0)
        for seed, proc in list(running):
            if proc.poll() is not None:
                running.remove((seed, proc))
                status = "done" if proc.returncode == 0 else f"FAILED ({proc.returncode})"
                print(f"seed {seed}: {status} after {time.time() - start:.0f} s", flush=True)
                if proc.returncode != 0:
                    raise SystemExit(
                        f"training seed {seed} failed: see {runs / f'seed{seed}' / 'train.log'}"
                    )
    return time.time() - start


def train_seed(job: dict) -> dict:
    """Train (or resume) one seed in this process: the body of a Ray task. ``job``:
    ``seed``, ``out`` (its run directory), ``config`` (file), ``overrides``. Returns the
    run's summary; output goes to ``<out>/train.log``, the attempt to ``attempts.jsonl``.
    """
    from amr_gym.train.ppo import latest_checkpoint, load_config, train

    out = Path(job["out"])
    out.mkdir(parents=True, exist_ok=True)
    found = latest_checkpoint(out)
    attempt = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "resumed_from": found[1] if found is not None else 0,
        "started": time.time(),
    }
    log = out / "attempts.jsonl"
    old = log.read_text(encoding="utf-8") if log.exists() else ""
    atomic.write_text(log, old + json.dumps(attempt) + "\n")
    resumed_config = out / "config.json"  # as ``train.ppo --resume``: the run's own config
    config = load_config(
        resumed_config if resumed_config.exists() else job["config"], job["overrides"]
    )
    config["seed"] = int(job["seed"])
    with (out / "train.log").open("a") as fh, contextlib.redirect_stdout(fh):
        return train(config, out, resume=True, progress_bar=False)


def train_seeds_ray(
    seeds,
    runs: Path,
    config: str,
    overrides: list[str],
    address: str,
    *,
    cpus: float = 1.0,
    memory_gb: float | None = 2.0,
    retries: int = 3,
) -> float:
    """Each seed as a Ray task (:func:`train_seed`); returns the wall-clock, seconds."""
    from amr_gym.utils import engine

    start = time.time()
    jobs = [
        {
            "seed": seed,
            "out": str((runs / f"seed{seed}").resolve()),
            "config": str(Path(config).resolve()),
            "overrides": list(overrides),
        }
        for seed in seeds
    ]

    def done(i: int, summary: dict) -> None:
        print(
            f"seed {jobs[i]['seed']}: done ({summary['timesteps']} steps) after "
            f"{time.time() - start:.0f} s",
            flush=True,
        )

    engine.ray_map(
        train_seed,
        jobs,
        address=address,
        num_cpus=cpus,
        memory=int(memory_gb * 2**30) if memory_gb else None,
        max_retries=retries,
        on_result=done,
    )
    return time.time() - start


def score_seeds(seeds, runs: Path) -> list[dict]:
    """Each seed's validation-selected model on the test protocol, against lead."""
    from amr_gym.baselines.classical import LeadCompensator
    from amr_gym.baselines.loader import Entry
    from amr_gym.baselines.ppo import PPOPolicy
    from amr_gym.bench.leaderboard import run_entry

    protocol = default_protocol()
    lead_rows = run_entry(Entry("lead", LeadCompensator(), "built-in"), protocol)
    lead_dv = float(np.mean([r["rms_dv"] for r in lead_rows]))
    out = [
        {
            "seed": "lead",
            **_means(lead_rows),
            "effort_vs_lead": 1.0,
            "timesteps": "",
            "wall_clock_s": "",
            "plant": protocol.plant,
        }
    ]
    for seed in seeds:
        run = runs / f"seed{seed}"
        policy = PPOPolicy(run / "best_model.zip", name=f"PPO-seed{seed}")
        rows = run_entry(Entry(policy.name, policy, str(run)), protocol)
        summary = json.loads((run / "summary.json").read_text())
        means = _means(rows)
        out.append(
            {
                "seed": seed,
                **means,
                "effort_vs_lead": means["rms_dv"] / lead_dv,
                "timesteps": summary["timesteps"],
                "wall_clock_s": summary["wall_clock_s"],
                "plant": protocol.plant,
            }
        )
        print(f"seed {seed}: {means}", flush=True)
    return out


def _means(rows) -> dict:
    return {
        k: float(np.mean([r[k] for r in rows]))
        for k in ("completed", "rms_error_px", "rms_dv", "max_error_px")
    }


def seeds_markdown(rows: list[dict], total_wall_s: float | None, jobs: int) -> str:
    """The across-seeds table of the leaderboard."""
    from amr_gym.bench.leaderboard import bootstrap_ci

    lead = rows[0]
    ppo = rows[1:]
    lines = [
        f"## PPO across {len(ppo)} training seeds",
        "",
        "Each seed's validation-selected model on the same protocol (mean over its "
        "episodes); then the mean over seeds with a 95 % bootstrap CI over seeds.",
        "",
        "| quantity | lead | PPO, mean over seeds [95 % CI] | per seed |",
        "|---|---|---|---|",
    ]
    for key, label, fmt in (
        ("completed", "laps completed, %", ".0f"),
        ("rms_error_px", "RMS error, px", ".2f"),
        ("rms_dv", "RMS dV, V", ".3f"),
        ("effort_vs_lead", "effort / lead", ".2f"),
    ):
        scale = 100.0 if key == "completed" else 1.0
        mean, lo, hi = bootstrap_ci([r[key] * scale for r in ppo])
        per = ", ".join(f"{r[key] * scale:{fmt}}" for r in ppo)
        lines.append(
            f"| {label} | {lead[key] * scale:{fmt}} | {mean:{fmt}} "
            f"[{lo:{fmt}}, {hi:{fmt}}] | {per} |"
        )
    walls = [float(r["wall_clock_s"]) for r in ppo]
    steps = [int(r["timesteps"]) for r in ppo]
    lines += [
        "",
        f"Training: {steps[0]} environment steps per seed, "
        f"{np.mean(walls):.0f} s wall-clock per seed on average "
        f"(up to {jobs} seeds at a time, one torch thread each, on this 2-core machine)"
        + (f"; {total_wall_s:.0f} s for all seeds." if total_wall_s else "."),
    ]
    return "\n".join(lines) + "\n"


#: How each ``vec_env`` of the config steps its envs, for the README.
_VEC_ENVS = {
    "native": "the native vector env (`amr_gym.train.vec_env.AMRTrackVecEnv`)",
    "dummy": "SB3's DummyVecEnv",
}


def ship(seed: int, runs: Path, dest: Path = RESULTS, model_dest: Path | None = None) -> None:
    """Copy one seed's model to the package's weights (or ``model_dest``) and its records
    to ``results/ppo/``, each file all or nothing; a torn model is refused.
    """
    from amr_gym.baselines.ppo import SHIPPED_MODEL
    from amr_gym.baselines.sb3_zip import load_safe
    from amr_gym.train.ppo import checkpoint_problem

    run = runs / f"seed{seed}"
    problem = checkpoint_problem(run / "best_model.zip")
    if problem is not None:
        raise SystemExit(f"not shipping {run / 'best_model.zip'}: {problem}")
    load_safe(run / "best_model.zip")  # the shipped model must load without unpickling
    atomic.copy_file(run / "best_model.zip", model_dest or SHIPPED_MODEL)
    for name in ("config.json", "curve.png", "summary.json", "eval.csv"):
        atomic.copy_file(run / name, dest / name)


def readme(seed: int, seeds_md: str, dest: Path = RESULTS) -> str:
    """``results/ppo/README.md``: what the shipped model is and how it was made."""
    config = json.loads((dest / "config.json").read_text())
    summary = json.loads((dest / "summary.json").read_text())
    f, sh, ppo = config["features"], config["shaping"], config["ppo"]
    return "\n".join(
        [
            "# Shipped PPO model",
            "",
            f"`amr_gym/baselines/weights/ppo.zip` (package data): stable-baselines3 PPO, "
            f"training seed {seed}, the checkpoint with the "
            "best validation score (laps completed, then RMS error, on the validation tracks "
            "of `amr_gym.bench.protocol`; the test tracks are never used for selection). "
            "Load it with "
            "`amr_gym.baselines.ppo.shipped_policy()`.",
            "",
            f"- Plant: `{summary['plant']}` (trained and evaluated on it).",
            f"- Budget: {summary['timesteps']} environment steps, {config['n_envs']} envs in "
            f"{_VEC_ENVS[config.get('vec_env', 'native')]}, "
            f"{summary['wall_clock_s']:.0f} s wall-clock on this 2-core machine "
            f"({summary['steps_per_s']:.0f} steps/s, {summary['torch_threads']} torch thread, "
            "sharing the machine with a second training and other work).",
            f"- Training tracks: the first {config['env']['train_tracks']} of the protocol's "
            f"training split, one lap, at most {config['env']['max_episode_steps']} steps, "
            f"noise {config['env']['conditions']}.",
            f"- Observation: last {f['history']} centroids (normalised) and last {f['history']} "
            f"actions, leaky error integral with decay {f['integral_decay']} "
            "(`amr_gym.baselines.ppo.PolicyFeatures`); action in [-1, 1] = dV / "
            f"{f['action_limit_v']} V.",
            f"- Reward: the env's, plus shaping {sh} (`amr_gym.train.wrappers`).",
            f"- PPO: {ppo}; policy {config['policy']}. These are the best trial of the "
            "16-trial sweep (`python -m amr_gym.train.sweep`, `results/sweep/`), which scored "
            "the validation tracks only, at the sweep's budget of 300k steps.",
            "- Files: `config.json` (the resolved training config), `curve.png` (training "
            "return and validation RMS error), `eval.csv` (validation during training), "
            "`summary.json` (wall-clock), `seeds.csv` / `seeds.md` (all training seeds on the "
            "test protocol).",
            "",
            "Reproduce: `python -m amr_gym.train.seeds --seeds 0 1 2 3 4 --jobs 2 "
            "--runs runs/ppo`.",
            "",
            seeds_md,
        ]
    )


def main(argv: list[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.seeds``."""
    parser = argparse.ArgumentParser(prog="python -m amr_gym.train.seeds")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--jobs", type=int, default=2, help="trainings at a time")
    parser.add_argument("--runs", type=Path, default=Path("runs/ppo"))
    parser.add_argument("--config", default=str(DEFAULT_CONFIG))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--ship", type=int, help="seed to ship (default: the first)")
    parser.add_argument("--score-only", action="store_true", help="skip training")
    parser.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="train each seed as a Ray task (needs amr-gym[ray]): on Ray started here, or on "
        "the cluster at ADDRESS (HOST:PORT of `ray start --head`)",
    )
    parser.add_argument("--cpus", type=float, default=1.0, help="CPUs per seed (--ray)")
    parser.add_argument("--memory-gb", type=float, default=2.0, help="memory per seed (--ray)")
    parser.add_argument(
        "--retries", type=int, default=3, help="runs again of a seed whose worker died (--ray)"
    )
    parser.add_argument(
        "--train-only", action="store_true", help="train, then stop (no scoring, no shipping)"
    )
    args = parser.parse_args(argv)
    total = None
    if args.ray is not None:
        from amr_gym.utils.engine import EngineError, check_address

        try:
            check_address(args.ray)
        except ValueError as exc:
            parser.error(str(exc))
    if not args.score_only and args.ray is not None:
        try:
            total = train_seeds_ray(
                args.seeds,
                args.runs,
                args.config,
                args.set,
                args.ray,
                cpus=args.cpus,
                memory_gb=args.memory_gb,
                retries=args.retries,
            )
        except EngineError as exc:
            parser.exit(2, f"{parser.prog}: error: {exc}\n")
    elif not args.score_only:
        total = train_seeds(args.seeds, args.runs, args.config, args.jobs, args.set)
    if args.train_only:
        return 0
    rows = score_seeds(args.seeds, args.runs)
    RESULTS.mkdir(parents=True, exist_ok=True)
    scoring.write_atomic(RESULTS / "seeds.csv", scoring.to_csv(rows, SEED_COLUMNS))
    if total is None and (RESULTS / "seeds_wall.json").exists():
        total = json.loads((RESULTS / "seeds_wall.json").read_text())["total_wall_clock_s"]
    elif total is not None:
        scoring.write_atomic(
            RESULTS / "seeds_wall.json",
            scoring.to_json({"total_wall_clock_s": total, "jobs": args.jobs, "seeds": args.seeds}),
        )
    md = seeds_markdown(rows, total, args.jobs)
    scoring.write_atomic(RESULTS / "seeds.md", md)
    shipped = args.ship if args.ship is not None else args.seeds[0]
    ship(shipped, args.runs)
    scoring.write_atomic(RESULTS / "README.md", readme(shipped, md))
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
