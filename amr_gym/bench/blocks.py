"""Running one entry on a list of blocks of a protocol: the shared step of the runner
(:mod:`amr_gym.bench.runner`) and its process pool (:mod:`amr_gym.bench.workers`), which
both import it from here (so neither imports the other).
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import replace
from typing import Any

from amr_gym.bench.entries import run_entry
from amr_gym.bench.protocols import Block

_log = logging.getLogger("amr_gym.bench.leaderboard")


def obs_mode_of(entry) -> str:
    """``"image"`` if the entry or its controller says so, else ``"centroid"``."""
    for obj in (entry, getattr(entry, "controller", None)):
        if getattr(obj, "obs_mode", None) == "image":
            return "image"
    return "centroid"


def block_label(block: Block) -> str:
    """How the log names a block: ``protocol default`` (a v1 protocol), ``tier d, shift
    latency 2``, ``tier e, member 3``.
    """
    if block.name:
        return f"protocol {block.name}"
    parts = [f"tier {block.tier}"]
    if block.labels.get("shift"):
        parts.append(f"shift {block.labels['shift']} {block.labels.get('shift_size', '')}".strip())
    if block.labels.get("member", "") != "":
        parts.append(f"member {block.labels['member']}")
    return ", ".join(parts)


def _block_rows(rows, block: Block, name: str, obs_mode: str, labels: bool = True) -> list:
    """``rows`` of ``block`` labelled with it (``labels=False``: as they are)."""
    from amr_gym.bench.protocol_v2 import family_of

    if not labels:
        return list(rows)
    extra = {**block.row_fields(), "obs_mode": obs_mode, "family": family_of(name)}
    return [{**r, **extra, "policy": name} for r in rows]


def _for_mode(protocol, mode: str):
    """``protocol`` with ``obs_mode="image"`` for an image entry (``mode``), else as is."""
    if mode != "image":
        return protocol
    conditions: dict[str, Any] = {**protocol.conditions, "obs_mode": "image"}
    return replace(protocol, conditions=conditions)


def _run_builtin(spec, blocks, unsafe_load, tick, name, entry=None, *, batched=True, labels=True):
    """A loaded (built-in or in-process) entry on ``blocks``: the labelled rows."""
    from amr_gym.baselines.loader import load_entry

    entry = entry if entry is not None else load_entry(spec, unsafe_load=unsafe_load)
    mode = obs_mode_of(entry)
    rows = []
    for block in blocks:
        protocol, label = _for_mode(block.protocol(), mode), block_label(block)
        got = run_entry(entry, protocol, tick=tick, label=label, batched=batched)
        rows += _block_rows(got, block, name, mode, labels)
    return rows


def _run_isolated(
    spec, blocks, timeout_s, unsafe_load, tick, name, result, warned=None, labels=True
):
    """A user's entry on ``blocks``, each in a process of its own: ``(rows, error)``."""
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
        for message in outcome.warnings:  # the entry's warnings, once
            if message not in warned:
                warned.add(message)
                warnings.warn(message, stacklevel=3)
        if outcome.error is not None:
            return None, outcome.error
        rows += _block_rows(outcome.rows, block, name, "centroid", labels)
    return rows, None
