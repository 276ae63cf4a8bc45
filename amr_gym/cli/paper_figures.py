"""``amr-gym paper-figures``: regenerate the paper's figures and the reproduction table."""

from __future__ import annotations

import argparse

NAME = "paper-figures"
HELP = (
    "Regenerate the paper's Figs. 3-7, 11 and 12 and results/paper/README.md, the "
    "table of every number of the paper against ours."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options: ``--out`` and ``--plant``."""
    from amr_gym.workflow import paper_figures

    paper_figures.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Write the figures, numbers.json and README.md; print their paths."""
    from amr_gym.workflow import paper_figures

    for path in paper_figures.generate(args.out, args.plant):
        print(path)
    return 0
