"""``amr-gym leaderboard``: every entry through the evaluation protocol."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from amr_gym.cli import UsageError, _checks, _options

NAME = "leaderboard"
HELP = (
    "Score P, lead, PID, PPO and any user policy (file.py:callable or an SB3 zip) on "
    "the held-out tracks; write results/leaderboard/ (leaderboard.md, .csv, .png)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``amr-gym leaderboard``."""
    _options.add_entries(parser)
    parser.add_argument(
        "--protocol",
        default="default",
        choices=("default", "tiny", "v2", "v3"),
        help="default: 9 held-out tracks x 5 seeds; tiny: 2 x 1 (tests); v2: the five tiers "
        "of protocol v2 (held-out tracks, held-out families, randomised robots, shifted "
        "dynamics, the paper's experiment), written to results/leaderboard_v2/; v3: v2's "
        "tiers on AMRTrack-v1, a world per task, tasks screened by the privileged "
        "reference, written to results/leaderboard_v3/",
    )
    parser.add_argument(
        "--tiers",
        default=None,
        help="with --protocol v2 or v3: the tiers to run, e.g. 'a,b' (default: a,b,c,d,e)",
    )
    parser.add_argument(
        "--scale",
        type=_checks.positive_float,
        default=1.0,
        help="with --protocol v3: keep this fraction (0 < scale <= 1) of every block's tasks "
        "per track family (a reduced run; default: 1, the protocol)",
    )
    parser.add_argument(
        "--no-builtins",
        action="store_true",
        help="score only the given entries, not P, lead, PID and PPO",
    )
    _options.add_out(parser, "results", "parent of the result set leaderboard/ (default: results)")
    _options.add_no_progress(parser)
    _options.add_plant(
        parser, None, "the plant the protocol runs on (default: the env's default plant)"
    )
    _options.add_timeout(
        parser, "one file or zip entry may run before it is killed and reported dead"
    )
    _options.add_unsafe_load(parser)
    _options.add_ray(parser)
    _options.add_workers(parser)


def _ppo_seed_section() -> list[str]:
    """The shipped PPO's training seeds (``results/ppo/seeds.md`` of the checkout, written
    by ``python -m amr_gym.train.seeds``), where there is one.
    """
    import amr_gym

    path = Path(amr_gym.__file__).resolve().parents[1] / "results" / "ppo" / "seeds.md"
    return [path.read_text(encoding="utf-8")] if path.exists() else []


def _builtins(entries: tuple[str, ...]) -> list[str]:
    """The built-in ``entries`` that can run here: without the ``train`` extra the
    learned ones are skipped, with one line that says so (before anything runs).
    """
    from amr_gym.baselines.loader import LEARNED_ENTRIES, train_extra_missing

    learned = [e for e in entries if e in LEARNED_ENTRIES]
    why = train_extra_missing() if learned else None
    if why is None:
        return list(entries)
    print(
        f"skipping the learned entries {', '.join(learned)}: they need the 'train' extra "
        f"(pip install 'amr-gym[train]'; {why})",
        file=sys.stderr,
    )
    return [e for e in entries if e not in LEARNED_ENTRIES]


def _check(args: argparse.Namespace, protocol) -> None:
    """The options that do not go with ``protocol`` (a usage error naming them)."""
    v1 = protocol.report == "v1"
    if args.tiers is not None and v1:
        raise UsageError("--tiers needs --protocol v2 or v3")
    if args.scale != 1.0 and protocol.name != "v3":
        raise UsageError("--scale needs --protocol v3")
    if not v1 and args.plant not in (None, "kinematic"):
        raise UsageError(
            f"--protocol {protocol.name} runs on the kinematic plant, got --plant {args.plant}"
        )
    if args.ray is not None and args.workers != 1:
        raise UsageError(f"--ray and --workers {args.workers}: choose one (drop --workers)")
    if args.ray is not None:
        from amr_gym.utils.engine import check_address

        try:
            check_address(args.ray)
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
    if not 0.0 < args.scale <= 1.0:
        raise UsageError(f"--scale must be in (0, 1], got {args.scale:g}")


def run(args: argparse.Namespace) -> int:
    """Run the leaderboard of ``--protocol`` (:func:`amr_gym.bench.runner.run`); exit
    status 1 if an entry failed (the others are written).
    """
    from amr_gym.baselines.loader import EntryError
    from amr_gym.bench.leaderboard import check_names, markdown, v1_result
    from amr_gym.bench.protocol_v2 import check_tiers as v2_tiers
    from amr_gym.bench.protocols import protocol_by_name
    from amr_gym.bench.runner import run as run_protocol
    from amr_gym.cli.evaluate import _print_output
    from amr_gym.utils.engine import EngineError

    v1 = args.protocol in ("default", "tiny")
    protocol = protocol_by_name(args.protocol, args.plant if v1 else None)
    _check(args, protocol)
    specs = ([] if args.no_builtins else _builtins(tuple(protocol.entries))) + list(args.entries)
    if not specs:
        raise UsageError("no entries: give some, or drop --no-builtins")
    try:
        check_names(specs)
        if args.protocol == "v2" and args.tiers is not None:
            v2_tiers(args.tiers)
        tiers = protocol.check_tiers(args.tiers)
    except (EntryError, ValueError) as exc:
        raise UsageError(str(exc)) from exc
    try:
        result = run_protocol(
            protocol,
            specs,
            tiers,
            args.out,
            scale=args.scale,
            progress=not args.no_progress,
            timeout_s=args.timeout,
            unsafe_load=args.unsafe_load,
            ray_address=args.ray,
            workers=args.workers,
            extra_sections=_ppo_seed_section() if args.protocol == "default" else (),
        )
    except EngineError as exc:
        raise UsageError(str(exc)) from exc
    if v1:
        print(markdown(v1_result(result), result.extra_sections))
        print("wrote " + ", ".join(str(p) for p in result.files))
    else:
        readme = next((p for p in result.files if p.name == "README.md"), None)
        if readme is not None:
            print(readme.read_text(encoding="utf-8"))
        print(f"wrote {len(result.files)} files to {Path(args.out) / protocol.result_set}")
    for name, text in result.outputs.items():
        _print_output(name, text)
    for failure in result.failures:
        print(f"error: {failure.message}", file=sys.stderr)
    return 1 if result.failures else 0
