"""The leaderboard's work on a pool of local processes (``amr-gym leaderboard --workers
N``): the same rows, logs and files as one process, sooner.

The runner (:func:`amr_gym.bench.runner.run`) cuts its work into :class:`Unit` s: the
feasibility screen of one block, and one entry on one block or, where its episodes are
independent of each other, on a chunk of a block's episodes (:func:`units`). A
:mod:`concurrent.futures` pool of ``spawn`` ed processes runs them, the costliest first
(a chunk of PPO-CNN's images before a block of P), and the runner merges the results in
protocol order, so that every row, log line, warning and output is where one process
puts it.

Where a block may be cut: a built-in entry acting per episode there, i.e. a network
entry on the vector env's camera paths (its exact batch twin,
:func:`~amr_gym.baselines.exact_batch.exact_twin`, whose rows are a batch of one's, or
:class:`~amr_gym.baselines.batched.PerEpisode`), or any built-in entry in the scalar
loop (each episode on a fresh env after ``reset()``). There each episode's row is the
same whatever else runs beside it (``tests/test_exact_forward.py``,
``tests/test_batched_images.py``, ``tests/test_exact_batch.py``). A network twin on
the fast centroid (one ``predict`` for the batch, whose float32 sums depend on the
batch) and every user entry (whose state across episodes is its own) run whole blocks,
as in one process.

A worker loads each entry once (its own copy of the models) and sends back plain rows,
the log records and warnings it made, and the user entries' outputs.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

#: Largest chunk of a block's episodes that a unit which may cut it runs.
CHUNK_EPISODES = 8
#: The same for a network entry with an exact batch twin, whose exact layers run on the
#: chunk as one batch (:mod:`~amr_gym.baselines.exact_batch`: the larger the batch, the
#: cheaper a row; tier (c)'s 120 tasks are 4 units).
NETWORK_CHUNK_EPISODES = 32
#: Relative cost of one episode, by what runs it (the order of submission only).
_COST = {"screen": 1.0, "batched": 1.0, "per_episode": 4.0, "network": 1.5, "image": 8.0}


def check_workers(n: Any) -> int:
    """``n`` as a number of worker processes (an int >= 1).

    Raises:
        ValueError: not an integer, or below 1.
    """
    if isinstance(n, bool) or not isinstance(n, int):
        raise ValueError(f"workers must be an integer >= 1, got {n!r}")
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    return n


@dataclass(frozen=True)
class Unit:
    """One piece of a leaderboard run.

    Attributes:
        kind: ``"screen"`` (the feasibility screen of ``block``) or ``"entry"``.
        index: the block's position in the run (screens) or the unit's slot in the
            runner's order of (block, entry) pairs (entries).
        block: the block (for an entry unit, perhaps a chunk of its episodes).
        spec: the entry's spec, name, and whether it runs in a process of its own.
        cost: relative cost, for the order of submission.
    """

    kind: str
    index: int
    block: Any
    spec: str = ""
    name: str = ""
    isolated: bool = False
    chunk: int = 0
    cost: float = 1.0
    options: dict[str, Any] = field(default_factory=dict)


def _chunks(block, size: int) -> list:
    """``block`` cut into chunks of at most ``size`` episodes, in order."""
    eps = block.episodes
    if len(eps) <= size:
        return [block]
    n = math.ceil(len(eps) / size)
    step = math.ceil(len(eps) / n)
    return [replace(block, episodes=eps[i : i + step]) for i in range(0, len(eps), step)]


def run_mode(entry, block) -> str:
    """How a built-in ``entry`` runs ``block``: ``"scalar"`` (the scalar loop),
    ``"exact"`` (a network's exact batch twin on the camera paths,
    :func:`amr_gym.baselines.exact_batch.exact_twin`), ``"per_episode"`` (a network
    without one there, :class:`~amr_gym.baselines.batched.PerEpisode`) or ``"batched"``
    (a classical twin, or a network's one ``predict`` per batch on the fast centroid).
    """
    from amr_gym.baselines import exact_batch
    from amr_gym.baselines.batched import NETWORK_TWINS, as_batch
    from amr_gym.bench.batched import scalar_reason
    from amr_gym.bench.blocks import _for_mode, obs_mode_of

    kwargs = _for_mode(block.protocol(), obs_mode_of(entry)).env_kwargs
    if scalar_reason(entry.controller, kwargs) is not None:
        return "scalar"
    if not isinstance(as_batch(entry.controller), NETWORK_TWINS):
        return "batched"  # the classical twins: cheap, a whole block is fine
    if kwargs.get("centroid_method") in (None, "fast") and kwargs.get("obs_mode") != "image":
        return "batched"  # the fast centroid: one predict per batch, as recorded
    return "exact" if exact_batch.exact_twin(entry.controller) is not None else "per_episode"


def per_episode(entry, block) -> bool:
    """Whether a built-in ``entry`` acts on ``block`` episode by episode, each row the
    same whatever else runs beside it, so that the block may be cut (module doc).
    """
    return run_mode(entry, block) != "batched"


def entry_units(order, entries: dict[str, Any], options: dict[str, Any]) -> list[Unit]:
    """The entry units of ``order`` (the runner's ``(block, spec, name, isolated)``), a
    block cut into chunks where :func:`run_mode` allows (``entries``: the built-in
    entries loaded, by name).
    """
    from amr_gym.bench.blocks import obs_mode_of

    out = []
    for i, (block, spec, name, isolated) in enumerate(order):
        entry = entries.get(name)
        pieces = [block]
        weight = _COST["batched"]
        mode = "batched" if entry is None or isolated else run_mode(entry, block)
        if mode != "batched":
            exact = mode == "exact"
            pieces = _chunks(block, NETWORK_CHUNK_EPISODES if exact else CHUNK_EPISODES)
            image = obs_mode_of(entry) == "image"
            weight = _COST["image" if image else "network" if exact else "per_episode"]
        for j, piece in enumerate(pieces):
            cost = weight * len(piece.episodes)
            out.append(Unit("entry", i, piece, spec, name, isolated, j, cost, options))
    return out


# --- In the worker -----------------------------------------------------------------------

#: The entries this worker has loaded, by (spec, unsafe_load).
_LOADED: dict[tuple[str, bool], Any] = {}


class _Records(logging.Handler):
    """Keeps the records of ``amr_gym``'s loggers a unit makes."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[tuple[str, int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append((record.name, record.levelno, record.getMessage()))


def run_unit(unit: Unit) -> dict[str, Any]:
    """Run ``unit`` in this process: its result as plain data (``rows``, ``error``,
    ``logs``, ``warnings``, ``output``, ``seconds``; a screen: ``screening``).
    """
    logger = logging.getLogger("amr_gym")
    handler, level = _Records(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG)
    began = time.perf_counter()
    out: dict[str, Any] = {"rows": None, "error": None, "output": ""}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if unit.kind == "screen":
                from amr_gym.bench import feasibility

                out["screening"] = feasibility.screen(unit.block, unit.options["rule"])
            else:
                out.update(_run_entry_unit(unit))
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    out["logs"] = handler.records
    out["warnings"] = [(w.category, str(w.message), w.filename, w.lineno) for w in caught]
    out["seconds"] = time.perf_counter() - began
    return out


def _run_entry_unit(unit: Unit) -> dict[str, Any]:
    from types import SimpleNamespace

    from amr_gym.baselines.loader import EntryError, load_entry
    from amr_gym.bench.blocks import _run_builtin, _run_isolated
    from amr_gym.bench.evaluation import PolicyError

    o = unit.options
    if unit.isolated:
        sink = SimpleNamespace(outputs={})
        rows, error = _run_isolated(
            unit.spec, [unit.block], o["timeout_s"], o["unsafe_load"], None, unit.name, sink,
            set(), o["labels"],
        )  # fmt: skip
        return {"rows": rows, "error": error, "output": sink.outputs.get(unit.name, "")}
    try:
        key = (unit.spec, bool(o["unsafe_load"]))
        if key not in _LOADED:
            _LOADED[key] = load_entry(unit.spec, unsafe_load=o["unsafe_load"])
        rows = _run_builtin(
            unit.spec, [unit.block], o["unsafe_load"], None, unit.name, _LOADED[key],
            batched=o["batched"], labels=o["labels"],
        )  # fmt: skip
    except (EntryError, PolicyError) as exc:
        return {"rows": None, "error": str(exc)}
    return {"rows": rows, "error": None}


# --- In the runner ------------------------------------------------------------------------


def run_pool(
    units: Sequence[Unit], workers: int, on_done: Callable[[Unit, dict], None] | None = None
) -> list[dict[str, Any]]:
    """Every unit's result, in the order of ``units``, computed by ``workers`` spawned
    processes (the costliest submitted first); ``on_done(unit, result)`` as each arrives.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    results: list[dict[str, Any] | None] = [None] * len(units)
    order = sorted(range(len(units)), key=lambda i: -units[i].cost)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(run_unit, units[i]): i for i in order}
        try:
            for future in as_completed(futures):
                i = futures[future]
                results[i] = future.result()
                if on_done is not None:
                    on_done(units[i], results[i])  # type: ignore[arg-type]
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return results  # type: ignore[return-value]


#: Where replayed warnings register (as a module's ``__warningregistry__``).
_REGISTRY: dict = {}


def replay(result: dict[str, Any], warned: set[str] | None = None) -> None:
    """Emit a unit's log records here, and its warnings not yet in ``warned``, each
    from where the worker raised it (so this process's filters treat it alike).
    """
    import sys

    for name, level, message in result["logs"]:
        logging.getLogger(name).log(level, "%s", message)
    for category, message, filename, lineno in result["warnings"]:
        if warned is not None and message in warned:
            continue
        if warned is not None:
            warned.add(message)
        module = next(
            (n for n, m in list(sys.modules.items()) if getattr(m, "__file__", None) == filename),
            None,
        )
        warnings.warn_explicit(message, category, filename, lineno, module, _REGISTRY)


def grouped(units: Sequence[Unit], results: Sequence[dict]) -> Iterator[tuple[int, list]]:
    """``(index, [(unit, result), ...])`` per runner slot, the chunks in order."""
    slots: dict[int, list] = {}
    for unit, result in zip(units, results, strict=True):
        slots.setdefault(unit.index, []).append((unit, result))
    for index in sorted(slots):
        yield index, sorted(slots[index], key=lambda p: p[0].chunk)
