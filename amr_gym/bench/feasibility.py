"""The privileged feasibility reference: a diagnostic that reads the simulator's true
state, not the camera, and tells whether a task can be driven at all (issue 20).

It is **not** a leaderboard entry: it never acts on ``obs``. Each step it reads the
true lateral error ``y`` (m, left positive), heading error ``psi`` (rad) and arc length
``s`` of the robot (``info["lateral_error_m"]``, ``["heading_error_rad"]``, ``["s_m"]``,
the env's ground truth, with no camera latency), the track's curvature ahead
(:meth:`~amr_gym.world.track.Track.curvature_at`) and the drawn robot (reset's
``info["conditions"]["robot"]``, else the env's robot), and commands the turn rate

    omega = v kappa(s + c_lag v tau) - k (y + (L + c_lag v tau) sin psi)

(curvature feed-forward, looked ahead by ``c_lag`` motor time constants ``tau``, plus a
feedback on the lateral error predicted ``L + c_lag v tau`` metres ahead: the motor lag
delays the turn by about ``tau``), converted to volts through
the robot's own turn gain: ``dV = omega / turn_gain`` (``turn_gain = 2 motor_gain / b``).

Its gains (:data:`REFERENCE_GAINS`) were chosen on training tracks only
(:data:`~amr_gym.bench.protocol_v2.V2_TRAIN_TRACKS`, ``conditions="randomized"``):
:func:`tune` runs a small grid and keeps the one with the most laps, then the lowest
lap-equivalent error (``python -m amr_gym.bench.feasibility``). A task it cannot complete
is *infeasible* (:func:`screen` replaces it by the protocol's rule). On a randomised
(c)-style sample of 40 tasks on validation tracks (``<family>-2000`` .. ``-2007`` of the
training families, reset seed 1, ``AMRTrack-v1``, ``randomized``, raster centroid: 40
distinct worlds) it completes 39 (97.5 %; ``hairpin-2006`` is lost at 82 % of the lap),
median RMS lateral error 2.9 mm; it completes every nominal task of protocol v3.

:func:`run_reference` runs it batched on the native vector env where the env id has one
(``gym.spec(env_id).vector_entry_point``) and the settings are batchable, else the scalar
env, one task at a time; both give the same rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: Env keyword arguments the vector env batches (mirrors :mod:`amr_gym.bench.batched`).
_VECTOR_KWARGS = frozenset(
    ("plant", "laps", "start_offset_px", "measurement_noise_px", "robot", "camera")
    + ("physics_substeps", "conditions", "num_threads")
)


@dataclass(frozen=True)
class ReferenceGains:
    """Gains of the privileged reference.

    Attributes:
        k: feedback turn rate per metre of predicted lateral error, 1/(m s).
        lookahead_m: distance ahead at which the lateral error is predicted, m.
        lag_comp: motor time constants the curvature feed-forward looks ahead.
    """

    k: float = 18.0
    lookahead_m: float = 0.45
    lag_comp: float = 1.0


#: The tuned gains: the best of :data:`TUNING_GRID` on :func:`tuning_tasks` (50 training
#: tasks, ``AMRTrack-v1``, ``randomized``): 100 % laps, 4.1 mm mean RMS lateral error (the
#: grid's worst: 58 %; without lag compensation at most 96 %).
REFERENCE_GAINS = ReferenceGains()


def _robot_table(robots: Sequence[Any]) -> dict[str, np.ndarray]:
    """Per-episode arrays of the robot fields the law needs."""
    from amr_gym import paper

    rows = [r if isinstance(r, dict) else asdict(r) for r in robots]
    b = np.array([r["wheel_base"] for r in rows])
    v = np.array([r["nominal_speed"] for r in rows])
    dz = np.array([r["dead_zone"] for r in rows])
    tau = np.array([r["motor_time_constant"] for r in rows])
    turn_gain = 2.0 * (v / (paper.V_NOMINAL - dz)) / b
    return {"v": v, "tau": tau, "turn_gain": turn_gain}


def reference_action(
    lateral_m: np.ndarray,
    heading_rad: np.ndarray,
    kappa_ahead: np.ndarray,
    robot: dict[str, np.ndarray],
    gains: ReferenceGains = REFERENCE_GAINS,
) -> np.ndarray:
    """The reference's ``dV`` (volts, clipped to +-3.5) for arrays of true states."""
    from amr_gym import paper

    look = gains.lookahead_m + gains.lag_comp * robot["v"] * robot["tau"]
    error = lateral_m + look * np.sin(heading_rad)
    omega = robot["v"] * kappa_ahead - gains.k * error
    return np.clip(omega / robot["turn_gain"], -paper.DV_MAX, paper.DV_MAX)


def _worlds_from(info: dict[str, Any], n: int) -> list[dict[str, Any] | None]:
    """Reset's drawn world of each of ``n`` episodes (None where none was drawn)."""
    drawn = info.get("conditions")
    mask = info.get("_conditions")
    out: list[dict[str, Any] | None] = []
    for i in range(n):
        world = None
        if drawn is not None:
            if isinstance(drawn, dict):
                world = drawn
            elif mask is not None and bool(mask[i]):
                world = drawn[i]
        out.append(world)
    return out


def _robots(worlds, env) -> list[Any]:
    return [w["robot"] if w else env.unwrapped.robot for w in worlds]


def _digests(worlds, env, kwargs) -> list[str]:
    from amr_gym.bench.protocols import world_digest

    return [world_digest(w, env.unwrapped.robot, kwargs.get("camera")) for w in worlds]


def _can_vectorise(env_id: str, env_kwargs: dict[str, Any]) -> bool:
    import gymnasium as gym

    if getattr(gym.spec(env_id), "vector_entry_point", None) is None:
        return False
    return set(env_kwargs) <= _VECTOR_KWARGS


def run_reference(
    episodes: Sequence[tuple[str, int]],
    *,
    env_id: str = "AMRTrack-v0",
    env_kwargs: dict[str, Any] | None = None,
    gains: ReferenceGains = REFERENCE_GAINS,
    vectorise: bool = True,
) -> list[dict[str, Any]]:
    """The reference on every ``(track, seed)`` task: one row per task (``track``,
    ``seed``, ``completed``, ``completion``, ``rms_lateral_m``, ``steps``), in order.
    """
    import amr_gym  # noqa: F401  (registers the envs)

    kwargs = dict(env_kwargs or {})
    episodes = [(str(t), int(s)) for t, s in episodes]
    if not episodes:
        return []
    if vectorise and _can_vectorise(env_id, kwargs):
        return _run_vector(episodes, env_id, kwargs, gains)
    return [_run_scalar(t, s, env_id, kwargs, gains) for t, s in episodes]


def task_worlds(
    episodes: Sequence[tuple[str, int]],
    *,
    env_id: str = "AMRTrack-v0",
    env_kwargs: dict[str, Any] | None = None,
) -> list[str]:
    """The world digest of every ``(track, seed)`` task (a reset each, no step)."""
    import gymnasium as gym

    import amr_gym  # noqa: F401  (registers the envs)

    kwargs = dict(env_kwargs or {})
    out = []
    for track, seed in episodes:
        env = gym.make(env_id, track=track, **kwargs)
        try:
            _, info = env.reset(seed=int(seed))
            out.append(_digests(_worlds_from(info, 1), env, kwargs)[0])
        finally:
            env.close()
    return out


def _row(track, seed, world, laps, progress, lat_sq, steps) -> dict[str, Any]:
    rms = math.sqrt(lat_sq / steps) if steps else math.nan
    return {
        "track": track,
        "seed": seed,
        "world": world,
        "completed": bool(laps),
        "completion": float(progress),
        "rms_lateral_m": rms,
        "steps": int(steps),
    }


def _run_scalar(track, seed, env_id, kwargs, gains) -> dict[str, Any]:
    import gymnasium as gym

    env = gym.make(env_id, track=track, **kwargs)
    try:
        base: Any = env.unwrapped  # AMRTrackEnv: track, laps
        _, info = env.reset(seed=seed)
        worlds = _worlds_from(info, 1)
        robot = _robot_table(_robots(worlds, env))
        lat, he, s = info["lateral_error_m"], info["heading_error_rad"], info["s_m"]
        lat_sq, steps = 0.0, 0
        while True:
            ahead = s + robot["v"][0] * robot["tau"][0] * gains.lag_comp
            kappa = np.array([base.track.curvature_at(float(ahead))])
            dv = reference_action(np.array([lat]), np.array([he]), kappa, robot, gains)
            _, _, terminated, truncated, info = env.step(dv.astype(np.float32))
            steps += 1
            lat, he, s = info["lateral_error_m"], info["heading_error_rad"], info["s_m"]
            lat_sq += float(lat) ** 2
            if terminated or truncated:
                break
        laps = info["laps_completed"] >= base.laps
        world = _digests(worlds, env, kwargs)[0]
        return _row(track, seed, world, laps, info["total_progress"], lat_sq, steps)
    finally:
        env.close()


def _run_vector(episodes, env_id, kwargs, gains) -> list[dict[str, Any]]:
    import gymnasium as gym

    n = len(episodes)
    env = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        track=[t for t, _ in episodes],
        **kwargs,
    )
    try:
        venv: Any = env.unwrapped  # AMRTrackVectorEnv: track_of, laps
        _, info = env.reset(seed=[s for _, s in episodes])  # type: ignore[arg-type]  # one each
        worlds = _worlds_from(info, n)
        robot = _robot_table(_robots(worlds, env))
        digests = _digests(worlds, env, kwargs)
        tracks = [venv.track_of(i) for i in range(n)]
        running = np.ones(n, dtype=np.bool_)
        steps = np.zeros(n, dtype=np.int64)
        lat_sq = np.zeros(n)
        laps = np.zeros(n, dtype=np.bool_)
        progress = np.zeros(n)
        lat, he, s = info["lateral_error_m"], info["heading_error_rad"], info["s_m"]
        while running.any():
            ahead = s + robot["v"] * robot["tau"] * gains.lag_comp
            pairs = zip(tracks, ahead, strict=True)
            kappa = np.array([tr.curvature_at(float(a)) for tr, a in pairs])
            dv = reference_action(lat, he, kappa, robot, gains)
            _, _, terminated, truncated, info = env.step(dv.reshape(n, 1).astype(np.float32))
            lat, he, s = info["lateral_error_m"], info["heading_error_rad"], info["s_m"]
            steps[running] += 1
            lat_sq[running] += lat[running] ** 2
            done = running & (terminated | truncated)
            laps[done] = info["laps_completed"][done] >= venv.laps
            progress[done] = info["total_progress"][done]
            running &= ~done
    finally:
        env.close()
    return [
        _row(t, s, digests[i], laps[i], progress[i], lat_sq[i], steps[i])
        for i, (t, s) in enumerate(episodes)
    ]


@dataclass
class Screening:
    """The outcome of screening one block (:func:`screen`).

    Attributes:
        block: the block with its infeasible tasks replaced (or dropped); None if every
            task was dropped.
        drawn: the reference's row of every drawn task (before replacement).
        replacements: ``(drawn task, replacement task or None)`` of every infeasible one.
        worlds: ``(track, seed)`` -> world digest of every task of ``block``.
    """

    block: Any
    drawn: list[dict[str, Any]]
    replacements: list[tuple[tuple[str, int], tuple[str, int] | None]]
    worlds: dict[tuple[str, int], str]

    @property
    def feasible_fraction(self) -> float:
        """The fraction of drawn tasks the reference completed."""
        return float(np.mean([r["completed"] for r in self.drawn]))


def screen(block, rule, *, gains: ReferenceGains = REFERENCE_GAINS) -> Screening:
    """Run the reference on every task of ``block`` (a
    :class:`~amr_gym.bench.protocols.Block`) and replace the infeasible ones by
    ``rule`` (:class:`~amr_gym.bench.protocols.FeasibilityRule`): deterministic, since
    the reference and the env are.
    """
    from dataclasses import replace

    kwargs = {k: v for k, v in block.env_kwargs.items() if k not in rule.ignore_kwargs}
    drawn = run_reference(block.episodes, env_id=block.env_id, env_kwargs=kwargs, gains=gains)
    worlds = {(r["track"], r["seed"]): r["world"] for r in drawn}
    bad = [(r["track"], r["seed"]) for r in drawn if not r["completed"]]
    taken = set(block.episodes)
    spares = [
        (t, rule.spare_seed_base + j)
        for t, _ in bad
        for j in range(rule.tries)
        if (t, rule.spare_seed_base + j) not in taken
    ]
    spare_rows = run_reference(
        list(dict.fromkeys(spares)), env_id=block.env_id, env_kwargs=kwargs, gains=gains
    )
    ok = {(r["track"], r["seed"]): r for r in spare_rows if r["completed"]}
    chosen: dict[tuple[str, int], tuple[str, int] | None] = {}
    for task in bad:
        pick = next((p for p in spares if p[0] == task[0] and p in ok and p not in taken), None)
        chosen[task] = pick
        if pick is not None:
            taken.add(pick)
            worlds[pick] = ok[pick]["world"]
    episodes = []
    for task in block.episodes:
        new = chosen.get(task, task)
        if new is not None:
            episodes.append(new)
    if not episodes:  # every task dropped: the block is not run (the report counts it)
        return Screening(None, drawn, list(chosen.items()), {})
    new_block = replace(block, episodes=tuple(episodes))
    worlds = {p: worlds[p] for p in new_block.episodes}
    return Screening(new_block, drawn, list(chosen.items()), worlds)


def tune(
    episodes: Sequence[tuple[str, int]],
    *,
    env_id: str = "AMRTrack-v0",
    env_kwargs: dict[str, Any] | None = None,
    grid: dict[str, Sequence[float]] | None = None,
    progress: bool = False,
) -> list[tuple[ReferenceGains, float, float]]:
    """Every gain set of ``grid`` on ``episodes``: ``(gains, laps, rms_m)``, best first
    (most laps, then the lowest mean RMS lateral error). Pass training tasks only.
    """
    import itertools

    grid = dict(grid or TUNING_GRID)
    out = []
    for k, look, lag in itertools.product(grid["k"], grid["lookahead_m"], grid["lag_comp"]):
        gains = ReferenceGains(float(k), float(look), float(lag))
        rows = run_reference(episodes, env_id=env_id, env_kwargs=env_kwargs, gains=gains)
        laps = float(np.mean([r["completed"] for r in rows]))
        rms = float(np.mean([r["rms_lateral_m"] for r in rows]))
        out.append((gains, laps, rms))
        if progress:
            print(f"{gains}: laps {100 * laps:.1f} %, rms {100 * rms:.2f} cm", flush=True)
    return sorted(out, key=lambda g: (-g[1], g[2]))


#: The grid :func:`tune` searched.
TUNING_GRID: dict[str, tuple[float, ...]] = {
    "k": (8.0, 12.0, 18.0),
    "lookahead_m": (0.15, 0.3, 0.45),
    "lag_comp": (0.0, 1.0, 2.0),
}


def tuning_tasks() -> list[tuple[str, int]]:
    """The training tasks the gains were tuned on: 10 tracks of each training family
    (track seeds 0, 50, ..., 450), reset seed = track seed.
    """
    from amr_gym.bench.protocol_v2 import V2_TRAIN_FAMILIES

    return [(f"{f}-{i}", i) for f in V2_TRAIN_FAMILIES for i in range(0, 500, 50)]


def _main() -> None:  # pragma: no cover  (the tuning run, documented above)
    from amr_gym.bench.protocol_v2 import V2_TRAIN_ENV_KWARGS

    kwargs = {k: v for k, v in V2_TRAIN_ENV_KWARGS.items() if k != "centroid_method"}
    ranked = tune(tuning_tasks(), env_id="AMRTrack-v1", env_kwargs=kwargs, progress=True)
    print("best:", *ranked[:3], sep="\n")


if __name__ == "__main__":  # pragma: no cover
    _main()
