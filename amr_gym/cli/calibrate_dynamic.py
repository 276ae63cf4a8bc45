"""``amr-gym calibrate-dynamic``: regenerate ``results/dynamic/README.md`` and
``results/dynamic/bode.png`` (the dynamic plant's linearisation against the paper's
``G_ol``, the fits, and P against lead on ``competition`` on this plant).
"""

from __future__ import annotations

import argparse
import sys

from amr_gym.cli import _options

NAME = "calibrate-dynamic"
HELP = (
    "Fit the dynamic (pymunk) plant's linearisation to the identified G_ol and write "
    "results/dynamic/README.md with a Bode overlay."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the dynamic calibration report."""
    _options.add_out(parser, "results", "directory of dynamic/ (default: results)", checked=False)


def run(args: argparse.Namespace) -> int:
    """Write the report and print its path."""
    from amr_gym.workflow.dynamic_report import write_report

    print(f"wrote {write_report(args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(_options.standalone(sys.modules[__name__]))
