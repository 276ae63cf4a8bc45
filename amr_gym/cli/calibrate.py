"""``python -m amr_gym.cli.calibrate``: regenerate ``results/calibration.md`` and
``results/calibration/*.png`` (the fit of the kinematic plant to the paper's ``G_ol``, its
physical parameters, and P against lead on the kinematic plant).
"""

from __future__ import annotations

import argparse
import sys

from amr_gym.cli import _options

NAME = "calibrate"
HELP = (
    "Fit the kinematic plant to the identified G_ol and write results/calibration.md "
    "with Bode, lap and step figures."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the calibration report."""
    _options.add_out(
        parser, "results", "directory of calibration.md (default: results)", checked=False
    )
    parser.add_argument(
        "--no-closed-loop",
        action="store_true",
        help="skip the lap and step simulations (fit and Bode only)",
    )


def run(args: argparse.Namespace) -> int:
    """Write the report and print its path."""
    from amr_gym.workflow.calibration_report import write_report

    path = write_report(args.out, closed_loop=not args.no_closed_loop)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(_options.standalone(sys.modules[__name__]))
