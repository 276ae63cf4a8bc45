"""What a course sets as the bar, and the grader-side runs that measure it.

``beat_lead`` (:func:`grade_beat_lead`): the student's controller (in its
:class:`~amr_gym.classroom.sandbox.Sandbox`) and the paper's lead, run here in the
grader's process, drive the same hidden episodes (:func:`beat_lead_episodes`) through
:func:`amr_gym.bench.evaluation.run_episode`. PASS when all of:

- completion: it never loses the line on an episode the lead drives to the end;
- tracking: its mean RMS tracking error is below the lead's;
- effort: its mean RMS dV is at most :attr:`Criteria.max_effort_ratio` (2) times the
  lead's;
- smoothness: its mean ``|dV[k] - dV[k-1]|`` is at most
  :attr:`Criteria.max_smoothness_ratio` (3) times the lead's. Why 3 and not 2: with the
  camera's noise, the step-to-step change of dV is the controller's high-frequency gain
  times the noise; the project's pole-placement PID (:mod:`amr_gym.baselines.pid`, whose
  RMS effort is within 1.5x the lead's) has 2.4x the lead's, a 0.6 V chatter has about
  100x. The bar separates the two with room on both sides;
- real time: its median response time is within the one-period budget
  (:attr:`~amr_gym.classroom.sandbox.Limits.step_budget_s`).

``reidentify_noise`` (:func:`grade_reidentify`): see :mod:`amr_gym.classroom.reidentify`.

Independent episodes: the student's controller meets every episode alone. Each runs in
a sandbox of its own (a fresh interpreter that loads the file and calls
``make_controller()`` anew, under a fresh OS sandbox), so nothing it learns on one
episode (module globals, class attributes, files) reaches another; and the episodes come
in an order shuffled by the secret with no track twice in a row (:func:`episode_order`).

Hidden episodes are labelled ``hidden-1``, ``hidden-2``... in every verdict, row and
figure (their track names would let a student train on them); :func:`beat_lead_episodes`
gives the instructor the real names.
"""

from __future__ import annotations

import copy
import functools
import statistics
from dataclasses import dataclass, field

import numpy as np

from amr_gym.bench.evaluation import Episode, PolicyError, run_episode
from amr_gym.bench.protocol import CONDITIONS, EVAL_SEEDS
from amr_gym.classroom import secret as hidden
from amr_gym.classroom.sandbox import Limits, Sandbox, StudentController, StudentError
from amr_gym.plants.base import RobotParameters
from amr_gym.world.camera import CameraParameters


@dataclass(frozen=True)
class Criteria:
    """The bar (see the module doc); change it per course.

    Args:
        max_effort_ratio: largest RMS dV, in multiples of the lead's.
        max_smoothness_ratio: largest mean ``|dV[k] - dV[k-1]|``, in multiples of the lead's.
        max_model_db: largest magnitude error of an identified model against the hidden
            robot's true linearisation over :data:`~amr_gym.classroom.reidentify.BAND`, dB.
        max_model_deg: largest phase error there, degrees.
    """

    max_effort_ratio: float = 2.0
    max_smoothness_ratio: float = 3.0
    max_model_db: float = 1.5
    max_model_deg: float = 10.0


@dataclass(frozen=True)
class HiddenEpisode:
    """One episode of the evaluation: what the env is built with."""

    label: str
    track: str
    seed: int
    noise_px: float
    robot: RobotParameters = field(default_factory=RobotParameters)
    camera: CameraParameters = field(default_factory=CameraParameters)


def beat_lead_episodes(
    secret: hidden.Secret | None, n_tracks: int = 6, n_seeds: int = 2
) -> tuple[HiddenEpisode, ...]:
    """The episodes of ``beat_lead``: hidden (from ``secret``) or, without one, the
    public practice tracks with the protocol's conditions.
    """
    if n_tracks < 1 or n_seeds < 1:
        raise ValueError(f"need n_tracks >= 1 and n_seeds >= 1, got {n_tracks}, {n_seeds}")
    if secret is None:
        tracks = hidden.PRACTICE_TRACKS[:n_tracks]
        return tuple(
            HiddenEpisode(t, t, s, CONDITIONS["measurement_noise_px"])
            for t in tracks
            for s in EVAL_SEEDS[:n_seeds]
        )
    name = "beat_lead"
    tracks = hidden.hidden_tracks(secret, name, n_tracks)
    seeds = hidden.hidden_seeds(secret, name, n_tracks * n_seeds)
    robot, camera = hidden.hidden_robot(secret, name)
    episodes = []
    for i, track in enumerate(tracks):
        for j in range(n_seeds):
            k = i * n_seeds + j
            episodes.append(
                HiddenEpisode(
                    f"hidden-{i + 1}" + (f"/{j + 1}" if n_seeds > 1 else ""),
                    track,
                    seeds[k],
                    hidden.hidden_noise_px(secret, name, k),
                    robot,
                    camera,
                )
            )
    return tuple(episodes)


def episode_order(
    secret: hidden.Secret | None, episodes: tuple[HiddenEpisode, ...]
) -> tuple[int, ...]:
    """The order the student meets ``episodes`` in: shuffled by the secret, never the same
    track twice in a row where that can be avoided. Without a secret, round robin over the
    tracks (the public order).

    >>> eps = beat_lead_episodes(hidden.Secret(b"a test secret, not a real one"), 3, 2)
    >>> order = episode_order(hidden.Secret(b"a test secret, not a real one"), eps)
    >>> sorted(order) == list(range(6))
    True
    >>> all(eps[a].track != eps[b].track for a, b in zip(order, order[1:], strict=False))
    True
    """
    tracks = [ep.track for ep in episodes]
    if secret is None:
        rank = {t: i for i, t in enumerate(dict.fromkeys(tracks))}
        seen: dict[str, int] = {}
        keys = []
        for i, t in enumerate(tracks):
            seen[t] = seen.get(t, 0) + 1
            keys.append((seen[t], rank[t], i))
        return tuple(k[2] for k in sorted(keys))
    gen = hidden.rng(secret, "beat_lead/order")
    n = len(episodes)
    for _ in range(200):
        order = [int(i) for i in gen.permutation(n)]
        if all(tracks[a] != tracks[b] for a, b in zip(order, order[1:], strict=False)):
            return tuple(order)
    # Few tracks, many seeds: build it, the track with most episodes left first (ties
    # in a secret-shuffled priority), which avoids repeats whenever that is possible.
    priority = {t: int(r) for t, r in zip(dict.fromkeys(tracks), gen.permutation(n), strict=False)}
    left = {t: [i for i in order if tracks[i] == t] for t in priority}
    out: list[int] = []
    while len(out) < n:
        last = tracks[out[-1]] if out else None
        options = [t for t in left if left[t] and t != last] or [t for t in left if left[t]]
        pick = max(options, key=lambda t: (len(left[t]), priority[t]))
        out.append(left[pick].pop())
    return tuple(out)


def make_env(episode: HiddenEpisode, max_steps: int | None = None):
    """The env of ``episode``; its track carries the episode's label as its name."""
    import gymnasium as gym

    import amr_gym  # noqa: F401  (registers the env)
    from amr_gym.world.tracks import make_track

    track = copy.copy(make_track(episode.track))
    track.name = episode.label  # rows and messages never name a hidden track
    return gym.make(
        "AMRTrack-v0",
        track=track,
        robot=episode.robot,
        camera=episode.camera,
        measurement_noise_px=episode.noise_px,
        start_offset_px=CONDITIONS["start_offset_px"],
        max_episode_steps=max_steps,  # None: the registered limit, as gym.make's default
    )


def run_all(controller, episodes, max_steps: int | None, name: str) -> list[Episode]:
    """``controller`` on every episode (:func:`run_episode`, the project's one loop)."""
    out = []
    for ep in episodes:
        env = make_env(ep, max_steps)
        try:
            out.append(run_episode(controller, env, ep.seed, name=name))
        finally:
            env.close()
    return out


@functools.lru_cache(maxsize=8)
def lead_reference(episodes: tuple[HiddenEpisode, ...], max_steps: int | None) -> list[Episode]:
    """The paper's lead on ``episodes``, in this process (cached: the same for everyone)."""
    from amr_gym.baselines.classical import LeadCompensator

    return run_all(LeadCompensator(), episodes, max_steps, "lead")


def _mean(episodes: list[Episode], key: str) -> float:
    return float(np.mean([e.row[key] for e in episodes]))


def beat_lead_scores(student: list[Episode], lead: list[Episode], median_s: float) -> dict:
    """The numbers the verdict rests on."""
    scores = {"episodes": len(lead), "median_response_ms": 1e3 * median_s}
    for key in ("completion", "completed", "rms_error_px", "max_error_px"):
        scores[f"student_{key}"] = _mean(student, key)
        scores[f"lead_{key}"] = _mean(lead, key)
    for key, label in (("rms_dv", "effort"), ("smoothness_dv", "smoothness")):
        scores[f"student_{key}"] = _mean(student, key)
        scores[f"lead_{key}"] = _mean(lead, key)
        scores[f"{label}_ratio"] = scores[f"student_{key}"] / scores[f"lead_{key}"]
    return scores


def judge_beat_lead(
    student: list[Episode], lead: list[Episode], median_s: float, criteria: Criteria, limits: Limits
) -> tuple[list[str], dict]:
    """The failed criteria (empty: PASS) and the scores."""
    scores = beat_lead_scores(student, lead, median_s)
    reasons = []
    for s, r in zip(student, lead, strict=True):
        if s.row["end"] == "line_lost" and r.row["end"] != "line_lost":
            reasons.append(
                f"lost the line on {s.row['track']} at {s.row['completion']:.0%} of the lap "
                f"(step {s.row['steps']}), where the lead drove on"
            )
    if not scores["student_rms_error_px"] < scores["lead_rms_error_px"]:
        reasons.append(
            f"RMS error {scores['student_rms_error_px']:.2f} px is not below the lead's "
            f"{scores['lead_rms_error_px']:.2f} px"
        )
    if scores["effort_ratio"] > criteria.max_effort_ratio:
        reasons.append(
            f"effort {scores['effort_ratio']:.1f} x lead > {criteria.max_effort_ratio:g} x "
            f"(RMS dV {scores['student_rms_dv']:.3f} V vs {scores['lead_rms_dv']:.3f} V)"
        )
    if scores["smoothness_ratio"] > criteria.max_smoothness_ratio:
        reasons.append(
            f"dV changes {scores['smoothness_ratio']:.1f} x the lead's per step > "
            f"{criteria.max_smoothness_ratio:g} x (chatter)"
        )
    if median_s > limits.step_budget_s:
        reasons.append(
            f"median response time {1e3 * median_s:.0f} ms exceeds the real-time budget "
            f"of {1e3 * limits.step_budget_s:.0f} ms per step"
        )
    return reasons, scores


@dataclass
class Outcome:
    """What a grading run found (the verdict is built from it in :mod:`~.grade`)."""

    reasons: list[str]
    scores: dict
    error: str | None = None
    traces: dict = field(default_factory=dict)


def grade_beat_lead(
    path,
    episodes: tuple[HiddenEpisode, ...],
    *,
    criteria: Criteria,
    limits: Limits,
    max_steps: int | None = None,
    order: tuple[int, ...] | None = None,
    sandboxed: bool | None = None,
) -> Outcome:
    """Run the student's controller and the lead here on ``episodes``; judge.

    Every episode gets a sandbox of its own (a fresh process and controller), in
    ``order`` (:func:`episode_order`; default: as given). ``sandboxed`` goes to
    :class:`~amr_gym.classroom.sandbox.Sandbox`.
    """
    lead = lead_reference(episodes, max_steps)
    traces = {"lead": lead}
    order = tuple(range(len(episodes))) if order is None else order
    if sorted(order) != list(range(len(episodes))):
        raise ValueError(f"order must be a permutation of the {len(episodes)} episodes")
    results: dict[int, Episode] = {}
    times: list[float] = []
    for k in order:
        ep = episodes[k]
        try:
            with Sandbox(path, "beat_lead", limits, sandboxed=sandboxed) as box:
                controller = StudentController(box)
                env = make_env(ep, max_steps)
                try:
                    results[k] = run_episode(controller, env, ep.seed, name="student")
                except PolicyError as exc:
                    cause = exc.__cause__
                    why = str(cause) if isinstance(cause, StudentError) else str(exc)
                    if not isinstance(cause, StudentError):
                        why = why.split(": ", 1)[-1]
                    return Outcome(
                        [f"on {ep.label}, step {controller.steps}: {why}"],
                        {},
                        error=why,
                        traces=traces,
                    )
                finally:
                    env.close()
                times += box.response_times
        except StudentError as exc:
            return Outcome([str(exc)], {}, error=str(exc), traces=traces)
    student = [results[k] for k in range(len(episodes))]
    median = statistics.median(times) if times else 0.0
    traces["student"] = student
    reasons, scores = judge_beat_lead(student, lead, median, criteria, limits)
    return Outcome(reasons, scores, traces=traces)
