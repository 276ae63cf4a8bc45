"""The evaluation protocol of the benchmark: which tracks train, which test, with which
seeds and noise, and what every result row records.

Split (protocol version 1):

| split      | tracks                                          | used for                       |
|------------|-------------------------------------------------|--------------------------------|
| train      | ``generated-0`` .. ``generated-199``            | training learned policies      |
| validation | ``generated-500`` .. ``generated-503``          | periodic evaluation, selection |
| test       | ``competition``, ``generated-1000`` .. ``-1007`` | the leaderboard (held out)    |

The ``competition`` track (the paper's figure-8 road) is never a training track: it has a
tighter curve (the inner line of its second loop, radius 1.75 m) and curvature of both
signs, which no single generated track has. Classical designs may use the training
tracks for tuning too, never the test tracks.

Conditions: the env's noise settings are opt-in (off by default in ``AMRTrack-v0``); the
protocol turns them on, so the evaluation seeds matter: Gaussian measurement noise of
1 px standard deviation on the centroid and a start offset drawn uniformly from
+-10 px. Every test episode is seeded, ``env.reset(seed=s)`` for ``s`` in
:data:`EVAL_SEEDS`; the same controller gives the same rows every time.

Plant: the protocol runs on one plant, the env's default, resolved when the protocol is
built and written into every row (:func:`default_plant`).

This module imports no gymnasium at import time.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import amr_gym

#: Version of this protocol; bump it when the split, the seeds or the conditions change.
PROTOCOL_VERSION = "1"

#: The env id (with its version) every row names.
ENV_ID = "AMRTrack-v0"

#: Procedurally generated training tracks.
TRAIN_TRACKS: tuple[str, ...] = tuple(f"generated-{i}" for i in range(200))

#: Generated tracks for evaluation during training (model selection), not for testing.
VALIDATION_TRACKS: tuple[str, ...] = tuple(f"generated-{i}" for i in range(500, 504))

#: Held-out test tracks of the leaderboard.
TEST_TRACKS: tuple[str, ...] = ("competition",) + tuple(f"generated-{i}" for i in range(1000, 1008))

#: Seeds of ``env.reset`` for every test episode.
EVAL_SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)

#: Built-in entries of the leaderboard, in the order they are listed.
DEFAULT_ENTRIES: tuple[str, ...] = ("P", "lead", "PID", "PPO")

#: Name of the leaderboard's result-set directory under ``out_dir``.
RESULT_SET = "leaderboard"

#: Noise of the protocol: keyword arguments of ``AMRTrack-v0``.
CONDITIONS: dict[str, float] = {"measurement_noise_px": 1.0, "start_offset_px": 10.0}


def default_plant() -> str:
    """The ``plant`` default of :class:`amr_gym.envs.amr_track.AMRTrackEnv` (read, not repeated)."""
    from amr_gym.envs.amr_track import AMRTrackEnv

    return inspect.signature(AMRTrackEnv.__init__).parameters["plant"].default


@dataclass(frozen=True)
class Protocol:
    """A set of test episodes and the conditions they run under.

    Args:
        tracks: track names, one episode per (track, seed).
        seeds: seeds of ``env.reset``.
        conditions: noise keyword arguments of the env.
        plant: the plant; None means the env's default (resolved in ``__post_init__``).
        name: a label for result files (``"default"``, ``"tiny"``).
        version: the protocol version written into rows.
        env_id: the env the episodes run on (rows name it).
        pairs: an explicit ``(track, seed)`` task list (None: every track with every
            seed); its tracks and seeds must be among ``tracks`` and ``seeds``.

    >>> p = default_protocol()
    >>> len(p.episodes), p.episodes[:2]
    (45, [('competition', 0), ('competition', 1)])
    >>> p.env_kwargs == {"plant": default_plant(), **CONDITIONS}
    True
    """

    tracks: tuple[str, ...] = TEST_TRACKS
    seeds: tuple[int, ...] = EVAL_SEEDS
    conditions: dict[str, float] = field(default_factory=lambda: dict(CONDITIONS))
    plant: str | None = None
    name: str = "default"
    version: str = PROTOCOL_VERSION
    env_id: str = ENV_ID
    pairs: tuple[tuple[str, int], ...] | None = None

    def __post_init__(self) -> None:
        if self.plant is None:
            object.__setattr__(self, "plant", default_plant())
        object.__setattr__(self, "tracks", tuple(self.tracks))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if not self.tracks or not self.seeds:
            raise ValueError(
                f"a protocol needs tracks and seeds, got tracks={self.tracks}, seeds={self.seeds}"
            )
        leaked = sorted(set(self.tracks) & set(TRAIN_TRACKS))
        if leaked:
            raise ValueError(f"test tracks overlap the training split: {', '.join(leaked)}")
        if self.pairs is not None:
            pairs = tuple((str(t), int(s)) for t, s in self.pairs)
            stray = [p for p in pairs if p[0] not in self.tracks or p[1] not in self.seeds]
            if stray:
                raise ValueError(f"task {stray[0]} is not among the protocol's tracks and seeds")
            object.__setattr__(self, "pairs", pairs)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make(ENV_ID, track=..., **env_kwargs)``."""
        return {"plant": self.plant, **self.conditions}

    @property
    def episodes(self) -> list[tuple[str, int]]:
        """Every (track, seed) pair, in order."""
        if self.pairs is not None:
            return list(self.pairs)
        return [(t, s) for t in self.tracks for s in self.seeds]

    def row_fields(self) -> dict[str, Any]:
        """What every result row records about the protocol."""
        return {
            "env_id": self.env_id,
            "package_version": amr_gym.__version__,
            "protocol": self.name,
            "protocol_version": self.version,
            "measurement_noise_px": self.conditions.get("measurement_noise_px", 0.0),
            "start_offset_px": self.conditions.get("start_offset_px", 0.0),
        }

    def describe(self) -> dict[str, Any]:
        """The protocol as plain data (for JSON files and the leaderboard header)."""
        return {
            **self.row_fields(),
            "plant": self.plant,
            "tracks": list(self.tracks),
            "seeds": list(self.seeds),
        }


def default_protocol(plant: str | None = None) -> Protocol:
    """The leaderboard's protocol: 9 held-out tracks x 5 seeds, with noise."""
    return Protocol(plant=plant)


def tiny_protocol(plant: str | None = None) -> Protocol:
    """A quick protocol for tests: the competition track and one generated test track,
    one seed each, same conditions.
    """
    return Protocol(tracks=TEST_TRACKS[:2], seeds=EVAL_SEEDS[:1], plant=plant, name="tiny")


def protocol_by_name(name: str, plant: str | None = None) -> Protocol:
    """``"default"`` or ``"tiny"``."""
    makers = {"default": default_protocol, "tiny": tiny_protocol}
    if name not in makers:
        raise ValueError(f"unknown protocol {name!r}: expected one of {', '.join(makers)}")
    return makers[name](plant)


def split_of(track: str, splits: Sequence[tuple[str, Sequence[str]]] | None = None) -> str:
    """Which split a track name belongs to: ``"train"``, ``"validation"``, ``"test"`` or
    ``"none"``.
    """
    splits = splits or (
        ("train", TRAIN_TRACKS),
        ("validation", VALIDATION_TRACKS),
        ("test", TEST_TRACKS),
    )
    for label, names in splits:
        if track in names:
            return label
    return "none"
