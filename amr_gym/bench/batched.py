"""Batched evaluation: every (track, seed) episode of an entry stepped together on the
native vector env (:class:`~amr_gym.envs.amr_track_vector.AMRTrackVectorEnv`), one
``act`` call of the entry's batch twin (:func:`amr_gym.baselines.batched.as_batch`) per
step.

Same results as the scalar loop of :mod:`amr_gym.bench.evaluation`: sub-env i is the
scalar env seeded the same, and the batch twins compute what their scalar controllers do,
so :func:`run_batched` gives the :class:`~amr_gym.bench.evaluation.Episode` of
:func:`~amr_gym.bench.evaluation.run_episode` and :func:`evaluate_batched` the rows of
:func:`~amr_gym.bench.evaluation.evaluate` (``tests/test_batched_eval.py``). Entries that
cannot act on a batch, and env settings the vector env does not batch (the dynamic
plant, rendering, condition fields it does not know, other keywords), fall back to the
scalar loop; :func:`scalar_reason` says why, for the leaderboards' log. The raster and
threshold centroids, disturbances and image observations are batched (the vector env's
per-robot camera path, :mod:`amr_gym.envs._vector_camera`); there a batch's ``predict``
would round otherwise, which the whole pixels amplify, so the network entries act through
their exact twins (:func:`~amr_gym.baselines.exact_batch.exact_twin`: each layer in a
batch form that gives every row a batch of one's result) or else per episode
(:class:`~amr_gym.baselines.batched.PerEpisode`), and every row is the scalar loop's. The
feed-forward twin is given each sub-env's track, as the scalar loop gives its
controller. Conditions are batched: each episode draws its world from its seed as the
scalar env does.
"""

from __future__ import annotations

import pickle
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from amr_gym import paper
from amr_gym.baselines import exact_batch
from amr_gym.baselines.batched import NETWORK_TWINS, BatchFeedforward, PerEpisode, as_batch
from amr_gym.bench import evaluation, scoring
from amr_gym.bench.evaluation import Episode, PolicyError

#: Keyword arguments the vector env batches (anything else: the scalar loop).
_BATCHED_KWARGS: tuple[str, ...] = (
    "plant",
    "laps",
    "start_offset_px",
    "measurement_noise_px",
    "robot",
)
_BATCHED_KWARGS += ("camera", "physics_substeps", "max_episode_steps", "num_threads")
_BATCHED_KWARGS += ("conditions", "obs_mode", "centroid_method", "disturbances")


def can_batch(controller, env_kwargs: dict[str, Any] | None = None) -> bool:
    """Whether :func:`evaluate_batched` runs ``controller`` under ``env_kwargs`` batched."""
    return scalar_reason(controller, env_kwargs) is None


def scalar_reason(controller, env_kwargs: dict[str, Any] | None = None) -> str | None:
    """Why ``controller`` under ``env_kwargs`` runs in the scalar loop (a short phrase for
    the log, e.g. ``"plant 'dynamic' is not batched"``), or None if the vector env
    serves it. The one place that says what the vector env batches.
    """
    from amr_gym.envs.amr_track_vector import BATCHED_PLANTS

    kwargs = dict(env_kwargs or {})
    if kwargs.get("plant") not in (None, *BATCHED_PLANTS):
        return f"plant {kwargs['plant']!r} is not batched"
    if kwargs.get("render_mode"):
        return "rendering is not batched"
    kwargs.pop("render_mode", None)
    unknown = sorted(set(kwargs) - set(_BATCHED_KWARGS))
    if unknown:
        return f"env keyword {', '.join(unknown)} is not batched"
    if "conditions" in kwargs and not _batched_conditions(kwargs["conditions"]):
        return "conditions the vector env does not apply"
    if as_batch(controller) is None:
        return f"no batch twin for {type(controller).__name__}"
    return None


def _batched_conditions(conditions) -> bool:
    """Whether the vector env applies ``conditions`` (a bad value: False, and the scalar
    loop raises its own error).
    """
    from amr_gym.envs._vector_conditions import conditions_list

    try:
        conditions_list(conditions, 1)
    except (TypeError, ValueError):
        return False
    return True


def run_batched(
    controller,
    episodes: Sequence[tuple[str, int]],
    *,
    name: str = "policy",
    env_kwargs: dict[str, Any] | None = None,
    env_id: str = "AMRTrack-v0",
) -> list[Episode]:
    """Every ``(track, seed)`` episode of ``controller`` at once (on the native vector env
    of ``env_id``).

    Raises:
        ValueError: if the controller cannot act on a batch (see :func:`can_batch`).
        PolicyError: the controller raised or returned bad actions (naming the step).
    """
    import amr_gym

    batch = as_batch(controller)
    if batch is None:
        raise ValueError(f"policy {name!r} cannot act on a batch: use evaluation.evaluate")
    kwargs = dict(env_kwargs or {})
    limit = kwargs.pop("max_episode_steps", gym.spec(env_id).max_episode_steps)
    n = len(episodes)
    limit = limit if limit is not None else amr_gym.MAX_EPISODE_STEPS
    env = _vector_env([t for t, _ in episodes], kwargs, limit, env_id)
    venv = env.unwrapped
    if isinstance(batch, NETWORK_TWINS) and venv.per_robot_cameras:
        # The scalar loop's actions, bit for bit: the network's exact batch forms.
        batch = exact_batch.exact_twin(controller) or PerEpisode(controller)
    try:
        if type(batch) is BatchFeedforward:  # as run_episode gives FeedforwardController
            batch.set_tracks([venv.track_of(i) for i in range(n)])
        batch.reset(n)
    except Exception as exc:
        raise PolicyError(f"policy {name!r}: reset() raised {type(exc).__name__}: {exc}") from exc
    obs, info = env.reset(seed=[int(s) for _, s in episodes])
    centroids = [info["centroid_px"].copy()]
    dvs, xys, rewards = [], [], []
    running = np.ones(n, dtype=np.bool_)
    steps = np.zeros(n, dtype=np.int64)
    ends = np.array(["time_limit"] * n, dtype=object)
    finals: list[Any] = [None] * n  # each episode's last info values
    k = 0
    while running.any():
        action = _checked(batch, obs, name, k)
        # (no info built a step: the env's values are read here, an episode's finals when it ends)
        obs, reward, terminated, truncated = venv.step_without_info(action)
        k += 1
        steps[running] = k
        rewards.append(np.where(running, reward, 0.0))
        centroids.append(venv.scored_centroid_px)
        dvs.append(venv.last_dv)
        xys.append(venv.poses[:, :2])
        done = running & (terminated | truncated)
        if not done.any():
            continue
        venv.hold(done)  # a finished episode is not simulated further
        info = venv.current_info(done)
        for i in np.flatnonzero(done):
            if terminated[i]:
                ends[i] = "lap" if info["line_visible"][i] else "line_lost"
            finals[i] = {key: info[key][i] for key in ("total_progress", "laps_completed")}
            finals[i]["lap_times"] = info["lap_times"][i]
        running &= ~done
    out = []
    for i, (_, seed) in enumerate(episodes):  # type: ignore[assignment]
        m = int(steps[i])
        dv = np.array([d[i] for d in dvs[:m]])
        total = 0.0
        for r in rewards[:m]:
            total += float(r[i])
        final = finals[i]
        row = {
            "policy": name,
            "track": venv.track_of(i).name,
            "plant": venv.plant_name,
            "seed": seed,
            **scoring.episode_metrics(
                [c[i] - paper.REFERENCE_PX for c in centroids[1 : m + 1]],
                dv.tolist(),
                completion=float(final["total_progress"]),
                completed=int(final["laps_completed"]) >= venv.laps,
                lap_time_s=final["lap_times"][0] if final["lap_times"] else None,
            ),
            "steps": m,
            "return": total,
            "end": ends[i],
        }
        out.append(
            Episode(
                row,
                np.array([c[i] for c in centroids[: m + 1]]),
                dv,
                np.array([p[i] for p in xys[:m]]),
            )
        )
    return out


#: The vector env of the last :func:`run_batched` call and its key: the next call on the
#: same tracks and settings (a leaderboard scores every entry on the same episodes) reuses
#: it instead of building the tracks' cameras again. ``reset(seed=[...])`` restarts every
#: sub-env (generators, worlds, plants), so a reused env steps exactly as a new one.
_LAST_ENV: list = []


def _vector_env(tracks: list, kwargs: dict[str, Any], limit: int, env_id: str = "AMRTrack-v0"):
    """The native vector env of ``tracks`` (the last one if it has the same key)."""
    key = None
    if all(isinstance(t, str) for t in tracks):
        # Pickled, so that settings holding dicts (a shifted robot) have a key too: equal
        # bytes are equal settings (a dict in another order: a new env, never a wrong one).
        try:
            key = pickle.dumps((env_id, tuple(tracks), sorted(kwargs.items()), limit))
        except Exception:  # something that does not pickle: no reuse
            key = None
    if key is not None and _LAST_ENV and _LAST_ENV[0][0] == key:
        return _LAST_ENV[0][1]
    env = gym.make_vec(
        env_id,
        num_envs=len(tracks),
        vectorization_mode="vector_entry_point",
        track=tracks,
        max_episode_steps=limit,
        **kwargs,
    )
    _LAST_ENV[:] = [] if key is None else [(key, env)]
    return env


def _checked(batch, obs: np.ndarray, name: str, k: int) -> np.ndarray:
    where = f"policy {name!r}, step {k}"
    try:
        arr = np.asarray(batch.act(obs), dtype=np.float64)
    except Exception as exc:
        raise PolicyError(f"{where}: act() raised {type(exc).__name__}: {exc}") from exc
    if arr.shape not in ((len(obs), 1), (len(obs),)):
        raise PolicyError(f"{where}: act() returned shape {arr.shape}, expected ({len(obs)}, 1)")
    if not np.all(np.isfinite(arr)):
        raise PolicyError(f"{where}: act() returned a non-finite action")
    return arr.reshape(len(obs), 1).astype(np.float32)


def evaluate_batched(
    controller,
    *,
    tracks: Sequence[str] = ("competition",),
    seeds: Sequence[int] = (0,),
    name: str = "policy",
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """:func:`amr_gym.bench.evaluation.evaluate`, batched where it can be (same rows, same
    order); otherwise the scalar loop itself.
    """
    if not can_batch(controller, env_kwargs):
        return evaluation.evaluate(
            controller,
            tracks=tracks,
            seeds=seeds,
            name=name,
            env_kwargs=env_kwargs,
            progress=progress,
        )
    pairs = [(t, int(s)) for t in tracks for s in seeds]
    if not pairs:
        return []
    return [ep.row for ep in run_batched(controller, pairs, name=name, env_kwargs=env_kwargs)]
