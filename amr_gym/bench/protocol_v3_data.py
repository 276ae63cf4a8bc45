"""Protocol v3 as data (issue 20): v2's five tiers on ``AMRTrack-v1``, with a randomised
tier of distinct worlds, robustness curves run to PID's failure, tasks screened by the
privileged feasibility reference, and tiers sized by power. The generic runner
(:mod:`amr_gym.bench.runner`) and report (:mod:`amr_gym.bench.report`) run it:
``amr-gym leaderboard --protocol v3``.

| tier | what varies                           | tasks (track, reset seed)              | tasks |
|------|---------------------------------------|----------------------------------------|-------|
| a    | held-out tracks of training families  | 24 per training family, seed 0         | 120   |
| b    | held-out families                     | 60 per held-out family, seed 0         | 120   |
| c    | a world per task (``randomized``)     | tier (a)'s 120 tracks, seed 1, raster  | 120   |
| d    | one dynamics shift at a time          | 2 per training family x curve points   | 10/pt |
| e    | the paper's experiment                | ``competition``, 5 seeds + 32 robots   | 37    |

Env. ``AMRTrack-v1`` (ground-truth termination, undetected frames hold the last centroid,
a world per (track, seed)); v1's noise (1 px, start offset +-10 px) on every tier.

Splits. Learned entries train on v2's splits (:data:`~amr_gym.bench.protocol_v2.V2_TRAIN_TRACKS`,
seeds 0-499, and validate on seeds 2000-2009). v3 tests on track seeds from
:data:`V3_TEST_SEED_BASE` (4000), disjoint from training, validation and v2's test tracks
(seeds 3000-3014) and below the classroom's hidden seeds (10**6).

Tier (c). Every task is its own world: on ``AMRTrack-v1`` the world is drawn from the
reset seed and the track together, so 120 (track, seed) tasks give 120 robots, motors,
frame effects and floors (the ``world`` column of ``episodes.csv`` is a digest of
reset's ``info["conditions"]``; the report counts the distinct ones). Raster centroid,
so that the floor disturbances reach the centroid.

Tier (d). Four curves run until PID completes fewer than half of the laps
(:data:`V3_SHIFTS`; latency in **total** frames, the nominal robot has 2), plus v2's
dead-zone, wheel-base and noise curves. The sizes were picked by running PID on the
validation tracks (:func:`pid_curve`, never a test track) and frozen here. PID's laps on
the 50 validation tracks (``AMRTrack-v1``, nominal robot otherwise): latency 2-5 frames
100 %, 6 frames 0 %; motor lag x1-x6 100 %, x8 98 %, x10 2 %; speed x1-x1.45 100 %,
x1.6 62 %, x1.75 0 %; lag and latency together 1x/2f-3x/4f 100 %, 4x/5f 0 %. v2's floor
disturbance curve is not repeated: tier (c) draws a floor per task, and on v1 a shadow is
an observation event, not an end.

Feasibility. Every task is screened by the privileged reference
(:mod:`amr_gym.bench.feasibility`) under :data:`V3_FEASIBILITY`; an infeasible task is
replaced by the next spare reset seed of the reserved range from 100000 (the rule:
:class:`~amr_gym.bench.protocols.FeasibilityRule`). On tiers (c) and (d) the reference
must complete at least 97.5 % of the drawn tasks; the report gives the fraction and the
replacements. Measured on the full protocol (``python -c "from amr_gym.bench import
runner, protocols; p = protocols.protocol_by_name('v3'); runner.screen_blocks(p, p.tiers,
1.0)"``, 227 s on a loaded 2-core machine): (a) 120/120, (b) 120/120, (c) 119/120
(99.2 %; ``sbend-4023`` seed 1 replaced by seed 100000), (d) 330/330, (e) 37/37; tier (c)
holds 120 distinct worlds.

Size (power). A task is a (track, seed) pair (in (d) a (shift, size, track) triple); the
probability of improvement of X over Y is a mean over tasks of a per-task score in
[0, 1] (Mann-Whitney), so with ``n`` tasks of per-task variance ``v`` its 95 % half-width
is about ``1.96 sqrt(v / n)`` (:func:`poi_tasks_needed`). From v2's episodes
(``results/leaderboard_v2``), the two leading entries of tier (c) (LQG, PPO-DR) have
``v = 0.259`` (100 tasks for +-0.1), of tier (d) (PID, LQG) ``v = 0.219`` (85 tasks); a
score in [0, 1] has ``v <= 1/4`` (97 tasks). Tiers (a)-(c) have 120 tasks (at most
+-0.089 for ``v = 1/4``), tier (d) 330. Tier (e) is the paper's experiment and keeps v2's
size; it is not sized by power. The report gives the width achieved on every tier.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

from amr_gym.bench.protocol import CONDITIONS as V1_CONDITIONS
from amr_gym.bench.protocol_v2 import (
    CALIBRATION_TRACKS,
    PAPER_ENSEMBLE_MEMBERS,
    PAPER_SEEDS,
    V2_HELDOUT_FAMILIES,
    V2_TRAIN_FAMILIES,
    V2_VALIDATION_TRACKS,
)
from amr_gym.bench.protocol_v2 import ENTRY_FAMILIES as V2_ENTRY_FAMILIES
from amr_gym.bench.protocols import Block, FeasibilityRule, Shift, TieredProtocol

PROTOCOL_VERSION = "3"
ENV_ID = "AMRTrack-v1"
RESULT_SET = "leaderboard_v3"

#: First track seed of v3's test tiers (v2 tests on 3000-3014).
V3_TEST_SEED_BASE = 4000
TRACKS_PER_TRAIN_FAMILY = 24
TRACKS_PER_HELDOUT_FAMILY = 60
CURVE_TRACKS_PER_FAMILY = 2
#: Reset seed of tiers (a), (b) and (d); tier (c) uses another, so that its worlds are
#: not tier (a)'s starts.
EVAL_SEED = 0
WORLD_SEED = 1

V3_ENTRIES: tuple[str, ...] = (
    "P",
    "lead",
    "PID",
    "LQG",
    "LQG-delay",
    "feedforward",
    "PPO",
    "PPO-DR",
    "RPPO",
    "PPO-CNN",
    "PPO-hist",
    "PPO-residual",
    "RPPO-hist",
)

#: v2's entry families (LQG-delay among the classical ones) and issue 22's learned entries.
ENTRY_FAMILIES: dict[str, str] = {
    **V2_ENTRY_FAMILIES,
    "PPO-hist": "learned",
    "PPO-residual": "learned",
    "RPPO-hist": "learned",
}

TIERS: dict[str, str] = {
    "a": "held-out tracks of the training families",
    "b": "held-out families",
    "c": "a randomised world per task (robots, motors, frames, floors)",
    "d": "shifted dynamics (robustness curves to PID's failure)",
    "e": "the paper's experiment (competition; a calibration target, not a test)",
}

#: Tier (d)'s curves; sizes[0] is the nominal robot. ``lag_latency`` shifts both at once:
#: ``"<lag factor>x/<total frames>f"``.
V3_SHIFTS: dict[str, Shift] = {
    "latency": Shift("latency (total)", "frames", (2, 3, 4, 5, 6)),
    "motor_lag": Shift("motor time constant", "x nominal", (1.0, 2.0, 4.0, 6.0, 8.0, 10.0)),
    "speed": Shift("nominal speed", "x nominal", (1.0, 1.15, 1.3, 1.45, 1.6, 1.75)),
    "lag_latency": Shift(
        "motor lag and latency", "x lag / total frames", ("1x/2f", "2x/3f", "3x/4f", "4x/5f")
    ),
    "dead_zone": Shift("motor dead-zone", "V", (0.1, 0.3, 0.5, 0.7)),
    "wheel_base": Shift("wheel base", "x nominal", (1.0, 1.15, 1.3, 1.45)),
    "noise": Shift("centroid noise", "px std", (1.0, 4.0, 8.0, 12.0)),
}

#: The screening rule (:class:`~amr_gym.bench.protocols.FeasibilityRule`).
V3_FEASIBILITY = FeasibilityRule()


def _tracks(families, per_family: int) -> list[str]:
    seeds = range(V3_TEST_SEED_BASE, V3_TEST_SEED_BASE + per_family)
    return [f"{f}-{s}" for f in families for s in seeds]


def _base() -> dict[str, Any]:
    return dict(V1_CONDITIONS)


def shift_kwargs(name: str, size: Any) -> dict[str, Any]:
    """The env keyword arguments of one point of a curve: the nominal robot with one
    parameter shifted (``latency``: total frames).
    """
    from amr_gym.plants.base import RobotParameters

    robot = asdict(RobotParameters())
    kwargs = _base()
    if name == "lag_latency":
        lag, frames = str(size).split("x/")
        robot["motor_time_constant"] *= float(lag)
        robot["latency_frames"] = int(frames.rstrip("f"))
    elif name == "speed":
        robot["nominal_speed"] *= size
    elif name == "motor_lag":
        robot["motor_time_constant"] *= size
    elif name == "latency":
        robot["latency_frames"] = int(size)
    elif name == "dead_zone":
        robot["dead_zone"] = size
    elif name == "wheel_base":
        robot["wheel_base"] *= size
    elif name == "noise":
        kwargs["measurement_noise_px"] = float(size)
    else:
        raise ValueError(f"unknown shift {name!r}: expected one of {', '.join(V3_SHIFTS)}")
    if name != "noise":
        kwargs["robot"] = robot
    return kwargs


def _block(tier, tracks, seed, kwargs, labels=None) -> Block:
    return Block(
        tier, tuple((t, seed) for t in tracks), kwargs, labels or {}, ENV_ID, PROTOCOL_VERSION
    )


def _blocks() -> dict[str, tuple[Block, ...]]:
    from amr_gym.plants.ensemble import load_ensemble

    train = _tracks(V2_TRAIN_FAMILIES, TRACKS_PER_TRAIN_FAMILY)
    held = _tracks(V2_HELDOUT_FAMILIES, TRACKS_PER_HELDOUT_FAMILY)
    curve = _tracks(V2_TRAIN_FAMILIES, CURVE_TRACKS_PER_FAMILY)
    randomized = {**_base(), "conditions": "randomized", "centroid_method": "raster"}
    d = []
    for name, shift in V3_SHIFTS.items():
        for size in shift.sizes:
            labels = {"shift": name, "shift_size": size, "conditions": f"{name}={size}"}
            d.append(_block("d", curve, EVAL_SEED, shift_kwargs(name, size), labels))
    e = [
        Block(
            "e",
            tuple((t, s) for t in CALIBRATION_TRACKS for s in PAPER_SEEDS),
            _base(),
            {},
            ENV_ID,
            PROTOCOL_VERSION,
        )
    ]
    for member in load_ensemble()[:PAPER_ENSEMBLE_MEMBERS]:
        kwargs = {**_base(), "robot": asdict(member.robot), "camera": asdict(member.camera)}
        labels = {"conditions": "ensemble", "member": member.index}
        e.append(_block("e", CALIBRATION_TRACKS, 0, kwargs, labels))
    return {
        "a": (_block("a", train, EVAL_SEED, _base()),),
        "b": (_block("b", held, EVAL_SEED, _base()),),
        "c": (_block("c", train, WORLD_SEED, randomized, {"conditions": "randomized"}),),
        "d": tuple(d),
        "e": tuple(e),
    }


def protocol_v3() -> TieredProtocol:
    """Protocol v3 (module docstring)."""
    return TieredProtocol(
        name="v3",
        version=PROTOCOL_VERSION,
        env_id=ENV_ID,
        result_set=RESULT_SET,
        tiers=TIERS,
        blocks=_blocks(),
        entries=V3_ENTRIES,
        families=ENTRY_FAMILIES,
        shifts=V3_SHIFTS,
        feasibility=V3_FEASIBILITY,
        header=(
            f"Env `{ENV_ID}` (ground-truth termination, a world per (track, seed)); training "
            f"families {', '.join(V2_TRAIN_FAMILIES)} (v2's training split, track seeds "
            f"0-499); held-out families {', '.join(V2_HELDOUT_FAMILIES)}; test track seeds "
            f"from {V3_TEST_SEED_BASE}. `competition` is a calibration target: tier (e) is "
            "the paper's experiment. Rules and sizes: `amr_gym/bench/protocol_v3_data.py`.",
        ),
        rules="amr_gym/bench/protocol_v3_data.py",
    )


def poi_tasks_needed(variance: float = 0.25, half_width: float = 0.1, z: float = 1.96) -> int:
    """Tasks for a 95 % half-width of ``half_width`` of a mean of per-task scores of
    ``variance`` (at most 1/4 for a score in [0, 1]).

    >>> poi_tasks_needed()
    97
    """
    if not (variance > 0 and half_width > 0):
        raise ValueError(f"variance and half_width must be > 0, got {variance}, {half_width}")
    return math.ceil(variance * (z / half_width) ** 2)


def pid_curve(
    name: str, sizes, *, tracks=V2_VALIDATION_TRACKS, env_id: str = ENV_ID
) -> list[tuple[Any, float]]:
    """PID's laps completed (fraction) at each size of a shift on the **validation**
    tracks (how :data:`V3_SHIFTS`' sizes were picked; never on a test track).
    """
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.leaderboard import run_entry
    from amr_gym.bench.protocol import Protocol

    pid = load_entry("PID")
    out = []
    for size in sizes:
        p = Protocol(
            tracks=tracks,
            seeds=(EVAL_SEED,),
            conditions=shift_kwargs(name, size),
            plant="kinematic",
            env_id=env_id,
        )
        rows = run_entry(pid, p)
        out.append((size, sum(bool(r["completed"]) for r in rows) / len(rows)))
    return out
