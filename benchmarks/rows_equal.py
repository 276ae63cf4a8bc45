"""Whether every episode row of a (reduced) leaderboard run equals the committed result
set's row of the same task: ``python benchmarks/rows_equal.py RUN_DIR [COMMITTED_DIR]``
(default ``results/leaderboard_v3``). A task is (policy, tier, conditions, shift,
shift size, member, track, seed); every column is compared as text. Prints the counts
and the first differences; exit status 1 if a row differs or is missing.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

KEY = ("policy", "tier", "conditions", "shift", "shift_size", "member", "track", "seed")


def rows(path: Path) -> dict[tuple, dict[str, str]]:
    """The rows of ``path/episodes.csv`` by task."""
    with (path / "episodes.csv").open(encoding="utf-8", newline="") as f:
        return {tuple(r[k] for k in KEY): r for r in csv.DictReader(f)}


def main(argv: list[str]) -> int:
    """Compare the two sets; the exit status."""
    run = Path(argv[0])
    committed = Path(argv[1]) if len(argv) > 1 else Path("results/leaderboard_v3")
    mine, theirs = rows(run), rows(committed)
    missing = [k for k in mine if k not in theirs]
    differ = [k for k in mine if k in theirs and mine[k] != theirs[k]]
    print(
        f"{len(mine)} rows in {run}; {len(mine) - len(missing) - len(differ)} equal to "
        f"{committed}'s, {len(differ)} differ, {len(missing)} not there"
    )
    for k in differ[:5]:
        cols = [c for c in mine[k] if mine[k][c] != theirs[k].get(c)]
        print("differs:", k, {c: (mine[k][c], theirs[k].get(c)) for c in cols})
    return 1 if differ or missing else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
