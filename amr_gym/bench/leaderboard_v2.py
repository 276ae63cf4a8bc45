"""The protocol v2 leaderboard: every entry on every tier of :mod:`amr_gym.bench.protocol_v2`.

Each entry runs each tier's blocks through :func:`amr_gym.bench.leaderboard.run_entry`
(batched in the native vector env where :func:`amr_gym.bench.batched.can_batch` allows,
the scalar loop otherwise, one log line per entry and block saying which and why); block
by block, every entry on a block before the next (they share its vector env), with one
progress bar per tier; a user's entry (a file or a zip) runs in a process of its own,
as in v1 (:mod:`amr_gym.bench.isolation`). An entry whose controller (or entry object) has
``obs_mode == "image"`` gets ``obs_mode="image"`` in its env keyword arguments (built-in
and in-process entries; an isolated entry is not loaded in this process, so it gets the
centroid). An entry that fails is reported with its message and the others are written.

Every episode row records the env, package and protocol versions, the calibration id, the
tier, track, seed and conditions (and the shift and its size in tier (d), the ensemble
member in tier (e)). The statistics, tables and figures are
:mod:`amr_gym.bench.leaderboard_v2_report`; the result set ``out_dir/leaderboard_v2/`` is
written all or nothing (:func:`amr_gym.utils.atomic.result_set`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from amr_gym.bench import scoring
from amr_gym.bench.leaderboard import Failure
from amr_gym.bench.protocol_v2 import (  # noqa: F401  (ENTRY_FAMILIES: re-exported)
    ENTRY_FAMILIES,
    TIERS,
    Block,
    check_tiers,
    family_of,
    tier_blocks,
)

_log = logging.getLogger(__name__)

#: The entries of ``amr-gym leaderboard --protocol v2`` (extend with the learned ones).
V2_ENTRIES: tuple[str, ...] = (
    "P",
    "lead",
    "PID",
    "LQG",
    "feedforward",
    "PPO",
    "PPO-DR",
    "RPPO",
    "PPO-CNN",
)

#: Columns of ``episodes.csv``.
EPISODE_FILE_COLUMNS: tuple[str, ...] = scoring.EPISODE_COLUMNS + (
    "source",
    "family",
    "env_id",
    "package_version",
    "protocol_version",
    "calibration_id",
    "tier",
    "conditions",
    "shift",
    "shift_size",
    "member",
    "obs_mode",
    "measurement_noise_px",
    "start_offset_px",
    "train_seed",
)

#: Name of the result set under ``out_dir``.
RESULT_SET = "leaderboard_v2"


@dataclass
class ResultV2:
    """Rows and failures of one v2 run."""

    tiers: tuple[str, ...]
    scale: float = 1.0
    rows: list[dict[str, Any]] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    outputs: dict[str, str] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


def obs_mode_of(entry) -> str:
    """``"image"`` if the entry or its controller says so, else ``"centroid"``."""
    for obj in (entry, getattr(entry, "controller", None)):
        if getattr(obj, "obs_mode", None) == "image":
            return "image"
    return "centroid"


def _block_rows(rows, block: Block, name: str, obs_mode: str) -> list[dict[str, Any]]:
    extra = {**block.row_fields(), "obs_mode": obs_mode, "family": family_of(name)}
    return [{**r, **extra, "policy": name} for r in rows]


def block_label(block: Block) -> str:
    """How the log names a block: ``tier d, shift latency 2``, ``tier e, member 3``."""
    parts = [f"tier {block.tier}"]
    if block.labels.get("shift"):
        parts.append(f"shift {block.labels['shift']} {block.labels.get('shift_size', '')}".strip())
    if block.labels.get("member", "") != "":
        parts.append(f"member {block.labels['member']}")
    return ", ".join(parts)


def _run_builtin(spec, blocks, unsafe_load, tick, name, entry=None):
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.leaderboard import run_entry

    entry = entry if entry is not None else load_entry(spec, unsafe_load=unsafe_load)
    mode = obs_mode_of(entry)
    rows = []
    for block in blocks:
        protocol = block.protocol()
        if mode == "image":
            protocol = replace(protocol, conditions={**protocol.conditions, "obs_mode": "image"})
        label = block_label(block)
        rows += _block_rows(run_entry(entry, protocol, tick=tick, label=label), block, name, mode)
    return rows


def block_job(job: tuple) -> tuple[list[dict[str, Any]] | None, str | None]:
    """One built-in entry on one block, as a task of :func:`amr_gym.utils.engine.ray_map`:
    ``(spec, block, unsafe_load, name)`` -> ``(rows, None)`` or ``(None, error)``; the
    rows are those of the local loop for that block.
    """
    from amr_gym.baselines.loader import EntryError
    from amr_gym.bench.evaluation import PolicyError

    spec, block, unsafe_load, name = job
    try:
        return _run_builtin(spec, [block], unsafe_load, None, name), None
    except (EntryError, PolicyError) as exc:
        return None, str(exc)


def _on_ray(specs, blocks, unsafe_load, address, bar) -> dict[str, tuple]:
    """Every built-in entry's blocks as Ray tasks; ``{name: (rows, error)}``."""
    from amr_gym.utils.engine import ray_map

    jobs = [(spec, block, unsafe_load, name) for spec, name in specs for block in blocks]

    def arrived(_i: int, result: tuple) -> None:
        if bar is not None and result[0] is not None:
            bar.update(len(result[0]))

    results = ray_map(block_job, jobs, address=address, on_result=arrived)
    out: dict[str, tuple] = {}
    for (_spec, name), start in zip(specs, range(0, len(jobs), len(blocks)), strict=True):
        mine = results[start : start + len(blocks)]
        error = next((e for _, e in mine if e is not None), None)
        out[name] = (None, error) if error else ([r for rows, _ in mine for r in rows], None)
    return out


def _run_isolated(spec, blocks, timeout_s, unsafe_load, tick, name, result, warned=None):
    from amr_gym.bench import isolation

    rows, warned = [], set() if warned is None else warned
    for block in blocks:
        where = block_label(block)
        _log.info("%s on %s: scalar loop (a user entry, in a process of its own)", name, where)
        outcome = isolation.run_protocol(
            spec,
            block.protocol(),
            block.episodes,
            timeout_s=timeout_s,
            unsafe_load=unsafe_load,
            tick=tick,
        )
        if outcome.stdout or outcome.stderr:
            result.outputs[name] = result.outputs.get(name, "") + outcome.stdout + outcome.stderr
        for message in outcome.warnings:  # the entry's warnings, once (as v1 re-emits them)
            if message not in warned:
                warned.add(message)
                warnings.warn(message, stacklevel=3)
        if outcome.error is not None:
            return None, outcome.error
        rows += _block_rows(outcome.rows, block, name, "centroid")
    return rows, None


def run(
    specs: Sequence[str] = V2_ENTRIES,
    tiers: Sequence[str] = tuple(TIERS),
    out_dir: str | Path | None = "results",
    *,
    scale: float = 1.0,
    progress: bool = True,
    isolate: bool = True,
    timeout_s: float | None = None,
    unsafe_load: bool = False,
    reps: int = 2000,
    ray_address: str | None = None,
) -> ResultV2:
    """Score every entry on every tier and write ``out_dir/leaderboard_v2/``
    (``out_dir=None``: write nothing).

    Args:
        specs: the entries (:func:`amr_gym.baselines.loader.load_entry`).
        tiers: tier names of :data:`~amr_gym.bench.protocol_v2.TIERS`.
        out_dir: parent directory of the result set.
        scale: shrink every tier's track count by this factor (tests; 1 = the protocol).
        progress: show a progress bar.
        isolate: run user entries in a process of their own (as v1).
        timeout_s: time limit of one isolated block.
        unsafe_load: load model zips with SB3's full loader, which runs code in the file.
        reps: bootstrap resamples of every interval.
        ray_address: run the built-in entries as Ray tasks, one per entry and block
            (:func:`block_job`; ``"local"``: Ray on this machine, else a cluster's
            address); user entries stay isolated here. The files are byte for byte those
            of the local run.

    Raises:
        ValueError: an unknown tier, a bad scale, two entries of one name.
    """
    import time

    from amr_gym.baselines.loader import EntryError, builtin_entries, load_entry, split_spec
    from amr_gym.bench.evaluation import PolicyError
    from amr_gym.bench.leaderboard import check_names

    tiers = check_tiers(tiers)
    names = check_names(specs)
    blocks = [b for t in tiers for b in tier_blocks(t, scale=scale)]
    result = ResultV2(tiers, scale)
    builtins = builtin_entries()
    remote: dict[str, tuple] = {}
    if ray_address is not None:
        on_ray = [
            (s, n)
            for s, n in zip(specs, names, strict=True)
            if not isolate or split_spec(s)[1] in builtins
        ]
        with _bar(progress, sum(len(b.episodes) for b in blocks) * len(on_ray), "Ray") as bar:
            remote = _on_ray(on_ray, blocks, unsafe_load, ray_address, bar)
    here = [(s, n) for s, n in zip(specs, names, strict=True) if n not in remote]
    rows_of: dict[str, list[dict[str, Any]]] = {n: [] for _, n in here}
    errors: dict[str, str] = {}
    entries: dict[str, Any] = {}
    warned: dict[str, set[str]] = {n: set() for _, n in here}
    seconds = dict.fromkeys(names, 0.0)
    # Block by block, every entry on a block before the next: the entries share the block's
    # vector env (amr_gym.bench.batched reuses it), and each tier has a bar with an ETA.
    for tier in tiers:
        mine = [b for b in blocks if b.tier == tier]
        total = len(here) * sum(len(b.episodes) for b in mine)
        with _bar(progress, total, f"tier {tier}") as bar:

            def tick(bar=bar) -> None:
                if bar is not None:
                    bar.update(1)

            for block in mine:
                for spec, name in here:
                    done = bar.n if bar is not None else 0
                    if name in errors:
                        if bar is not None:
                            bar.update(len(block.episodes))
                        continue
                    if bar is not None:
                        bar.set_postfix_str(name, refresh=False)
                    start = time.perf_counter()
                    rows, error = None, None
                    if isolate and split_spec(spec)[1] not in builtins:
                        rows, error = _run_isolated(
                            spec, [block], timeout_s, unsafe_load, tick, name, result,
                            warned[name],
                        )  # fmt: skip
                    else:
                        try:
                            if name not in entries:
                                entries[name] = load_entry(spec, unsafe_load=unsafe_load)
                            rows = _run_builtin(
                                spec, [block], unsafe_load, tick, name, entries[name]
                            )
                        except (EntryError, PolicyError) as exc:
                            error = str(exc)
                    seconds[name] += time.perf_counter() - start
                    if error is not None:
                        errors[name] = error
                        if bar is not None:
                            bar.update(done + len(block.episodes) - bar.n)
                            bar.write(f"leaderboard v2: {error}")
                        continue
                    rows_of[name] += rows or []
    for spec, name in zip(specs, names, strict=True):
        rows, error = remote[name] if name in remote else (rows_of[name], errors.get(name))
        result.seconds[name] = seconds[name]
        if error is not None:
            result.failures.append(Failure(spec, error))
            continue
        result.rows.extend(rows or [])
    if out_dir is not None:
        result.files = write(result, Path(out_dir), reps=reps)
    return result


@contextlib.contextmanager
def _bar(progress: bool, total: int, desc: str) -> Iterator[Any]:
    """A tqdm bar of ``total`` episodes (with its ETA), or None without ``progress``."""
    if not progress or total == 0:
        yield None
        return
    from tqdm.auto import tqdm

    bar = tqdm(total=total, unit="episode", desc=desc)
    try:
        yield bar
    finally:
        bar.close()


def write(result: ResultV2, out_dir: Path, *, reps: int = 2000) -> list[Path]:
    """Every file of the result set, published together as ``out_dir/leaderboard_v2/``."""
    import matplotlib.pyplot as plt

    from amr_gym.bench import leaderboard_v2_report as report
    from amr_gym.utils.atomic import result_set

    texts, figures = report.build(result, reps=reps)
    texts["episodes.csv"] = scoring.to_csv(result.rows, EPISODE_FILE_COLUMNS)
    try:
        with result_set(Path(out_dir) / RESULT_SET) as rs:
            files = [rs.write_text(n, t) for n, t in texts.items()]
            files += [rs.save_figure(n, f, dpi=90, bbox_inches="tight") for n, f in figures.items()]
    finally:
        for fig in figures.values():
            plt.close(fig)
    return files


def rewrite(path: str | Path = "results/leaderboard_v2", *, reps: int = 2000) -> list[Path]:
    """Recompute the tables, statistics and figures of a result set from its
    ``episodes.csv`` (no episode is run again) and publish the set anew.
    """
    import csv

    path = Path(path)
    with (path / "episodes.csv").open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path / 'episodes.csv'} holds no episodes")
    tiers = check_tiers(tuple(dict.fromkeys(r["tier"] for r in rows)))
    for r in rows:
        for key in ("completed", "completion", "rms_error_px"):
            r[key] = float(r[key]) if r[key] != "" else math.nan
    result = ResultV2(tiers, rows=rows)
    return write(result, path.parent, reps=reps)


if __name__ == "__main__":
    print("\n".join(str(p) for p in rewrite()))
