"""Milliseconds per generated track of every family, against today's ``generated-<seed>``
generator, measured in the same run; prints a Markdown table.

Run: ``python benchmarks/bench_tracks.py [--seeds N]``.

Each family's figure is the mean over seeds ``0 .. N-1`` of :func:`family_track` (which
includes the validity check and any redraws); no cache is involved (``make_track``'s cache
is bypassed). The ratio column is what to compare across machines.
"""

from __future__ import annotations

import argparse
import time

from amr_gym.world.families import family_track
from amr_gym.world.tracks import FAMILIES, generate_track


def ms_per_track(make, seeds: int) -> float:
    """Mean milliseconds of ``make(seed)`` over ``seeds`` seeds."""
    start = time.perf_counter()
    for seed in range(seeds):
        make(seed)
    return 1e3 * (time.perf_counter() - start) / seeds


def main() -> None:
    """Time every family and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100)
    args = parser.parse_args()
    family_track(FAMILIES[0], 0)  # warm-up: imports, first calls
    ref = ms_per_track(generate_track, args.seeds)
    print("| track | ms / track | ratio to generated-<seed> |")
    print("|---|---|---|")
    print(f"| generated-<seed> | {ref:.1f} | 1.00 |")
    for family in FAMILIES:
        ms = ms_per_track(lambda s, f=family: family_track(f, s), args.seeds)
        print(f"| {family}-<seed> | {ms:.1f} | {ms / ref:.2f} |")


if __name__ == "__main__":
    main()
