"""One leaderboard runner for every protocol given as data
(:class:`~amr_gym.bench.protocols.TieredProtocol`): screen the tasks with the privileged
reference, run every entry on every block, write the result set.

Each entry runs each block through :func:`amr_gym.bench.leaderboard.run_entry` (batched
in the native vector env where :func:`amr_gym.bench.batched.can_batch` allows, the scalar
loop otherwise), as v2 does (the same helpers, :mod:`amr_gym.bench.leaderboard_v2`): a
user's entry runs in a process of its own, an image entry gets ``obs_mode="image"``, an
entry that fails is reported with its message and the others are written. Every row
records the env, package and protocol versions, the tier, task, conditions, shift, the
entry's family, and ``world``: the digest of the task's world
(:func:`~amr_gym.bench.protocols.world_digest`).

The result set ``out_dir/<protocol.result_set>/`` (README, tier tables, figures,
``episodes.csv``, ``feasibility.csv``) is written all or nothing
(:func:`amr_gym.utils.atomic.result_set`); its text is :mod:`amr_gym.bench.report`'s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from amr_gym.bench import scoring
from amr_gym.bench.leaderboard import Failure
from amr_gym.bench.leaderboard_v2 import EPISODE_FILE_COLUMNS as V2_COLUMNS
from amr_gym.bench.protocols import TieredProtocol

#: Columns of ``episodes.csv``: v2's and the world digest.
EPISODE_FILE_COLUMNS: tuple[str, ...] = V2_COLUMNS + ("world",)
#: Columns of ``feasibility.csv``: every drawn task and what became of it.
FEASIBILITY_COLUMNS: tuple[str, ...] = (
    "tier",
    "block",
    "conditions",
    "track",
    "seed",
    "world",
    "completed",
    "completion",
    "rms_lateral_m",
    "replaced_by",
)


@dataclass
class RunResult:
    """Rows, screenings and failures of one run of a protocol."""

    protocol: TieredProtocol
    tiers: tuple[str, ...]
    scale: float = 1.0
    rows: list[dict[str, Any]] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    outputs: dict[str, str] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    #: tier -> the screening of each of its blocks (empty without a feasibility rule).
    screenings: dict[str, list[Any]] = field(default_factory=dict)
    feasibility_rows: list[dict[str, Any]] = field(default_factory=list)


def screen_blocks(protocol: TieredProtocol, tiers, scale: float, progress: bool = False):
    """Every block of ``tiers``, screened by the protocol's rule: ``(blocks, {tier:
    [Screening]}, feasibility rows)``; without a rule, the blocks as they are.
    """
    from amr_gym.bench import feasibility

    blocks: list = []
    screenings: dict[str, Any] = {}
    rows: list = []
    todo = [b for t in tiers for b in protocol.tier_blocks(t, scale=scale)]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), unit="block", desc=f"feasibility {protocol.name}")
    try:
        for block in todo:
            if protocol.feasibility is None:
                blocks.append(block)
                continue
            sc = feasibility.screen(block, protocol.feasibility)
            if sc.block is not None:
                blocks.append(sc.block)
            screenings.setdefault(block.tier, []).append(sc)
            replaced = dict(sc.replacements)
            for r in sc.drawn:
                new = replaced.get((r["track"], r["seed"]), "")
                rows.append(
                    {
                        "tier": block.tier,
                        "block": block.key(),
                        "conditions": block.labels.get("conditions", "nominal"),
                        **{k: r[k] for k in ("track", "seed", "world", "completed")},
                        "completion": r["completion"],
                        "rms_lateral_m": r["rms_lateral_m"],
                        "replaced_by": "dropped" if new is None else (new[1] if new else ""),
                    }
                )
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return blocks, screenings, rows


def run(
    protocol: TieredProtocol,
    specs: Sequence[str] | None = None,
    tiers: Sequence[str] | None = None,
    out_dir: str | Path | None = "results",
    *,
    scale: float = 1.0,
    progress: bool = True,
    isolate: bool = True,
    timeout_s: float | None = None,
    unsafe_load: bool = False,
    reps: int = 2000,
) -> RunResult:
    """Score every entry on every tier of ``protocol`` and write
    ``out_dir/<protocol.result_set>/`` (``out_dir=None``: write nothing).

    Args:
        protocol: the protocol (:func:`amr_gym.bench.protocols.protocol_by_name`).
        specs: the entries (None: the protocol's).
        tiers: tier names (None: every tier).
        out_dir: parent directory of the result set.
        scale: keep this fraction of each block's tasks (tests; 1 = the protocol).
        progress: show progress bars.
        isolate: run user entries in a process of their own.
        timeout_s: time limit of one isolated block.
        unsafe_load: load model zips with SB3's full loader, which runs code in the file.
        reps: bootstrap resamples of every interval.

    Raises:
        ValueError: an unknown tier, a bad scale, two entries of one name.
    """
    from amr_gym.baselines.loader import EntryError, builtin_entries, split_spec
    from amr_gym.bench.evaluation import PolicyError
    from amr_gym.bench.leaderboard import check_names
    from amr_gym.bench.leaderboard_v2 import _run_builtin, _run_isolated

    specs = list(protocol.entries if specs is None else specs)
    tiers = protocol.check_tiers(tiers)
    names = check_names(specs)
    result = RunResult(protocol, tiers, scale)
    start = time.perf_counter()
    blocks, result.screenings, result.feasibility_rows = screen_blocks(
        protocol, tiers, scale, progress
    )
    result.seconds["feasibility"] = time.perf_counter() - start
    worlds = {}
    for sc in (s for tier in result.screenings.values() for s in tier if s.block is not None):
        worlds.update({(sc.block.key(), *k): w for k, w in sc.worlds.items()})
    per_entry = sum(len(b.episodes) for b in blocks)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=len(specs) * per_entry, unit="episode", desc=f"leaderboard {protocol.name}"
        )

    def tick() -> None:
        if bar is not None:
            bar.update(1)

    builtins = builtin_entries()
    try:
        for spec, name in zip(specs, names, strict=True):
            if bar is not None:
                bar.set_postfix_str(name, refresh=True)
            began, done = time.perf_counter(), bar.n if bar is not None else 0
            rows, error = None, None
            if isolate and split_spec(spec)[1] not in builtins:
                args = (timeout_s, unsafe_load, tick, name, result)
                rows, error = _run_isolated(spec, blocks, *args)
            else:
                try:
                    rows = _run_builtin(spec, blocks, unsafe_load, tick, name)
                except (EntryError, PolicyError) as exc:
                    error = str(exc)
            if error is None:
                _label(rows, blocks, worlds, protocol.family_of(name))
            result.seconds[name] = time.perf_counter() - began
            if error is not None:
                result.failures.append(Failure(spec, error))
                if bar is not None:
                    bar.update(done + per_entry - bar.n)
                    bar.write(f"leaderboard {protocol.name}: {error}")
                continue
            assert rows is not None  # no error: the entry's rows
            result.rows.extend(rows)
    finally:
        if bar is not None:
            bar.close()
    result.seconds["total"] = time.perf_counter() - start
    if out_dir is not None:
        result.files = write(result, Path(out_dir), reps=reps)
    return result


def _label(rows, blocks, worlds, family: str) -> None:
    """Give every row (in block order, as the runs return them) its family and world."""
    start = 0
    for block in blocks:
        key = block.key()
        for r in rows[start : start + len(block.episodes)]:
            r["family"] = family
            r["world"] = worlds.get((key, r["track"], int(r["seed"])), "")
        start += len(block.episodes)
    if start != len(rows):
        raise RuntimeError(f"{len(rows)} rows for {start} tasks")


def write(result: RunResult, out_dir: Path, *, reps: int = 2000) -> list[Path]:
    """Every file of the result set, published together as
    ``out_dir/<protocol.result_set>/``.
    """
    import matplotlib.pyplot as plt

    from amr_gym.bench import report
    from amr_gym.utils.atomic import result_set

    texts, figures = report.build(result, reps=reps)
    texts["episodes.csv"] = scoring.to_csv(result.rows, EPISODE_FILE_COLUMNS)
    if result.feasibility_rows:
        texts["feasibility.csv"] = scoring.to_csv(result.feasibility_rows, FEASIBILITY_COLUMNS)
    try:
        with result_set(Path(out_dir) / result.protocol.result_set) as rs:
            files = [rs.write_text(n, t) for n, t in texts.items()]
            files += [rs.save_figure(n, f, dpi=90, bbox_inches="tight") for n, f in figures.items()]
    finally:
        for fig in figures.values():
            plt.close(fig)
    return files


def load_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a result set's ``episodes.csv``, with its numbers as floats."""
    import csv

    with (Path(path) / "episodes.csv").open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for key in ("completed", "completion", "rms_error_px"):
            r[key] = float(r[key]) if r[key] != "" else math.nan
    return rows
