"""Protocols as data: a protocol is a value (tiers of blocks of ``(track, seed)`` tasks,
an env id, env keyword arguments, labels, entries and a feasibility rule) that one runner
(:mod:`amr_gym.bench.runner`) and one report (:mod:`amr_gym.bench.report`) take
(issue 25). Protocol v3 (issue 20) is the first defined this way
(:func:`protocol_v3`; its rules and sizes: :mod:`amr_gym.bench.protocol_v3_data`).

A :class:`Block` is a set of tasks run under one set of env keyword arguments; it runs
through :func:`amr_gym.bench.leaderboard.run_entry` (batched where
:func:`amr_gym.bench.batched.can_batch` allows) as a v1 :class:`Protocol` with an explicit
task list. This module imports no gymnasium at import time.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from amr_gym.bench.protocol import DEFAULT_ENTRIES as V1_ENTRIES
from amr_gym.bench.protocol import RESULT_SET as V1_RESULT_SET
from amr_gym.bench.protocol import Protocol


def calibration_id() -> str:
    """A short hash of the default robot and camera (the frozen calibration)."""
    from amr_gym.plants.base import RobotParameters
    from amr_gym.world.camera import CameraParameters

    data = {"robot": asdict(RobotParameters()), "camera": asdict(CameraParameters())}
    text = json.dumps(data, sort_keys=True)
    return "kinematic-" + hashlib.sha256(text.encode()).hexdigest()[:10]


@dataclass(frozen=True)
class Block:
    """Tasks of one tier under one set of env keyword arguments.

    Attributes:
        tier: the tier name.
        episodes: the ``(track, reset seed)`` tasks, in order.
        env_kwargs: keyword arguments of the env (plain data: JSON-able).
        labels: what the rows record about the block (conditions, shift, size, member).
        env_id: the env the block runs on.
        version: the protocol version written into rows.
        name: the protocol name rows record ("": ``v<version>-<tier>``).
        plant: the plant it runs on (None: the env's default).
    """

    tier: str
    episodes: tuple[tuple[str, int], ...]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    labels: dict[str, Any] = field(default_factory=dict)
    env_id: str = "AMRTrack-v0"
    version: str = "3"
    name: str = ""
    plant: str | None = "kinematic"

    def __post_init__(self) -> None:
        pairs = tuple((str(t), int(s)) for t, s in self.episodes)
        if not pairs:
            raise ValueError(f"block of tier {self.tier!r} has no tasks")
        if len(set(pairs)) != len(pairs):
            raise ValueError(f"block of tier {self.tier!r} repeats a (track, seed) task")
        object.__setattr__(self, "episodes", pairs)

    @property
    def tracks(self) -> tuple[str, ...]:
        """The block's tracks, in order of first use."""
        return tuple(dict.fromkeys(t for t, _ in self.episodes))

    @property
    def seeds(self) -> tuple[int, ...]:
        """The block's reset seeds, in order of first use."""
        return tuple(dict.fromkeys(s for _, s in self.episodes))

    def protocol(self, plant: str | None = None) -> Protocol:
        """The v1 :class:`Protocol` that :func:`~amr_gym.bench.leaderboard.run_entry` runs
        (on ``plant``, default the block's).
        """
        return Protocol(
            tracks=self.tracks,
            seeds=self.seeds,
            conditions=dict(self.env_kwargs),
            plant=plant or self.plant,
            name=self.name or f"v{self.version}-{self.tier}",
            version=self.version,
            env_id=self.env_id,
            pairs=self.episodes,
        )

    def row_fields(self) -> dict[str, Any]:
        """What every row of this block records (beyond the v1 fields)."""
        return {
            "tier": self.tier,
            "calibration_id": calibration_id(),
            "conditions": self.labels.get("conditions", "nominal"),
            "shift": self.labels.get("shift", ""),
            "shift_size": self.labels.get("shift_size", ""),
            "member": self.labels.get("member", ""),
        }

    def key(self) -> str:
        """A short digest of the block's settings (not its tasks): names it in reports."""
        text = json.dumps(
            [self.tier, self.env_id, self.env_kwargs, self.labels], sort_keys=True, default=str
        )
        return hashlib.sha256(text.encode()).hexdigest()[:10]

    def scaled(self, scale: float) -> Block:
        """The block with the first ``max(1, round(n * scale))`` tasks of each track
        family (``n`` its tasks of that family), in order.
        """
        by_family: dict[str, list[tuple[str, int]]] = {}
        for t, s in self.episodes:
            by_family.setdefault(t.rsplit("-", 1)[0], []).append((t, s))
        keep = set()
        for pairs in by_family.values():
            keep.update(pairs[: max(1, round(len(pairs) * scale))])
        return replace(self, episodes=tuple(p for p in self.episodes if p in keep))


def tier_names(names: str | Sequence[str], tiers: Mapping[str, str], of: str = "") -> tuple:
    """``names`` (a list, or ``"a,b"``) as a tuple of the names of ``tiers``.

    Raises:
        ValueError: naming the unknown tier (``of``: the protocol, in the message's
            words) and the ones allowed.
    """
    if isinstance(names, str):
        names = tuple(names.replace(",", " ").split()) if len(names) > 1 else (names,)
    names = tuple(names)
    bad = [n for n in names if n not in tiers]
    if bad or not names:
        raise ValueError(
            f"unknown tier {bad[0] if bad else names!r}{of}: expected some of {', '.join(tiers)}"
        )
    return names


@dataclass(frozen=True)
class FeasibilityRule:
    """How a protocol screens its tasks with the privileged reference
    (:mod:`amr_gym.bench.feasibility`) and replaces the infeasible ones.

    Rule: a task ``(track, seed)`` the reference does not complete is replaced, at the
    same place in its block, by ``(track, spare_seed_base + j)`` for the smallest
    ``j`` in ``0 .. tries - 1`` whose task is not in the block and which the reference
    completes; if none is, the task is dropped. Both are counted in the report.

    Attributes:
        spare_seed_base: first reset seed of the reserved replacement range.
        tries: spare seeds tried per infeasible task.
        required: the fraction of drawn tasks the reference must complete on ``gated``.
        gated: tiers on which ``required`` is checked (and reported).
        ignore_kwargs: env keyword arguments that cannot change the reference's outcome
            on this env (it never reads the observation, and the env terminates on ground
            truth), dropped so that it runs batched.
    """

    spare_seed_base: int = 100_000
    tries: int = 8
    required: float = 0.975
    gated: tuple[str, ...] = ("c", "d")
    ignore_kwargs: tuple[str, ...] = ("centroid_method", "obs_mode")


@dataclass(frozen=True)
class Shift:
    """One robustness curve of a shift tier.

    Attributes:
        what: what is shifted.
        unit: the unit of the sizes.
        sizes: the curve's sizes; the first is the nominal robot.
    """

    what: str
    unit: str
    sizes: tuple[Any, ...]


@dataclass(frozen=True)
class TieredProtocol:
    """A protocol as data: what the runner runs and the report reports.

    Attributes:
        name: its name on the command line (``"v3"``).
        version: the protocol version written into rows.
        env_id: the env every block runs on.
        result_set: the result set's directory name under ``out_dir``.
        tiers: tier name -> title.
        blocks: tier name -> its blocks (full scale).
        entries: the built-in entries it scores.
        families: entry name -> ``classical``, ``learned`` or ``diagnostic`` (any other
            name is ``learned``).
        shifts: the robustness curves (shift name -> :class:`Shift`) of ``shift_tier``.
        shift_tier: the tier whose blocks are the curves' points.
        feasibility: the screening rule, or None (no screening).
        verdict_tiers: the tiers on which a learned entry must beat the strongest
            classical one.
        verdict_poi: the probability of improvement it must pass.
        poi_half_width: the target half-width of the 95 % interval of P(improvement)
            between the two leading entries of a tier (sized by power).
        header: lines of the README under its title (what the protocol is).
        rules: where its rules and sizes are documented (a module path).
        report: the layout of its result set (a key of
            :data:`amr_gym.bench.report.LAYOUTS`).
        scaler: ``(tier, scale) -> blocks``, the protocol's own rule for a reduced run
            (None: :meth:`Block.scaled`).
        block_major: run every entry on a block before the next block (they share its
            vector env), rather than every block of an entry before the next entry.
        row_labels: label every row with its block (tier, conditions, shift, member,
            observation mode, family, world); a v1 protocol's rows are the entry's as
            they come (v1's columns).
    """

    name: str
    version: str
    env_id: str
    result_set: str
    tiers: Mapping[str, str]
    blocks: Mapping[str, tuple[Block, ...]]
    entries: tuple[str, ...]
    families: Mapping[str, str]
    shifts: Mapping[str, Shift] = field(default_factory=dict)
    shift_tier: str = "d"
    feasibility: FeasibilityRule | None = None
    verdict_tiers: tuple[str, ...] = ("c", "d")
    verdict_poi: float = 0.75
    poi_half_width: float = 0.1
    header: tuple[str, ...] = ()
    rules: str = ""
    report: str = "tiered"
    scaler: Callable[[str, float], tuple[Block, ...]] | None = None
    block_major: bool = False
    row_labels: bool = True

    def family_of(self, entry: str) -> str:
        """The family of an entry name (``learned`` if the protocol does not name it)."""
        return self.families.get(entry, "learned")

    def check_tiers(self, names: str | Sequence[str] | None) -> tuple[str, ...]:
        """``names`` (a list, or ``"a,b"``; None: every tier) as a tuple of tier names.

        Raises:
            ValueError: naming the unknown tier and the ones allowed.
        """
        if names is None:
            return tuple(self.tiers)
        return tier_names(names, self.tiers, f" of protocol {self.name}")

    def tier_blocks(self, tier: str, *, scale: float = 1.0) -> tuple[Block, ...]:
        """The blocks of ``tier``; ``scale`` < 1 keeps that fraction of each block's tasks
        per track family (tests).

        Raises:
            ValueError: an unknown tier or a scale outside (0, 1].
        """
        (tier,) = self.check_tiers((tier,))
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"scale must be in (0, 1], got {scale!r}")
        blocks = self.blocks[tier]
        if scale == 1.0:
            return blocks
        if self.scaler is not None:
            return self.scaler(tier, scale)
        return tuple(b.scaled(scale) for b in blocks)

    def tested_tracks(self, tiers: Sequence[str] | None = None) -> tuple[str, ...]:
        """Every track the given tiers test on."""
        names: dict[str, None] = {}
        for tier in self.check_tiers(tiers):
            for block in self.blocks[tier]:
                names.update(dict.fromkeys(block.tracks))
        return tuple(names)


#: Protocols by name: the ``module:function`` that builds each (imported on first use, so
#: that this module imports no protocol's definition). v1's (``default``, ``tiny``) take
#: the plant.
PROTOCOLS: dict[str, str] = {
    "default": "amr_gym.bench.protocol:default_protocol",
    "tiny": "amr_gym.bench.protocol:tiny_protocol",
    "v2": "amr_gym.bench.protocol_v2:protocol_v2",
    "v3": "amr_gym.bench.protocol_v3_data:protocol_v3",
}


@functools.cache
def protocol_by_name(name: str, plant: str | None = None) -> TieredProtocol:
    """The protocol ``name`` of :data:`PROTOCOLS` (built once); ``plant``: the plant of a
    v1 protocol (None: the env's default).

    Raises:
        ValueError: naming the protocols there are, or a plant for a protocol of its own.
    """
    import importlib

    if name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}: expected one of {', '.join(PROTOCOLS)}")
    module, function = PROTOCOLS[name].split(":")
    made = getattr(importlib.import_module(module), function)
    if name in V1_NAMES:
        return from_v1(made(plant))
    if plant is not None:
        raise ValueError(f"protocol {name} runs on its own plant: drop the plant")
    return made()


#: The v1 protocols of :data:`PROTOCOLS` (their builders take the plant).
V1_NAMES: tuple[str, ...] = ("default", "tiny")
#: A v1 protocol's one tier (its rows carry no tier column).
V1_TIER = "all"


def from_v1(protocol: Protocol) -> TieredProtocol:
    """A v1 :class:`~amr_gym.bench.protocol.Protocol` (every episode under one set of
    conditions) as a protocol of one tier of one block, reported as the v1 leaderboard
    (``leaderboard.md``, ``leaderboard.csv``, ``leaderboard_episodes.csv``,
    ``leaderboard.png``).
    """
    block = Block(
        V1_TIER,
        tuple(protocol.episodes),
        dict(protocol.conditions),
        env_id=protocol.env_id,
        version=protocol.version,
        name=protocol.name,
        plant=protocol.plant,
    )
    return TieredProtocol(
        name=protocol.name,
        version=protocol.version,
        env_id=protocol.env_id,
        result_set=V1_RESULT_SET,
        tiers={V1_TIER: "every episode of the protocol"},
        blocks={V1_TIER: (block,)},
        entries=V1_ENTRIES,
        families={},
        report="v1",
        rules="amr_gym/bench/protocol.py",
        row_labels=False,
    )


def world_digest(world: Mapping[str, Any] | None, robot: Any = None, camera: Any = None) -> str:
    """A short digest of a drawn world (reset's ``info["conditions"]``), or of the fixed
    robot and camera of an env that draws none: equal worlds give equal digests.
    """
    from dataclasses import asdict, is_dataclass

    def plain(x):
        return asdict(x) if is_dataclass(x) else x

    data = dict(world) if world else {"robot": plain(robot), "camera": plain(camera)}
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]
