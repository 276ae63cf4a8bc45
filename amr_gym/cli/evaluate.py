"""``amr-gym evaluate``: score one controller over tracks and seeds."""

from __future__ import annotations

import argparse
from pathlib import Path

from amr_gym.bench import scoring
from amr_gym.bench.evaluation import evaluate

NAME = "evaluate"
HELP = "Run a controller for N episodes and write a table, CSV and JSON under results/."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``amr-gym evaluate``."""
    parser.add_argument(
        "--policy",
        default="lead",
        help="a built-in entry (P, lead, PID, LQG, PPO, feedforward; p is P), "
        "'path/to/file.py:callable' or an SB3 model zip (default: lead)",
    )
    parser.add_argument(
        "--track", action="append", help="track name; repeat for several (default: competition)"
    )
    parser.add_argument(
        "--episodes", type=int, default=1, help="episodes per track, seeds 0..N-1 (default: 1)"
    )
    parser.add_argument("--plant", default=None, help="plant model (default: the env's)")
    parser.add_argument("--laps", type=int, default=1)
    parser.add_argument("--start-offset-px", type=float, default=0.0)
    parser.add_argument(
        "--noise-px", type=float, default=0.0, help="std of the centroid measurement noise, px"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        help="directory of the CSV and JSON files (default: results)",
    )


def run(args: argparse.Namespace) -> int:
    """Evaluate and write ``evaluate_<policy>.csv`` and ``.json``."""
    from amr_gym.baselines.loader import EntryError, load_entry

    spec = "P" if args.policy == "p" else args.policy
    try:
        entry = load_entry(spec)
    except EntryError as exc:
        raise SystemExit(str(exc)) from exc
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    env_kwargs = {
        "laps": args.laps,
        "start_offset_px": args.start_offset_px,
        "measurement_noise_px": args.noise_px,
    }
    if args.plant is not None:
        env_kwargs["plant"] = args.plant
    rows = evaluate(
        entry.controller,
        tracks=args.track or ["competition"],
        seeds=range(args.episodes),
        name=entry.name,
        env_kwargs=env_kwargs,
        progress=True,
    )
    summary = scoring.aggregate(rows)
    print(format_table(rows))
    print("mean: " + ", ".join(f"{k}={v:.4g}" for k, v in summary.items()))
    stem = args.out / f"evaluate_{_slug(entry.name)}"
    scoring.write_atomic(stem.with_suffix(".csv"), scoring.to_csv(rows, scoring.EPISODE_COLUMNS))
    scoring.write_atomic(
        stem.with_suffix(".json"),
        scoring.to_json({"episodes": rows, "mean": summary, "env_kwargs": env_kwargs}),
    )
    print(f"wrote {stem}.csv and {stem}.json")
    return 0


def format_table(rows) -> str:
    """A fixed-width text table of episode rows."""
    cols = (
        "track",
        "seed",
        "end",
        "completion",
        "lap_time_s",
        "rms_error_px",
        "max_error_px",
        "rms_dv",
        "smoothness_dv",
    )
    lines = ["  ".join(f"{c:>13}" for c in cols)]
    for row in rows:
        cells = []
        for c in cols:
            v = row[c]
            cells.append(f"{v:>13.4g}" if isinstance(v, float) else f"{v!s:>13}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def _slug(name: str) -> str:
    """A file-name-safe version of an entry's name."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
