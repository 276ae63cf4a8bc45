"""Run any controller on AMRTrack-v0 over tracks and seeds, and score it."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from amr_gym.baselines.feedforward import FeedforwardController
from amr_gym.bench import scoring


class PolicyError(RuntimeError):
    """A controller raised, or returned something that is not a valid action."""


@dataclass
class Episode:
    """Trace and scores of one episode."""

    row: dict[str, Any]
    centroid_px: np.ndarray = field(repr=False)
    dv: np.ndarray = field(repr=False)
    xy: np.ndarray = field(repr=False)


def _checked_action(controller, obs, where: str) -> np.ndarray:
    try:
        action = controller.act(obs)
    except Exception as exc:  # a user's policy may raise anything
        raise PolicyError(f"{where}: act() raised {type(exc).__name__}: {exc}") from exc
    arr = _numeric(action, where)
    if arr.shape not in ((1,), ()):
        raise PolicyError(f"{where}: act() returned shape {arr.shape}, expected (1,)")
    if not np.all(np.isfinite(arr)):
        raise PolicyError(f"{where}: act() returned a non-finite action {arr.tolist()}")
    return arr.reshape(1).astype(np.float32)


def _numeric(action: Any, where: str) -> np.ndarray:
    """``action`` as float64 if it is a real number or an array of real numbers; a string,
    bytes, a bool, None or an object array is an error (numpy would convert some of them).
    """
    kinds = "an int or float, or an array of them (shape (1,))"
    if isinstance(action, (str, bytes, bool, np.bool_)) or action is None:
        raise PolicyError(f"{where}: act() returned {action!r}; expected {kinds}")
    if isinstance(action, np.ma.MaskedArray):
        raise PolicyError(f"{where}: act() returned a masked array; expected {kinds}")
    try:
        raw = np.asarray(action)
    except Exception as exc:
        raise PolicyError(f"{where}: act() returned {type(action).__name__}: {exc}") from exc
    if raw.dtype.kind not in "iuf":
        raise PolicyError(
            f"{where}: act() returned {type(action).__name__} of dtype {raw.dtype}; "
            f"expected {kinds}"
        )
    return raw.astype(np.float64)


def trained_on_warning(controller, plant: str, name: str) -> str | None:
    """A message if ``controller.training`` (a dict, if present) names another plant."""
    training = getattr(controller, "training", None)
    trained_on = training.get("plant") if isinstance(training, Mapping) else None
    if trained_on is not None and trained_on != plant:
        return (
            f"entry {name!r} was trained on plant {trained_on!r}, the protocol runs plant {plant!r}"
        )
    return None


def run_episodes(
    controller,
    episodes: Sequence[tuple[str, int]],
    *,
    name: str,
    env_id: str = "AMRTrack-v0",
    env_kwargs: Mapping[str, Any] | None = None,
    row_fields: Mapping[str, Any] | None = None,
    tick: Callable[[], None] | None = None,
) -> list[dict[str, Any]]:
    """One row per ``(track, seed)`` episode, each with ``row_fields`` appended."""
    import amr_gym  # noqa: F401  (registers the env)

    rows = []
    for track, seed in episodes:
        env = gym.make(env_id, track=track, **(env_kwargs or {}))
        try:
            episode = run_episode(controller, env, seed, name=name)
        finally:
            env.close()
        rows.append({**episode.row, **(row_fields or {})})
        if tick is not None:
            tick()
    return rows


def run_episode(
    controller,
    env: gym.Env,
    seed: int | None = None,
    *,
    name: str = "policy",
    on_step: Callable[[int, dict], None] | None = None,
) -> Episode:
    """One episode of ``controller`` (``reset()``/``act(obs)``) in ``env``.

    Args:
        controller: the policy. The feed-forward floor
            (:class:`~amr_gym.baselines.feedforward.FeedforwardController`, exactly that
            class) is given the episode's track before ``reset()``; no other controller
            is (the grader's hidden tracks stay hidden from a student's subclass).
        env: an AMRTrack env (wrapped or not).
        seed: seed of ``env.reset``.
        name: the policy's name in error messages and rows.
        on_step: called as ``on_step(k, info)`` after each step (experiments use it to
            change a controller's reference).

    Raises:
        PolicyError: naming the policy, the track, the seed and the step.
    """
    base: Any = env.unwrapped  # the AMRTrackEnv under the wrappers
    where_base = f"policy {name!r} on track {base.track.name!r}, seed {seed}"
    try:
        if type(controller) is FeedforwardController:  # steers from the track's geometry
            controller.set_track(base.track)
        controller.reset()
    except Exception as exc:
        raise PolicyError(f"{where_base}: reset() raised {type(exc).__name__}: {exc}") from exc
    obs, info = env.reset(seed=seed)
    centroids, dvs, errors, xy = [info["centroid_px"]], [], [], []
    total, k, end = 0.0, 0, "time_limit"
    while True:
        action = _checked_action(controller, obs, f"{where_base}, step {k}")
        obs, reward, terminated, truncated, info = env.step(action)
        k += 1
        total += float(reward)
        centroids.append(info["centroid_px"])
        errors.append(info["tracking_error_px"])
        dvs.append(info["dv"])
        pose = base.sim.pose
        xy.append((pose.x, pose.y))
        if on_step is not None:
            on_step(k, info)
        if terminated or truncated:
            if terminated:
                end = "lap" if info["line_visible"] else "line_lost"
            break
    laps_done = info["laps_completed"] >= base.laps
    row = {
        "policy": name,
        "track": base.track.name,
        "plant": base.plant_name,
        "seed": seed,
        **scoring.episode_metrics(
            errors,
            dvs,
            completion=info["total_progress"],
            completed=laps_done,
            lap_time_s=info["lap_times"][0] if info["lap_times"] else None,
        ),
        "steps": k,
        "return": total,
        "end": end,
    }
    return Episode(row, np.asarray(centroids), np.asarray(dvs), np.asarray(xy))


def evaluate(
    controller,
    *,
    tracks: Sequence[str] = ("competition",),
    seeds: Sequence[int] = (0,),
    name: str = "policy",
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Score ``controller`` on every (track, seed) pair; one row per episode.

    ``env_kwargs`` go to ``gym.make("AMRTrack-v0", track=..., **env_kwargs)``.
    """
    pairs = [(t, s) for t in tracks for s in seeds]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(pairs), desc=f"evaluate {name}", unit="episode")
    try:
        return run_episodes(
            controller,
            pairs,
            name=name,
            env_kwargs=env_kwargs,
            tick=None if bar is None else lambda: bar.update(1),
        )
    finally:
        if bar is not None:
            bar.close()
