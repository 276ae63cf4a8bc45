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


def run(args: argparse.Namespace) -> int:
    """Run the leaderboard; exit status 1 if an entry failed (the others are written)."""
    from amr_gym.baselines.loader import EntryError
    from amr_gym.bench.leaderboard import DEFAULT_ENTRIES, check_names, markdown
    from amr_gym.bench.leaderboard import run as run_leaderboard
    from amr_gym.bench.protocol import protocol_by_name
    from amr_gym.cli.evaluate import _print_output

    if args.protocol == "v2":
        if args.scale != 1.0:
            raise UsageError("--scale needs --protocol v3")
        return _run_v2(args)
    if args.protocol == "v3":
        return _run_tiered(args)
    if args.tiers is not None:
        raise UsageError("--tiers needs --protocol v2 or v3")
    if args.scale != 1.0:
        raise UsageError("--scale needs --protocol v3")
    specs = ([] if args.no_builtins else _builtins(DEFAULT_ENTRIES)) + list(args.entries)
    if not specs:
        raise UsageError("no entries: give some, or drop --no-builtins")
    try:
        check_names(specs)
    except (EntryError, ValueError) as exc:
        raise UsageError(str(exc)) from exc
    if args.ray is not None:
        from amr_gym.utils.engine import check_address

        try:
            check_address(args.ray)
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
    protocol = protocol_by_name(args.protocol, args.plant)
    extra = _ppo_seed_section() if args.protocol == "default" else []
    from amr_gym.utils.engine import EngineError

    try:
        result = run_leaderboard(
            specs,
            protocol,
            args.out,
            progress=not args.no_progress,
            extra_sections=extra,
            timeout_s=args.timeout,
            unsafe_load=args.unsafe_load,
            ray_address=args.ray,
        )
    except EngineError as exc:
        raise UsageError(str(exc)) from exc
    print(markdown(result))
    print("wrote " + ", ".join(str(p) for p in result.files))
    for name, text in result.outputs.items():
        _print_output(name, text)
    for failure in result.failures:
        print(f"error: {failure.message}", file=sys.stderr)
    return 1 if result.failures else 0


def _run_v2(args: argparse.Namespace) -> int:
    """``--protocol v2``: every entry on every tier (:mod:`amr_gym.bench.leaderboard_v2`)."""
    from amr_gym.baselines.loader import EntryError
    from amr_gym.bench.leaderboard import check_names
    from amr_gym.bench.leaderboard_v2 import V2_ENTRIES
    from amr_gym.bench.leaderboard_v2 import run as run_v2
    from amr_gym.bench.protocol_v2 import TIERS, check_tiers
    from amr_gym.cli.evaluate import _print_output

    if args.plant not in (None, "kinematic"):
        raise UsageError(f"--protocol v2 runs on the kinematic plant, got --plant {args.plant}")
    if args.ray is not None:
        from amr_gym.utils.engine import check_address

        try:
            check_address(args.ray)
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
    specs = ([] if args.no_builtins else _builtins(V2_ENTRIES)) + list(args.entries)
    if not specs:
        raise UsageError("no entries: give some, or drop --no-builtins")
    try:
        check_names(specs)
        tiers = check_tiers(args.tiers) if args.tiers is not None else tuple(TIERS)
    except (EntryError, ValueError) as exc:
        raise UsageError(str(exc)) from exc
    from amr_gym.utils.engine import EngineError

    try:
        result = run_v2(
            specs,
            tiers,
            args.out,
            progress=not args.no_progress,
            timeout_s=args.timeout,
            unsafe_load=args.unsafe_load,
            ray_address=args.ray,
        )
    except EngineError as exc:
        raise UsageError(str(exc)) from exc
    readme = next((p for p in result.files if p.name == "README.md"), None)
    if readme is not None:
        print(readme.read_text(encoding="utf-8"))
    print(f"wrote {len(result.files)} files to {Path(args.out) / 'leaderboard_v2'}")
    for name, text in result.outputs.items():
        _print_output(name, text)
    for failure in result.failures:
        print(f"error: {failure.message}", file=sys.stderr)
    return 1 if result.failures else 0


def _run_tiered(args: argparse.Namespace) -> int:
    """A protocol given as data (``--protocol v3``): :mod:`amr_gym.bench.runner`."""
    from amr_gym.baselines.loader import EntryError
    from amr_gym.bench.leaderboard import check_names
    from amr_gym.bench.protocols import protocol_by_name
    from amr_gym.bench.runner import run as run_protocol
    from amr_gym.cli.evaluate import _print_output

    protocol = protocol_by_name(args.protocol)
    if args.plant not in (None, "kinematic"):
        raise UsageError(
            f"--protocol {args.protocol} runs on the kinematic plant, got --plant {args.plant}"
        )
    if args.ray is not None:
        raise UsageError(f"--ray does not run --protocol {args.protocol} yet: drop --ray")
    if not 0.0 < args.scale <= 1.0:
        raise UsageError(f"--scale must be in (0, 1], got {args.scale:g}")
    specs = ([] if args.no_builtins else _builtins(tuple(protocol.entries))) + list(args.entries)
    if not specs:
        raise UsageError("no entries: give some, or drop --no-builtins")
    try:
        check_names(specs)
        tiers = protocol.check_tiers(args.tiers)
    except (EntryError, ValueError) as exc:
        raise UsageError(str(exc)) from exc
    result = run_protocol(
        protocol,
        specs,
        tiers,
        args.out,
        scale=args.scale,
        progress=not args.no_progress,
        timeout_s=args.timeout,
        unsafe_load=args.unsafe_load,
    )
    readme = next((p for p in result.files if p.name == "README.md"), None)
    if readme is not None:
        print(readme.read_text(encoding="utf-8"))
    print(f"wrote {len(result.files)} files to {Path(args.out) / protocol.result_set}")
    for name, text in result.outputs.items():
        _print_output(name, text)
    for failure in result.failures:
        print(f"error: {failure.message}", file=sys.stderr)
    return 1 if result.failures else 0
