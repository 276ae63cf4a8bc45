"""``amr-gym evaluate``: score one controller over tracks and seeds."""

from __future__ import annotations

import argparse
import sys

from amr_gym.baselines.ppo import torch_threads
from amr_gym.bench import scoring
from amr_gym.bench.batched import evaluate_batched
from amr_gym.cli import UsageError, _checks, _options

NAME = "evaluate"
HELP = (
    "Run a controller for N episodes and write a table, and CSV and JSON under "
    "results/evaluate_<policy>/."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``amr-gym evaluate``."""
    parser.add_argument(
        "policy_arg",
        nargs="?",
        default=None,
        metavar="POLICY",
        help="the policy, as --policy (amr-gym evaluate ppo)",
    )
    parser.add_argument(
        "--policy",
        default=None,
        help="a built-in entry (P, lead, PID, LQG, PPO, feedforward, ...; in any case: ppo "
        "is PPO), "
        "'path/to/file.py:callable' or an SB3 model zip (default: lead)",
    )
    parser.add_argument(
        "--track",
        action="append",
        type=_checks.track_name,
        help="track name: competition, oval, straight or generated-<seed>; repeat for several "
        "(default: competition)",
    )
    parser.add_argument(
        "--episodes",
        type=_checks.positive_int,
        default=1,
        help="episodes per track, seeds 0..N-1 (default: 1)",
    )
    _options.add_plant(parser, None, "plant model (default: the env's)")
    parser.add_argument(
        "--laps", type=_checks.positive_int, default=1, help="laps per episode (default: 1)"
    )
    parser.add_argument("--start-offset-px", type=float, default=0.0)
    parser.add_argument(
        "--noise-px", type=float, default=0.0, help="std of the centroid measurement noise, px"
    )
    _options.add_out(
        parser, "results", "parent of the result set evaluate_<policy>/ (default: results)"
    )
    _options.add_timeout(parser, "a file or zip policy may run before it is killed")
    _options.add_unsafe_load(parser)
    _options.add_no_progress(parser)


def run(args: argparse.Namespace) -> int:
    """Evaluate and write the result set ``evaluate_<policy>/`` (``.csv`` and ``.json``).

    A file or zip policy runs in a process of its own (:mod:`amr_gym.bench.isolation`);
    its output is printed after the table, marked as the policy's.
    """
    from amr_gym.baselines.loader import (
        EntryError,
        builtin_entries,
        canonical_spec,
        entry_name,
        load_entry,
        split_spec,
    )
    from amr_gym.bench import isolation
    from amr_gym.bench.evaluation import PolicyError
    from amr_gym.utils.atomic import result_set

    if args.policy is not None and args.policy_arg is not None:
        raise UsageError(f"give the policy once: {args.policy_arg!r} or --policy {args.policy}")
    policy = args.policy or args.policy_arg or "lead"
    spec = canonical_spec(policy)  # built-in names in any case: ppo is PPO
    try:
        name = entry_name(spec)
    except EntryError as exc:
        raise UsageError(str(exc)) from exc
    env_kwargs = {
        "laps": args.laps,
        "start_offset_px": args.start_offset_px,
        "measurement_noise_px": args.noise_px,
    }
    if args.plant is not None:
        env_kwargs["plant"] = args.plant
    tracks = args.track or ["competition"]
    _, bare = split_spec(spec)
    if bare not in builtin_entries() and not (bare.endswith(".zip") or ":" in bare):
        try:
            load_entry(spec)  # raises the error that names the allowed specs
        except EntryError as exc:
            raise UsageError(str(exc)) from exc
    if bare in builtin_entries():
        try:
            with torch_threads(1):  # a small policy: one thread is fastest
                rows = evaluate_batched(
                    load_entry(spec).controller,
                    tracks=tracks,
                    seeds=range(args.episodes),
                    name=name,
                    env_kwargs=env_kwargs,
                    progress=not args.no_progress,
                )
        except (EntryError, PolicyError) as exc:
            raise SystemExit(f"error: {exc}") from exc
    else:
        rows = _isolated(spec, tracks, args, env_kwargs, isolation)
    summary = scoring.aggregate(rows)
    print(format_table(rows))
    print("mean: " + ", ".join(f"{k}={v:.4g}" for k, v in summary.items()))
    stem = f"evaluate_{_slug(name)}"
    with result_set(args.out / stem) as rs:
        csv_path = rs.write_text(f"{stem}.csv", scoring.to_csv(rows, scoring.EPISODE_COLUMNS))
        json_path = rs.write_text(
            f"{stem}.json",
            scoring.to_json({"episodes": rows, "mean": summary, "env_kwargs": env_kwargs}),
        )
    print(f"wrote {csv_path} and {json_path}")
    return 0


def _isolated(spec, tracks, args, env_kwargs, isolation) -> list:
    from tqdm.auto import tqdm

    episodes = [(t, s) for t in tracks for s in range(args.episodes)]
    bar = tqdm(
        total=len(episodes), desc=f"evaluate {spec}", unit="episode", disable=args.no_progress
    )
    with bar:
        outcome = isolation.run_isolated(
            spec,
            episodes,
            env_kwargs=env_kwargs,
            timeout_s=args.timeout or isolation.DEFAULT_TIMEOUT_S,
            unsafe_load=args.unsafe_load,
            tick=lambda: bar.update(1),
        )
    _print_output(outcome.name, outcome.stdout + outcome.stderr)
    if outcome.error is not None:
        raise SystemExit(f"error: {outcome.error}")
    return outcome.rows


def _print_output(name: str, text: str) -> None:
    """A policy's captured output on stderr, each line marked as its own."""
    if text.strip():
        print(f"output of {name} (captured):", file=sys.stderr)
        for line in text.rstrip().splitlines():
            print(f"  {name}> {line}", file=sys.stderr)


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
