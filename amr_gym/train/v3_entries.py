"""New entries into the committed protocol v3 leaderboard without running the others
again (issue 22 (d)).

``python -m train.v3_entries run PPO-hist PPO-residual --out results/learned/v3_rows``
runs only the named entries on the full protocol (screening included, so the tasks and
world digests are the committed ones) and writes one ``<entry>.csv`` per entry, all or
nothing, as each finishes. ``python -m train.v3_entries merge results/learned/v3_rows``
puts the committed ``results/leaderboard_v3/episodes.csv`` rows and the new ones together
in the protocol's entry order (:data:`~amr_gym.bench.protocol_v3_data.V3_ENTRIES`) and
renders the set again with :func:`amr_gym.bench.runner.rewrite` (no episode is run
again). The old entries' lines are copied byte for byte; :func:`merge` checks that.
``--replace NAME`` lets the new rows of an entry that already has rows (retrained weights)
take the place of its old rows; every other entry's lines stay byte for byte.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from amr_gym.utils.atomic import write_text

RESULT = Path("results") / "leaderboard_v3"


def entry_file(out: Path, name: str) -> Path:
    """Where :func:`run_entries` writes an entry's rows (``/`` in a name is ``_``)."""
    return out / f"{name.replace('/', '_')}.csv"


def run_entries(
    names: Sequence[str], out: Path, *, progress: bool = True, workers: int = 1
) -> list[Path]:
    """Run each entry of ``names`` on the full protocol v3 (one :func:`runner.run` each,
    on ``workers`` processes: the same rows as one) and write its rows to
    ``out/<name>.csv`` in the leaderboard's columns.

    Raises:
        RuntimeError: an entry failed (its message), or returned a row count other than
            the protocol's.
    """
    from amr_gym.bench import report, runner, scoring
    from amr_gym.bench.protocols import protocol_by_name

    protocol = protocol_by_name("v3")
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name in names:
        result = runner.run(protocol, [name], out_dir=None, progress=progress, workers=workers)
        if result.failures:
            raise RuntimeError(f"{name} failed: {result.failures[0]}")
        path = entry_file(out, name)
        write_text(path, scoring.to_csv(result.rows, report.EPISODE_COLUMNS))
        files.append(path)
    return files


def _lines(path: Path) -> tuple[str, list[str]]:
    text = path.read_text(encoding="utf-8").splitlines(keepends=True)
    return text[0], text[1:]


def combine(result: Path, rows_dir: Path, replace: Sequence[str] = ()) -> tuple[str, list[str]]:
    """The merged ``episodes.csv`` text of :func:`merge` (nothing written) and the
    committed lines it keeps (every entry's but the replaced ones', in their order).

    Raises:
        ValueError: as :func:`merge`, but for the rewrite.
    """
    from amr_gym.bench.protocol_v3_data import V3_ENTRIES

    header, old = _lines(result / "episodes.csv")
    by_entry: dict[str, list[str]] = {}
    for line in old:
        by_entry.setdefault(line.split(",", 1)[0], []).append(line)
    new: dict[str, list[str]] = {}
    for path in sorted(rows_dir.glob("*.csv")):
        h, lines = _lines(path)
        if h != header:
            raise ValueError(f"{path}: columns differ from {result / 'episodes.csv'}")
        names = {line.split(",", 1)[0] for line in lines}
        if len(names) != 1:
            raise ValueError(f"{path}: expected one entry's rows, got {sorted(names)}")
        (name,) = names
        if name not in V3_ENTRIES:
            raise ValueError(f"{name} is not in protocol v3's entries: {', '.join(V3_ENTRIES)}")
        if name in by_entry and name not in replace:
            raise ValueError(
                f"{name} already has rows in {result / 'episodes.csv'} (--replace {name} "
                "to put the new rows in their place)"
            )
        new[name] = lines
    for name in replace:
        if name not in new or name not in by_entry:
            side = "the new rows" if name not in new else result / "episodes.csv"
            raise ValueError(f"cannot replace {name}: {side} hold no rows of it")
        del by_entry[name]
    merged = {**by_entry, **new}
    missing = [n for n in V3_ENTRIES if n not in merged]
    if missing:
        raise ValueError(f"no rows for {', '.join(missing)}")
    kept = [line for line in old if line.split(",", 1)[0] in by_entry]
    return header + "".join(line for n in V3_ENTRIES for line in merged[n]), kept


def merge(
    rows_dir: Path,
    result: Path = RESULT,
    *,
    reps: int = 2000,
    replace: Sequence[str] = (),
) -> list[Path]:
    """Merge the committed rows of ``result`` with ``rows_dir``'s entries in the
    protocol's entry order and render the set again.

    Args:
        rows_dir: one ``<entry>.csv`` per new entry (:func:`run_entries`).
        result: the committed result set.
        reps: bootstrap resamples of the rewrite.
        replace: entries whose committed rows ``rows_dir``'s rows replace (each must have
            rows on both sides).

    Raises:
        ValueError: a header that differs from the committed one, an entry that is not in
            the protocol's entries, an entry in both that ``replace`` does not name, a
            name of ``replace`` without rows on both sides, an entry with no rows, or an
            old entry's lines changed by the rewrite.
    """
    from amr_gym.bench import runner
    from amr_gym.bench.protocols import protocol_by_name

    text, kept = combine(result, rows_dir, replace)
    write_text(result / "episodes.csv", text)
    files = runner.rewrite(protocol_by_name("v3"), result, reps=reps)
    names = {line.split(",", 1)[0] for line in kept}
    _, after = _lines(result / "episodes.csv")
    if [line for line in after if line.split(",", 1)[0] in names] != kept:
        raise ValueError("the rewrite changed the committed entries' rows")
    return files


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m train.v3_entries", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p_run = sub.add_parser("run", help="run new entries on protocol v3")
    p_run.add_argument("entries", nargs="+")
    p_run.add_argument("--out", type=Path, required=True)
    p_run.add_argument("--workers", type=int, default=1, help="processes (as the leaderboard's)")
    p_merge = sub.add_parser("merge", help="merge the new rows into results/leaderboard_v3")
    p_merge.add_argument("rows", type=Path)
    p_merge.add_argument("--result", type=Path, default=RESULT)
    p_merge.add_argument(
        "--replace",
        action="append",
        default=[],
        metavar="ENTRY",
        help="an entry whose committed rows the new rows replace (repeatable)",
    )
    args = parser.parse_args(argv)
    if args.command == "run":
        for path in run_entries(args.entries, args.out, workers=args.workers):
            print(path)
    else:
        for path in merge(args.rows, args.result, replace=args.replace):
            print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
