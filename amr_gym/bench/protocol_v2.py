"""Protocol version 2: five tiers that separate what an entry learned from what it was
shown (issue 14).

Tiers (each a table of ``results/leaderboard_v2/``):

| tier | what varies                              | tracks                      | seeds | episodes |
|------|------------------------------------------|-----------------------------|-------|----------|
| a    | held-out tracks of training families     | 6 per training family = 30  | 2     | 60       |
| b    | held-out families (Procgen-style)        | 15 per held-out family = 30 | 2     | 60       |
| c    | robots, disturbances of ``randomized``   | tier (a)'s 30, raster image | 2     | 60       |
| d    | one dynamics shift at a time, 4 sizes    | 2 per training family = 10  | 1     | 280      |
| e    | the paper's experiment                   | ``competition``, 1 + 32     | 5, 1  | 5 + 32   |

Families. Training families :data:`V2_TRAIN_FAMILIES` (``generated``, ``sbend``,
``hairpin``, ``straights``, ``clothoid``); held-out families :data:`V2_HELDOUT_FAMILIES`
(``figure8``: curvature of both signs and a crossing; ``open``: lane changes, a line
that steps sideways, no lap). The generalisation gap is tier (a) minus tier (b).
``competition`` and the ``pro`` family are **calibration targets, not test tracks**: the
kinematic plant was calibrated (commit 6140b42) so that P loses competition's lap and the
lead completes it, and ``pro`` tracks are drawn to look like competition. Tier (e) reports
that outcome as "the paper's experiment": on the nominal robot, and over the calibration
ensemble (:mod:`amr_gym.plants.ensemble`; the P and lead outcome over all 259 robots is
``results/conditions/ensemble_laps.csv``), never as a held-out result.

Splits for learned entries (train on these only; select on validation):

- train: every ``<family>-<seed>`` of :data:`V2_TRAIN_FAMILIES` with ``seed`` in
  :data:`V2_TRAIN_SEEDS` (0-499; the v1 training tracks ``generated-0..199`` are among
  them, v1's validation 500-503 and test 1000-1007 are not), under
  :data:`V2_TRAIN_CONDITIONS` (``"randomized"``, tier (c)'s distribution; the env's
  keyword arguments are :data:`V2_TRAIN_ENV_KWARGS`, tier (c)'s);
- validation: :data:`V2_VALIDATION_TRACKS` (seeds 2000-2009 of the training families) under
  the same conditions;
- test: tiers (a)-(d), seeds from :data:`V2_TEST_SEED_BASE` (3000) up; no learned entry may
  see a held-out family (``figure8``, ``open``) or a shifted robot before the test.

The classroom's hidden tracks (:func:`amr_gym.classroom.secret.hidden_tracks`) use every
family with seeds from ``HIDDEN_SEED_BASE`` (10**6) up; every public v2 seed is below it,
so no v2 track is a hidden one (``tests/test_protocol_v2.py`` checks both).

Conditions. Every tier keeps v1's noise (1 px centroid noise, start offset +-10 px).
Tier (c) runs ``conditions="randomized"`` with the raster centroid
(``centroid_method="raster"``), so that its ``"paper"`` disturbances (shadows, flaws, worn
paint) reach the centroid; the fast centroid would not see them. Raster episodes cost about
10x a fast one, which is why tier (c) has 60 episodes and tier (d)'s disturbance curve 10
tracks. Tier (d) shifts one parameter of the nominal robot at a time, from nominal to well
beyond the randomized range (:data:`SHIFTS`): speed x1-1.45, motor lag x1-4, latency +0-3
frames, dead-zone 0.1-0.7 V, wheel base x1-1.45, centroid noise 1-12 px, and the floor
disturbance presets none/mild/paper/strong (shadows, flaws and paint gaps; raster
centroid). A shifted robot is a fixed ``robot=`` of the env (the degenerate
:class:`~amr_gym.plants.conditions.Conditions` with one range of zero width): plain data,
so user entries in their own process get the same worlds, and batchable today.

Scores (:mod:`amr_gym.bench.stats`). Both are reported for every tier:

- completion: laps completed (0 or 1 per episode; an open road counts as a lap when its end
  is reached);
- tracking: the lap-equivalent error ``e = sqrt(c rms^2 + (1 - c) 160^2)`` px (a line lost
  after a fraction ``c`` of the lap is charged half the image for the rest). Its normalised
  score is ``1 - e / 160`` (0 = line lost at once, 1 = no error) for the rliable statistics,
  because the per-track reference normalisation (0 = P, 1 = best classical) is undefined on
  the many tracks where P is within 1 px of the best; the tables give the tier-level
  reference score ``(e_P - e) / (e_P - e_best)`` too (0 = P, 1 = best classical entry).

Statistics: rliable's stratified bootstrap over tracks (and training seeds, column
``train_seed``, where an entry has several), never over replicate episodes; a task is a
track, in tier (d) a (shift, size, track) triple.

Size (power). From protocol v1's episodes (``results/leaderboard``, 8 generated test
tracks), the variance across tracks of the per-track difference of two entries'
lap-equivalent errors is 3.7 px^2 for PID - PPO (close entries) and 95-125 px^2 for PPO or
PID against the lead (one loses lines the other keeps). With
:func:`~amr_gym.bench.stats.ci_half_width` (one run, replicates averaged): 30 tracks give
a 95 % half-width of 0.7 px for close entries and 3.5-4.0 px for the worst pairs (20
tracks: 1.1 and 4.3-4.9 px); :func:`~amr_gym.bench.stats.tasks_needed` for 2 px asks 5 and
101-121 tracks. 30 tracks per tier (a)-(c) therefore separate differences of 1 px between
close entries and of about 4 px between entries of different failure modes; the tier
report recomputes the achieved half-widths from the v2 episodes themselves. Seeds are few
(2) because a classical entry's replicates differ only by 1 px of noise and the start
offset: the v1 cell variance is 0.03-5 px^2. Tier (d) has 280 cells per entry; a curve
point (10 tracks) separates about 5 px.

This module imports no gymnasium at import time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from amr_gym.bench.protocol import CONDITIONS as V1_CONDITIONS
from amr_gym.bench.protocol import ENV_ID
from amr_gym.bench.protocols import (  # noqa: F401  (calibration_id: re-exported)
    Block,
    Shift,
    TieredProtocol,
    calibration_id,
    tier_names,
)

#: Version of this protocol; bump it when a tier, a split or a condition changes.
PROTOCOL_VERSION = "2"

#: Families whose tracks train learned entries (and tier (a) tests on new seeds of).
V2_TRAIN_FAMILIES: tuple[str, ...] = ("generated", "sbend", "hairpin", "straights", "clothoid")
#: Families no entry trains or tunes on (tier (b)).
V2_HELDOUT_FAMILIES: tuple[str, ...] = ("figure8", "open")
#: Calibration targets: not test tracks of v2 (module docstring).
CALIBRATION_TRACKS: tuple[str, ...] = ("competition",)
CALIBRATION_FAMILIES: tuple[str, ...] = ("pro",)

#: Track seeds of the training split (per training family).
V2_TRAIN_SEEDS: tuple[int, ...] = tuple(range(500))
#: Track seeds of the validation split (per training family).
V2_VALIDATION_SEEDS: tuple[int, ...] = tuple(range(2000, 2010))
#: First track seed of the test tiers.
V2_TEST_SEED_BASE = 3000
#: Conditions of the training and validation splits (tier (c)'s distribution).
V2_TRAIN_CONDITIONS = "randomized"
V2_VALIDATION_CONDITIONS = "randomized"

#: Env keyword arguments of training and validation: tier (c)'s (v1's noise, the
#: ``randomized`` conditions, the raster centroid that sees the disturbances; an image
#: policy adds ``obs_mode="image"``).
V2_TRAIN_ENV_KWARGS: dict[str, Any] = {
    **V1_CONDITIONS,
    "conditions": V2_TRAIN_CONDITIONS,
    "centroid_method": "raster",
}

#: Training tracks: every training family x every training seed.
V2_TRAIN_TRACKS: tuple[str, ...] = tuple(
    f"{f}-{s}" for f in V2_TRAIN_FAMILIES for s in V2_TRAIN_SEEDS
)
#: Validation tracks (model selection during training).
V2_VALIDATION_TRACKS: tuple[str, ...] = tuple(
    f"{f}-{s}" for f in V2_TRAIN_FAMILIES for s in V2_VALIDATION_SEEDS
)

#: Tier sizes: test tracks per family and reset seeds.
TRACKS_PER_TRAIN_FAMILY = 6
TRACKS_PER_HELDOUT_FAMILY = 15
CURVE_TRACKS_PER_FAMILY = 2
EVAL_SEEDS: tuple[int, ...] = (0, 1)
CURVE_SEEDS: tuple[int, ...] = (0,)
PAPER_SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)
#: Ensemble members of tier (e)'s ensemble block (the file's first ones; all 259 are in
#: ``results/conditions/ensemble_laps.csv`` for P and lead).
PAPER_ENSEMBLE_MEMBERS = 32

#: Tier (d): name -> (what, unit, sizes); sizes[0] is the nominal robot.
SHIFTS: dict[str, tuple[str, str, tuple[Any, ...]]] = {
    "speed": ("nominal speed", "x nominal", (1.0, 1.15, 1.3, 1.45)),
    "motor_lag": ("motor time constant", "x nominal", (1.0, 2.0, 3.0, 4.0)),
    "latency": ("extra latency", "frames", (0, 1, 2, 3)),
    "dead_zone": ("motor dead-zone", "V", (0.1, 0.3, 0.5, 0.7)),
    "wheel_base": ("wheel base", "x nominal", (1.0, 1.15, 1.3, 1.45)),
    "noise": ("centroid noise", "px std", (1.0, 4.0, 8.0, 12.0)),
    "shadows": ("floor disturbances", "preset", ("none", "mild", "paper", "strong")),
}

#: Entry name -> family (``classical``, ``learned``, ``diagnostic``): who the verdict
#: compares; any other name is ``learned`` (:func:`family_of`). Extend it for new entries.
ENTRY_FAMILIES: dict[str, str] = {
    "P": "classical",
    "lead": "classical",
    "PID": "classical",
    "LQG": "classical",
    "LQG-delay": "classical",
    "feedforward": "diagnostic",
    "PPO": "learned",
    "PPO-DR": "learned",
    "RPPO": "learned",
    "PPO-CNN": "learned",
}


def family_of(name: str) -> str:
    """The family of an entry name (:data:`ENTRY_FAMILIES`, else ``"learned"``)."""
    return ENTRY_FAMILIES.get(name, "learned")


def size_key(size: Any) -> str:
    """A shift size as the curves name it (``2.0``, ``"2"`` and ``2`` are ``"2"``)."""
    try:
        return f"{float(size):g}"
    except (TypeError, ValueError):
        return str(size)


#: Tier names and their titles.
TIERS: dict[str, str] = {
    "a": "held-out tracks of the training families",
    "b": "held-out families",
    "c": "randomised robots and disturbances (training distribution)",
    "d": "shifted dynamics (robustness curves)",
    "e": "the paper's experiment (competition; a calibration target, not a test)",
}


def check_tiers(names) -> tuple[str, ...]:
    """``names`` as a tuple of tier names; raises ``ValueError`` naming a bad one."""
    return tier_names(names, TIERS)


def _test_tracks(families: tuple[str, ...], per_family: int) -> tuple[str, ...]:
    seeds = range(V2_TEST_SEED_BASE, V2_TEST_SEED_BASE + per_family)
    return tuple(f"{f}-{s}" for f in families for s in seeds)


def block(
    tier: str,
    tracks: Sequence[str],
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    labels: dict[str, Any] | None = None,
) -> Block:
    """A v2 block: every track with every seed, under ``env_kwargs``, on ``AMRTrack-v0``
    (its rows name the protocol ``v2-<tier>``).
    """
    episodes = tuple((t, int(s)) for t in tracks for s in seeds)
    return Block(tier, episodes, dict(env_kwargs or {}), dict(labels or {}), ENV_ID, "2")


def _base() -> dict[str, Any]:
    return dict(V1_CONDITIONS)


def _shift_block(name: str, size, tracks: tuple[str, ...], seeds: tuple[int, ...]) -> Block:
    from amr_gym.plants.base import RobotParameters

    robot = asdict(RobotParameters())
    kwargs = _base()
    if name == "speed":
        robot["nominal_speed"] *= size
    elif name == "motor_lag":
        robot["motor_time_constant"] *= size
    elif name == "latency":
        robot["latency_frames"] += size
    elif name == "dead_zone":
        robot["dead_zone"] = size
    elif name == "wheel_base":
        robot["wheel_base"] *= size
    elif name == "noise":
        kwargs["measurement_noise_px"] = float(size)
    elif name == "shadows":
        kwargs.update(centroid_method="raster", disturbances=size)
    if name not in ("noise", "shadows"):
        kwargs["robot"] = robot
    labels = {"shift": name, "shift_size": size, "conditions": f"{name}={size}"}
    return block("d", tracks, seeds, kwargs, labels)


def tier_blocks(tier: str, *, scale: float = 1.0) -> tuple[Block, ...]:
    """The blocks of ``tier``; ``scale`` < 1 shrinks the track counts (for tests).

    Raises:
        ValueError: for an unknown tier or a scale outside (0, 1].
    """
    (tier,) = check_tiers((tier,))
    if not 0.0 < scale <= 1.0:
        raise ValueError(f"scale must be in (0, 1], got {scale!r}")

    def n(count: int) -> int:
        return max(1, round(count * scale))

    train = _test_tracks(V2_TRAIN_FAMILIES, n(TRACKS_PER_TRAIN_FAMILY))
    if tier == "a":
        return (block("a", train, EVAL_SEEDS, _base()),)
    if tier == "b":
        held = _test_tracks(V2_HELDOUT_FAMILIES, n(TRACKS_PER_HELDOUT_FAMILY))
        return (block("b", held, EVAL_SEEDS, _base()),)
    if tier == "c":
        kwargs = dict(V2_TRAIN_ENV_KWARGS)
        return (block("c", train, EVAL_SEEDS, kwargs, {"conditions": "randomized"}),)
    if tier == "d":
        curve = _test_tracks(V2_TRAIN_FAMILIES, n(CURVE_TRACKS_PER_FAMILY))
        return tuple(
            _shift_block(name, size, curve, CURVE_SEEDS)
            for name, (_, _, sizes) in SHIFTS.items()
            for size in sizes
        )
    from amr_gym.plants.ensemble import load_ensemble

    blocks = [block("e", CALIBRATION_TRACKS, PAPER_SEEDS, _base())]
    for member in load_ensemble()[: n(PAPER_ENSEMBLE_MEMBERS)]:
        kwargs = {**_base(), "robot": asdict(member.robot), "camera": asdict(member.camera)}
        labels = {"conditions": "ensemble", "member": member.index}
        blocks.append(block("e", CALIBRATION_TRACKS, (0,), kwargs, labels))
    return tuple(blocks)


def tested_tracks(tiers=tuple(TIERS)) -> tuple[str, ...]:
    """Every track the given tiers test on (tier (e)'s calibration track included)."""
    names: dict[str, None] = {}
    for tier in check_tiers(tiers):
        for block in tier_blocks(tier):
            names.update(dict.fromkeys(block.tracks))
    return tuple(names)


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

#: Name of the result set under ``out_dir``.
RESULT_SET = "leaderboard_v2"


def _scaled(tier: str, scale: float) -> tuple[Block, ...]:
    return tier_blocks(tier, scale=scale)


def protocol_v2() -> TieredProtocol:
    """Protocol v2 (module docstring) as data: its tiers' blocks, run block by block
    (every entry on a block before the next), reported in the ``v2`` layout; a reduced
    run shrinks the track counts per family (:func:`tier_blocks`).
    """
    return TieredProtocol(
        name="v2",
        version=PROTOCOL_VERSION,
        env_id=ENV_ID,
        result_set=RESULT_SET,
        tiers=TIERS,
        blocks={t: tier_blocks(t) for t in TIERS},
        entries=V2_ENTRIES,
        families=ENTRY_FAMILIES,
        shifts={n: Shift(*v) for n, v in SHIFTS.items()},
        rules="amr_gym/bench/protocol_v2.py",
        report="v2",
        scaler=_scaled,
        block_major=True,
    )


def describe() -> dict[str, Any]:
    """The protocol as plain data (for the result set's header)."""
    return {
        "env_id": ENV_ID,
        "protocol_version": PROTOCOL_VERSION,
        "calibration_id": calibration_id(),
        "train_families": list(V2_TRAIN_FAMILIES),
        "heldout_families": list(V2_HELDOUT_FAMILIES),
        "calibration_targets": list(CALIBRATION_TRACKS) + [f"{f}-*" for f in CALIBRATION_FAMILIES],
        "train_seeds": [V2_TRAIN_SEEDS[0], V2_TRAIN_SEEDS[-1]],
        "validation_seeds": [V2_VALIDATION_SEEDS[0], V2_VALIDATION_SEEDS[-1]],
        "test_seed_base": V2_TEST_SEED_BASE,
        "train_conditions": V2_TRAIN_CONDITIONS,
    }
