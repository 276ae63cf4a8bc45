"""``amr-gym conditions``: regenerate ``results/conditions.md`` and
``results/conditions/*`` (the calibration ensemble, the condition presets' distributions,
and P against lead on ``competition`` across the ensemble). ``--ensemble`` first
regenerates the ensemble file itself (a few minutes).
"""

from __future__ import annotations

import argparse
import sys

from amr_gym.cli import _options

NAME = "conditions"
HELP = (
    "Write results/conditions.md: the calibration ensemble, the condition presets and "
    "P/lead outcomes on competition across the ensemble."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the conditions report."""
    _options.add_out(parser, "results", "directory of conditions.md", checked=False)
    parser.add_argument(
        "--ensemble",
        action="store_true",
        help="regenerate amr_gym/plants/data/ensemble.json first",
    )
    _options.add_no_progress(parser, bars=True)


def run(args: argparse.Namespace) -> int:
    """Write the report (and the ensemble) and print the paths."""
    if args.ensemble:
        from amr_gym.plants.ensemble import load_ensemble
        from amr_gym.workflow import ensemble

        data = ensemble.generate(progress=not args.no_progress)
        print(f"wrote {ensemble.write(data)}: {len(data['members'])} members")
        load_ensemble.cache_clear()
    from amr_gym.workflow.conditions_report import write_report

    print(f"wrote {write_report(args.out, progress=not args.no_progress)}")
    return 0


if __name__ == "__main__":
    sys.exit(_options.standalone(sys.modules[__name__]))
