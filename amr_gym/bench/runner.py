"""One leaderboard runner for every protocol version, each given as data
(:class:`~amr_gym.bench.protocols.TieredProtocol`: v1's ``default`` and ``tiny``, v2, v3;
:func:`~amr_gym.bench.protocols.protocol_by_name`): screen the tasks with the privileged
reference where the protocol has a rule, run every entry on every block, write the
result set.

Each entry runs each block through :func:`amr_gym.bench.entries.run_entry` (batched
in the native vector env where :func:`amr_gym.bench.batched.can_batch` allows, the scalar
loop otherwise, one log line per entry and block saying which and why): a user's entry
(a file or a zip) runs in a process of its own (:mod:`amr_gym.bench.isolation`), an
entry whose controller (or entry object) has ``obs_mode == "image"`` gets
``obs_mode="image"`` (an isolated entry is not loaded here, so it gets the centroid), an
entry that fails is reported with its message and the others are written. With
``ray_address`` the entries run as Ray tasks (:mod:`amr_gym.bench.remote`: one job per
entry and block, a user's entry per track), with the same rows. Every row records the
env, package and protocol versions, the tier, task, conditions, shift, the entry's
family, and ``world``: the digest of the task's world where the protocol screens
(:func:`~amr_gym.bench.protocols.world_digest`).

The result set ``out_dir/<protocol.result_set>/`` is written all or nothing
(:func:`amr_gym.utils.atomic.result_set`); its files are :mod:`amr_gym.bench.report`'s,
in the protocol's layout.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from amr_gym.bench.blocks import (  # noqa: F401  (re-exported: the runner's names)
    _block_rows,
    _for_mode,
    _run_builtin,
    _run_isolated,
    block_label,
    obs_mode_of,
)
from amr_gym.bench.entries import Failure, check_names, run_entry
from amr_gym.bench.protocols import TieredProtocol

_log = logging.getLogger("amr_gym.bench.leaderboard")
#: Where a run's wall time goes (shown by the CLI; never into a result file).
_timing = logging.getLogger("amr_gym.timing")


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
    #: Wall-clock seconds by phase and entry (logged, never written to the result set).
    seconds: dict[str, float] = field(default_factory=dict)
    #: tier -> the screening of each of its blocks (empty without a feasibility rule).
    screenings: dict[str, list[Any]] = field(default_factory=dict)
    feasibility_rows: list[dict[str, Any]] = field(default_factory=list)
    #: Markdown the report appends (v1: the shipped PPO's training seeds).
    extra_sections: tuple[str, ...] = ()


def _remote_run_entry(entry, protocol, *, batched=True):
    """:func:`run_entry` on a Ray worker, with the image observation an image entry needs;
    its rows carry the observation mode back.
    """
    mode = obs_mode_of(entry)
    rows = run_entry(entry, _for_mode(protocol, mode), batched=batched)
    return [{**r, "obs_mode": mode} for r in rows]


def _on_ray(
    specs, names, blocks, result, bar, address, batched, labels, **options
) -> dict[str, tuple]:
    """Every entry's blocks as Ray tasks; ``{name: (rows, error)}``, outputs into
    ``result`` and the entries' warnings shown here once.
    """
    from amr_gym.bench import remote
    from amr_gym.utils import engine

    jobs, where = [], []
    for block in blocks:
        mine = remote.jobs(specs, block.protocol(), batched=batched, **options)
        jobs += mine
        where += [block] * len(mine)

    def arrived(i: int, _) -> None:
        if bar is not None:
            bar.update(len(jobs[i]["protocol"].episodes))

    score = functools.partial(remote.score_job, run_entry=_remote_run_entry)
    results = engine.ray_map(score, jobs, address=address, on_result=arrived)
    out: dict[str, tuple] = {}
    for spec, name in zip(specs, names, strict=True):
        parts = [(r, b) for r, b in zip(results, where, strict=True) if r["spec"] == spec]
        output = "".join(r["output"] for r, _ in parts)
        if output:
            result.outputs[name] = output
        for message in dict.fromkeys(m for r, _ in parts for m in r["warnings"]):
            warnings.warn(message, stacklevel=3)
        error = next((r["error"] for r, _ in parts if r["error"] is not None), None)
        rows = []
        for r, block in parts if error is None else ():
            modes = {x.pop("obs_mode", "centroid") for x in r["rows"]} or {"centroid"}
            rows += _block_rows(r["rows"], block, name, modes.pop(), labels)
        out[name] = (None, error) if error is not None else (rows, None)
    return out


def screen_blocks(
    protocol: TieredProtocol, tiers, scale: float, progress: bool = False, workers: int = 1
):
    """Every block of ``tiers``, screened by the protocol's rule: ``(blocks, {tier:
    [Screening]}, feasibility rows)``; without a rule, the blocks as they are. With
    ``workers`` > 1 the blocks are screened on a pool of processes
    (:mod:`amr_gym.bench.workers`), with the same result.
    """
    from amr_gym.bench import feasibility
    from amr_gym.bench import workers as pool

    blocks: list = []
    screenings: dict[str, Any] = {}
    rows: list = []
    todo = [b for t in tiers for b in protocol.tier_blocks(t, scale=scale)]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), unit="block", desc=f"feasibility {protocol.name}")
    done = None
    try:
        if protocol.feasibility is not None and workers > 1:
            units = [
                pool.Unit(
                    "screen", i, b, cost=len(b.episodes), options={"rule": protocol.feasibility}
                )
                for i, b in enumerate(todo)
            ]
            done = pool.run_pool(units, workers, lambda *_: bar.update(1) if bar else None)
            for r in done:
                pool.replay(r)
        for i, block in enumerate(todo):
            if protocol.feasibility is None:
                blocks.append(block)
                continue
            if done is not None:
                sc = done[i]["screening"]
            else:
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
            if bar is not None and done is None:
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
    batched: bool = True,
    ray_address: str | None = None,
    extra_sections: Sequence[str] = (),
    workers: int = 1,
) -> RunResult:
    """Score every entry on every tier of ``protocol`` and write
    ``out_dir/<protocol.result_set>/`` (``out_dir=None``: write nothing).

    Args:
        protocol: the protocol (:func:`amr_gym.bench.protocols.protocol_by_name`).
        specs: the entries (None: the protocol's).
        tiers: tier names (None: every tier).
        out_dir: parent directory of the result set.
        scale: a reduced run (tests; 1 = the protocol): the protocol's ``scaler``, else
            this fraction of each block's tasks per track family.
        progress: show a progress bar.
        isolate: run user entries in a process of their own.
        timeout_s: time limit of one isolated block.
        unsafe_load: load model zips with SB3's full loader, which runs code in the file.
        reps: bootstrap resamples of every interval.
        batched: run the loaded entries' episodes together where they can
            (:func:`~amr_gym.bench.leaderboard.run_entry`).
        ray_address: run the entries as Ray tasks on Ray here (``"local"``) or on the
            cluster at this address; the same rows and files as the local run.
        extra_sections: Markdown the report appends.
        workers: run the screen and the entries on this many local processes
            (:mod:`amr_gym.bench.workers`); the same rows and files as 1.

    Raises:
        ValueError: an unknown tier, a bad scale, two entries of one name, a malformed
            ``ray_address``, ``workers`` not an integer >= 1 or given with
            ``ray_address``.
        amr_gym.utils.engine.EngineError: no Ray installed, or no cluster at the address.
    """
    from amr_gym.baselines.loader import EntryError, builtin_entries, load_entry, split_spec
    from amr_gym.bench.evaluation import PolicyError

    specs = list(protocol.entries if specs is None else specs)
    tiers = protocol.check_tiers(tiers)
    names = check_names(specs)
    from amr_gym.bench.workers import check_workers

    check_workers(workers)
    if workers > 1 and ray_address is not None:
        raise ValueError(f"workers={workers} and ray_address: choose one engine")
    if ray_address is not None:
        from amr_gym.utils.engine import check_address

        check_address(ray_address)
    result = RunResult(protocol, tiers, scale, extra_sections=tuple(extra_sections))
    start = time.perf_counter()
    blocks, result.screenings, result.feasibility_rows = screen_blocks(
        protocol, tiers, scale, progress, workers
    )
    if protocol.feasibility is not None:
        result.seconds["feasibility"] = time.perf_counter() - start
    worlds = {}
    for sc in (s for tier in result.screenings.values() for s in tier if s.block is not None):
        worlds.update({(sc.block.key(), *k): w for k, w in sc.worlds.items()})
    per_entry = sum(len(b.episodes) for b in blocks)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        desc = "leaderboard" if protocol.report == "v1" else f"leaderboard {protocol.name}"
        bar = tqdm(total=len(specs) * per_entry, unit="episode", desc=desc)

    def tick() -> None:
        if bar is not None:
            bar.update(1)

    builtins = builtin_entries()
    pairs = list(zip(specs, names, strict=True))
    done: dict[str, tuple] = {}
    try:
        if ray_address is not None:
            options = dict(isolate=isolate, timeout_s=timeout_s, unsafe_load=unsafe_load)
            on_ray = (result, bar, ray_address, batched, protocol.row_labels)
            done = _on_ray(specs, names, blocks, *on_ray, **options)
        here = [(s, n) for s, n in pairs if n not in done]
        rows_of: dict[str, list[dict[str, Any]]] = {n: [] for _, n in here}
        errors: dict[str, str] = {}
        entries: dict[str, Any] = {}
        warned: dict[str, set[str]] = {n: set() for _, n in here}
        seconds = dict.fromkeys(rows_of, 0.0)
        if protocol.block_major:  # the entries share each block's vector env
            order = [(b, s, n) for b in blocks for s, n in here]
        else:
            order = [(b, s, n) for s, n in here for b in blocks]
        isolated = [isolate and split_spec(s)[1] not in builtins for _, s, _ in order]
        pooled = None
        if workers > 1 and order:
            options = dict(timeout_s=timeout_s, unsafe_load=unsafe_load, batched=batched)
            options["labels"] = protocol.row_labels
            pooled = _pooled(order, isolated, builtins, options, workers, bar)
        for slot, (block, spec, name) in enumerate(order):
            if name in errors:
                if bar is not None and pooled is None:
                    bar.update(len(block.episodes))
                continue
            if bar is not None and pooled is None:
                bar.set_postfix_str(name, refresh=True)
            began, before = time.perf_counter(), bar.n if bar is not None else 0
            rows, error = None, None
            if pooled is not None:
                rows, error, began = _merged(pooled[slot], name, result, warned[name], began)
            elif isolated[slot]:
                args = (timeout_s, unsafe_load, tick, name, result, warned[name])
                rows, error = _run_isolated(spec, [block], *args, protocol.row_labels)
            else:
                try:
                    if name not in entries:
                        entries[name] = load_entry(spec, unsafe_load=unsafe_load)
                    rows = _run_builtin(
                        spec, [block], unsafe_load, tick, name, entries[name],
                        batched=batched, labels=protocol.row_labels,
                    )  # fmt: skip
                except (EntryError, PolicyError) as exc:
                    error = str(exc)
            seconds[name] += time.perf_counter() - began
            if error is not None:
                errors[name] = error
                if bar is not None:
                    if pooled is None:
                        bar.update(before + len(block.episodes) - bar.n)
                    bar.write(f"leaderboard {protocol.name}: {error}")
                continue
            rows_of[name] += rows or []
    finally:
        if bar is not None:
            bar.close()
    for spec, name in pairs:
        rows, error = done[name] if name in done else (rows_of[name], errors.get(name))
        if name in seconds:
            result.seconds[name] = seconds[name]
        if error is not None:
            result.failures.append(Failure(spec, error))
            continue
        assert rows is not None  # no error: the entry's rows
        if protocol.row_labels:
            _label(rows, blocks, worlds, protocol.family_of(name))
        result.rows.extend(rows)
    result.seconds["total"] = time.perf_counter() - start
    _log_seconds(result)
    if out_dir is not None:
        result.files = write(result, Path(out_dir), reps=reps, workers=workers)
    return result


def _pooled(order, isolated, builtins, options, workers: int, bar) -> dict[int, list]:
    """Every (block, entry) slot of ``order`` run on ``workers`` processes
    (:mod:`amr_gym.bench.workers`): ``{slot: [(unit, result), ...]}``, chunks in order.
    """
    from amr_gym.baselines.loader import EntryError, load_entry, split_spec
    from amr_gym.bench import workers as pool

    entries: dict[str, Any] = {}  # the built-ins, to see where a block may be cut
    for (_, spec, name), alone in zip(order, isolated, strict=True):
        if not alone and split_spec(spec)[1] in builtins and name not in entries:
            try:
                entries[name] = load_entry(spec, unsafe_load=options["unsafe_load"])
            except EntryError:
                continue  # its units fail in the worker, with this message
    work = [(b, s, n, alone) for (b, s, n), alone in zip(order, isolated, strict=True)]
    units = pool.entry_units(work, entries, options)

    def arrived(unit, _) -> None:
        if bar is not None:
            bar.set_postfix_str(unit.name, refresh=False)
            bar.update(len(unit.block.episodes))

    return dict(pool.grouped(units, pool.run_pool(units, workers, arrived)))


def _merged(pairs, name: str, result: RunResult, warned: set[str], began: float):
    """One slot's chunks as the local loop would have them: ``(rows, error, began)``,
    their logs and warnings replayed here, their outputs into ``result``; ``began``
    moved back by the seconds the workers spent.
    """
    from amr_gym.bench import workers as pool

    rows: list = []
    for _, r in pairs:
        pool.replay(r, warned)
        began -= r["seconds"]
        if r["output"]:
            result.outputs[name] = result.outputs.get(name, "") + r["output"]
        if r["error"] is not None:
            return None, r["error"], began
        rows += r["rows"] or []
    return rows, None, began


def _log_seconds(result: RunResult) -> None:
    """The run's wall time, by phase and entry, in the log (not in the result set: a
    rerun writes the same bytes).
    """
    parts = [f"{k} {v:.0f} s" for k, v in result.seconds.items()]
    _timing.info("protocol %s wall time: %s", result.protocol.name, ", ".join(parts))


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


def write(result: RunResult, out_dir: Path, *, reps: int = 2000, workers: int = 1) -> list[Path]:
    """Every file of the result set (:func:`amr_gym.bench.report.build`, in the
    protocol's layout, its tiers' statistics on ``workers`` processes: the same files),
    published together as ``out_dir/<protocol.result_set>/``.
    """
    import matplotlib.pyplot as plt

    from amr_gym.bench import report
    from amr_gym.utils.atomic import result_set

    # the files are computed from the rows as episodes.csv holds them, so that a set
    # rendered again from that file (rewrite) is this one, byte for byte
    rows = report.as_written(result.rows, result.protocol.report)
    rendered = dataclasses.replace(result, rows=rows)
    texts, figures = report.build(rendered, reps=reps, workers=workers)
    options = report.LAYOUTS[result.protocol.report].figure_options
    try:
        with result_set(Path(out_dir) / result.protocol.result_set) as rs:
            files = [rs.write_text(n, t) for n, t in texts.items()]
            files += [rs.save_figure(n, f, **options) for n, f in figures.items()]
    finally:
        for fig in figures.values():
            plt.close(fig)
    return files


def rewrite(
    protocol: TieredProtocol,
    path: str | Path | None = None,
    *,
    scale: float = 1.0,
    reps: int = 2000,
    workers: int = 1,
) -> list[Path]:
    """Render a result set of ``protocol`` again from its ``episodes.csv`` (and
    ``feasibility.csv``): no episode is run again; the tables, statistics and figures are
    recomputed and the set is published anew.

    Args:
        protocol: the protocol the set is of.
        path: the result set (default: ``results/<protocol.result_set>``).
        scale: the scale of the run that wrote it (the README names it).
        reps: bootstrap resamples of every interval.
        workers: processes for the tiers' statistics (the same files).

    Raises:
        ValueError: a set with no episodes.
    """
    import csv
    from types import SimpleNamespace

    from amr_gym.bench import report

    path = Path("results") / protocol.result_set if path is None else Path(path)
    rows = report.read_rows(protocol, path)
    tiers = protocol.check_tiers(tuple(dict.fromkeys(r["tier"] for r in rows)))
    result = RunResult(protocol, tiers, scale, rows=rows)
    feasibility = path / "feasibility.csv"
    if feasibility.exists():
        with feasibility.open(encoding="utf-8", newline="") as f:
            result.feasibility_rows = list(csv.DictReader(f))
        for r in result.feasibility_rows:  # what the report counts of each screening
            drawn = {"completed": r["completed"] == "True"}
            new = {"": [], "dropped": [((r["track"], r["seed"]), None)]}.get(
                r["replaced_by"], [((r["track"], r["seed"]), (r["track"], r["replaced_by"]))]
            )
            sc = SimpleNamespace(drawn=[drawn], replacements=new)
            result.screenings.setdefault(r["tier"], []).append(sc)
    return write(result, path.parent, reps=reps, workers=workers)
