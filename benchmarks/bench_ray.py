"""The Ray path's costs, in one run: the leaderboard with ``--ray`` on a local Ray
instance against the local run, per-task times (and from them the scaling on N nodes),
and the 16-trial sweep; writes its two sections of ``results/benchmarks.md``.

Run: ``python benchmarks/bench_ray.py [--sweep] [--runs runs/sweep]``.

Leaderboard: the default entries (P, lead, PID, PPO) and a user's entry file (isolated,
scalar loop) on the default protocol, each run writing its result set. The local run is
timed after a warm-up (numba's compilation not timed); the Ray run is timed cold (Ray
started by the command, fresh workers: what ``amr-gym leaderboard --ray`` costs on one
machine) and warm (a second run on the same Ray instance: workers that already imported
amr-gym, as a long-running driver on a cluster has; best of two runs, like the local
time). The result sets are compared byte for byte. Then the
jobs alone, each timed inside its task, give the work and the longest task.

Sweep: ``--sweep`` runs ``python -m amr_gym.train.sweep --trials 16 --max-steps 300000
--eval-every 40000 --out results/sweep`` first; the section reads ``results/sweep/`` (and
the trials' ``eval.csv`` under ``--runs``) either way.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _sections import markers, write_section  # noqa: E402

from amr_gym.bench import leaderboard, remote  # noqa: E402
from amr_gym.bench.protocol import default_protocol, tiny_protocol  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
POLICY = """import numpy as np

def policy(obs):
    return np.array([0.01 * (float(obs[0]) - 160.0)], dtype=np.float32)
"""


def timed_job(job):
    """One leaderboard job, timed inside its task (seconds, result)."""
    start = time.perf_counter()
    result = remote.score_job(job, leaderboard.run_entry)
    return time.perf_counter() - start, result


def _best_of(n: int, run) -> float:
    """The shortest wall-clock of ``n`` calls of ``run``, seconds."""
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def bench_leaderboard(tmp: Path) -> str:
    """Time the local and Ray leaderboards; the section's text."""
    import ray

    from amr_gym.utils import engine

    entry = tmp / "mine.py"
    entry.write_text(POLICY)
    specs = [*leaderboard.DEFAULT_ENTRIES, f"{entry}:policy"]
    protocol = default_protocol()
    leaderboard.run(specs, tiny_protocol(), None, progress=False)  # warm-up
    t_local = _best_of(2, lambda: leaderboard.run(specs, protocol, tmp / "local", progress=False))
    t0 = time.perf_counter()
    leaderboard.run(specs, protocol, tmp / "cold", progress=False, ray_address="local")
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    t_init = time.perf_counter() - t0
    try:
        leaderboard.run(specs, tiny_protocol(), None, progress=False, ray_address="local")
        t_warm = _best_of(
            2,
            lambda: leaderboard.run(
                specs, protocol, tmp / "warm", progress=False, ray_address="local"
            ),
        )
        jobs = remote.jobs(specs, protocol)
        t0 = time.perf_counter()
        timings = engine.ray_map(timed_job, jobs)
        t_jobs = time.perf_counter() - t0
    finally:
        ray.shutdown()
    local = _files(tmp / "local" / "leaderboard")
    same = local == _files(tmp / "cold" / "leaderboard") == _files(tmp / "warm" / "leaderboard")
    per = [
        (job["spec"].rsplit("/", 1)[-1], len(job["protocol"].episodes), t)
        for job, (t, _) in zip(jobs, timings, strict=True)
    ]
    work = sum(t for _, _, t in per)
    longest = max(t for _, _, t in per)
    cores = os.cpu_count()
    by_entry: dict[str, list[float]] = {}
    for name, _, t in per:
        by_entry.setdefault(name, []).append(t)
    lines = [
        "## The leaderboard on Ray (`benchmarks/bench_ray.py`)",
        "",
        f"Same run; entries {', '.join(leaderboard.DEFAULT_ENTRIES)} and a user's file "
        f"entry, default protocol ({len(protocol.episodes)} episodes each), result set "
        f"written; {len(jobs)} Ray tasks (a built-in: one task of all its episodes, "
        f"batched; the file entry: one task per track); load average at the end "
        f"{os.getloadavg()[0]:.1f} on {cores} cores (shared with other work: pessimistic).",
        "",
        "| run | wall s | / local | target |",
        "|---|---|---|---|",
        f"| local (in process, best of 2) | {t_local:.2f} | 1.00 | |",
        f"| `--ray`, cold (starts Ray, fresh workers) | {t_cold:.2f} | {t_cold / t_local:.2f} | |",
        f"| `--ray`, warm (Ray running, workers warm; best of 2) | {t_warm:.2f} | "
        f"{t_warm / t_local:.2f} | <= 1.3 x: {'met' if t_warm / t_local <= 1.3 else 'NOT met'} |",
        "",
        f"Result sets (every file, PNG included): "
        f"{'byte-identical' if same else 'DIFFERENT'} across the three runs. "
        f"`ray.init` on this machine: {t_init:.1f} s (part of the cold run).",
        "",
        "Per task (timed inside the task, warm workers): "
        + "; ".join(
            f"{name}: {len(ts)} x {sum(ts) / len(ts):.2f} s" for name, ts in by_entry.items()
        )
        + f". Work {work:.1f} s, longest task {longest:.2f} s, the jobs alone "
        f"{t_jobs:.2f} s wall on {cores} cores.",
        "",
        f"Scaling on paper: on N nodes of c cores a run takes about max({work:.1f} s / (N c), "
        f"{longest:.2f} s) plus the driver's share (scoring summary, files: local wall minus "
        "its episodes) and one round trip per task; the longest task (a batched built-in of "
        "all its episodes) bounds it, so more nodes pay once a protocol has more episodes "
        "(protocol v2's tiers) or more entries than cores; chunking a built-in's episodes "
        "would lower that bound at the price of smaller batches.",
    ]
    return "\n".join(lines)


def _eval_rows(runs: Path, trial: str) -> list[dict[str, float]]:
    path = runs / "trials" / trial / "eval.csv"
    if not path.exists():
        return []
    with path.open(encoding="utf-8") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def sweep_section(out: Path, runs: Path) -> str:
    """The section on the sweep, from ``out`` (``sweep.json``, ``trials.csv``)."""
    from amr_gym.train import sweep
    from amr_gym.train.ppo import load_config

    record = json.loads((out / "sweep.json").read_text())
    with (out / "trials.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    base = load_config()
    shipped = next(
        (
            r
            for r in rows
            if all(abs(float(r[k]) - float(sweep._get(base, k))) < 1e-9 for k in sweep.SPACE)
        ),
        None,
    )
    best = rows[0]
    lines = [
        "## A 16-trial PPO sweep (`python -m train.sweep`, `benchmarks/bench_ray.py --sweep`)",
        "",
        f"{record['trials']} trials (Optuna TPE, the shipped config first; ASHA on the "
        f"validation score, grace {record['eval_every']} steps, reduction factor "
        f"{record['reduction_factor']}, at most {record['max_steps']} steps a trial, "
        f"{record['concurrent']} at a time, one CPU each, native vector env): "
        f"{record['wall_s'] / 60:.1f} min wall on {record['cpus']} cores "
        f"(target <= 30 min: {'met' if record['wall_s'] <= 1800 else 'NOT met'}), "
        f"{record['steps_run']} environment steps in all. Load average "
        f"{record['load_before'][0]:.1f} before, {record['load_after'][0]:.1f} after (other "
        "sessions share the cores, so the time is pessimistic).",
        "",
        "| trial | validation score (100 x laps - RMS px) | laps | RMS error, px | steps run |",
        "|---|---|---|---|---|",
    ]
    for label, r in (("best", best), ("shipped config", shipped)):
        if r is not None:
            lines.append(
                f"| {label} ({r['trial']}) | {float(r['score']):.2f} | "
                f"{float(r['completed']):.2f} | {float(r['rms_error_px']):.2f} | "
                f"{r['timesteps']} |"
            )
    if shipped is not None:
        a, b = _eval_rows(runs, best["trial"]), _eval_rows(runs, shipped["trial"])
        common = sorted({r["timesteps"] for r in a} & {r["timesteps"] for r in b})
        if common:
            t = common[-1]
            sa = next(sweep.score(r) for r in a if r["timesteps"] == t)
            sb = next(sweep.score(r) for r in b if r["timesteps"] == t)
            lines += [
                "",
                f"At the same budget ({int(t)} steps, the last validation both reached): best "
                f"{sa:.2f}, shipped {sb:.2f}: the sweep's config is "
                f"{'at least as good' if sa >= sb else 'WORSE'} on validation.",
            ]
    lines += ["", "Best config: `results/sweep/best_config.json`."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks, print and write the sections."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks.md")
    parser.add_argument("--sweep", action="store_true", help="run the 16-trial sweep first")
    parser.add_argument("--no-leaderboard", action="store_true")
    parser.add_argument("--runs", type=Path, default=Path("runs/sweep"))
    args = parser.parse_args(argv)
    sweep_out = ROOT / "results" / "sweep"
    if args.sweep:
        from amr_gym.train import sweep

        sweep.main(
            ["--trials", "16", "--max-steps", "300000", "--eval-every", "40000"]
            + ["--out", str(sweep_out), "--runs", str(args.runs)]
        )
    if not args.no_leaderboard:
        with tempfile.TemporaryDirectory() as tmp:
            name = "bench_ray_leaderboard"
            begin, end = markers(name)
            text = "\n".join([begin, bench_leaderboard(Path(tmp)), end])
            print(text)
            write_section(args.out, name, text)
    if (sweep_out / "sweep.json").exists():
        name = "bench_ray_sweep"
        begin, end = markers(name)
        text = "\n".join([begin, sweep_section(sweep_out, args.runs), end])
        print(text)
        write_section(args.out, name, text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
