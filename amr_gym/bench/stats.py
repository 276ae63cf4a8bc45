"""Aggregate statistics of a benchmark over tracks and runs, with ``rliable``.

The statistics are rliable's (Agarwal et al., "Deep RL at the Edge of the Statistical
Precipice", NeurIPS 2021): the score matrices below go to
``rliable.library.get_interval_estimates`` (stratified bootstrap), ``rliable.metrics``
(median, IQM, mean, optimality gap, probability of improvement) and
``rliable.library.create_performance_profile``; the figures are ``rliable.plot_utils``'.
This module only builds the matrices, seeds the bootstrap and writes the report.

Runs, tasks and cells. A *task* is a track. A *run* is one independently obtained
instance of an entry: a training seed of a learned entry (column ``run_key``, default
``train_seed``). An episode without a run (a classical controller, or the one shipped
model of a learned entry) belongs to run 0. The episodes of one (entry, run, task) cell
(the evaluation seeds of the protocol) are *replicates*: **the cell's value is the mean
over its replicates**, so they count as one observation, never as many. Each entry gives
a ``(num_runs, num_tasks)`` matrix; every cell must be filled. ``run_key="seed"`` treats
each evaluation seed as a run instead.

Scores (one matrix per entry for each):

- ``completion``: laps completed (column ``completed``, 0 or 1 per episode), in [0, 1];
  1 = every lap of every replicate. No further normalisation.
- ``tracking``: tracking error, normalised per task so that **0 = P and 1 = the best
  classical entry** on that task (``reference="P"``, ``classical=CLASSICAL``)::

      score = (e_P - e) / (e_P - e_best),   e_best = min over classical entries of e

  where ``e`` is the cell's *lap-equivalent error*: an episode that loses the line after
  a fraction ``c`` of its laps (column ``completion``) is charged the lost-line error
  ``E = 160 px`` (half the image: the line is at the image edge) for the rest, in the
  RMS sense, ``e = sqrt(c * rms^2 + (1 - c) * E^2)``; a completed episode has ``e = rms``.
  So losing the line never lowers the error (an RMS over the few steps driven would), and
  ``e_P`` stays well defined when P loses the line. Scores above 1 beat the best
  classical entry, below 0 are worse than P. Where P is itself within ``min_gap_px``
  (1 px) of the best classical entry on a task the scale is undefined and a
  ``ValueError`` names the task. ``normalisation="bounded"`` uses ``1 - e / E`` instead
  (0 = line lost at once or error at the image edge, 1 = no error), which needs no
  reference entry.

Bootstrap: stratified over tasks and runs (``task_bootstrap=True``: tracks are resampled,
and the runs of each resampled task), never over episodes. rliable draws its indices
from NumPy's global generator (a ``random_state`` it is given is not used by its
resampling), so every call here seeds that generator with ``seed`` and restores its
previous state afterwards: the same seed gives the same intervals in any process.
Probability of improvement is bootstrapped on the pair stacked in one array (the same
resampled tasks for both entries, runs resampled independently); when the entries'
run counts differ and neither has a single run, rliable's independent bootstrap is
used, which resamples runs only (the table says so).

The report (Markdown and figures, :func:`~amr_gym.bench.report.statistics.summarise`) is
:mod:`amr_gym.bench.report.statistics`. This module imports no gymnasium.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from amr_gym import paper

#: Error charged for the part of a lap driven without the line, pixels (half the image).
LOST_LINE_ERROR_PX: float = paper.IMAGE_WIDTH_PX / 2.0

#: Classical entries of the built-in leaderboard (the reference set of the tracking score).
CLASSICAL: tuple[str, ...] = ("P", "lead", "PID")

#: Aggregate metrics, in the order of every estimate array.
METRICS: tuple[str, ...] = ("Median", "IQM", "Mean", "Optimality gap")

#: Scores, each a ``(num_runs, num_tasks)`` matrix per entry.
SCORES: tuple[str, ...] = ("completion", "tracking")

_NORMALISATIONS = ("reference", "bounded")


@dataclass(frozen=True)
class ScoreMatrices:
    """Score matrices of several entries on the same tasks.

    Attributes:
        tasks: task (track) names, the matrices' columns.
        runs: per entry, its run labels, the matrices' rows.
        scores: score name -> entry -> ``(num_runs, num_tasks)`` array.
        error_px: entry -> lap-equivalent error per cell, pixels (before normalisation).
    """

    tasks: tuple[str, ...]
    runs: dict[str, tuple[str, ...]]
    scores: dict[str, dict[str, np.ndarray]]
    error_px: dict[str, np.ndarray]

    @property
    def entries(self) -> tuple[str, ...]:
        """Entry names, in the order they first appear in the episodes."""
        return tuple(self.runs)


# ---------------------------------------------------------------------------- scores
def lap_equivalent_error(
    rms_error_px: np.ndarray | float,
    completion: np.ndarray | float,
    lost_px: float = LOST_LINE_ERROR_PX,
) -> np.ndarray:
    """RMS error over a whole lap, charging ``lost_px`` for the part not driven.

    Args:
        rms_error_px: RMS error over the steps an episode lasted, pixels (>= 0).
        completion: fraction of the laps driven, in [0, 1].
        lost_px: error charged for the rest of the laps, pixels.

    Returns:
        ``sqrt(c * rms^2 + (1 - c) * lost_px^2)``, elementwise.
    """
    e = np.asarray(rms_error_px, dtype=np.float64)
    c = np.asarray(completion, dtype=np.float64)
    if not (np.all(np.isfinite(e)) and np.all(e >= 0.0)):
        raise ValueError(f"RMS errors must be finite and >= 0, got {e}")
    if not (np.all(np.isfinite(c)) and np.all((c >= 0.0) & (c <= 1.0))):
        raise ValueError(f"completion must be in [0, 1], got {c}")
    return np.sqrt(c * e**2 + (1.0 - c) * lost_px**2)


def normalise_error(
    error: np.ndarray, reference: np.ndarray, best: np.ndarray, *, min_gap_px: float = 1.0
) -> np.ndarray:
    """Tracking score ``(reference - error) / (reference - best)`` per task (column).

    Args:
        error: errors, pixels, ``(num_runs, num_tasks)``.
        reference: the reference entry's error per task (score 0), ``(num_tasks,)``.
        best: the best classical entry's error per task (score 1), ``(num_tasks,)``.
        min_gap_px: smallest ``reference - best`` for which the scale is defined.

    Raises:
        ValueError: on a task where ``reference - best < min_gap_px``.
    """
    gap = np.asarray(reference, dtype=np.float64) - np.asarray(best, dtype=np.float64)
    bad = np.flatnonzero(~(gap >= min_gap_px))
    if bad.size:
        raise ValueError(
            f"tracking score undefined on task column(s) {bad.tolist()}: the reference is "
            f"within {min_gap_px} px of the best classical entry (gap {gap[bad].tolist()} px); "
            "use normalisation='bounded' or another reference"
        )
    return (np.asarray(reference) - np.asarray(error, dtype=np.float64)) / gap


def load_episodes(source: str | os.PathLike | Iterable[Mapping[str, Any]]) -> list[dict]:
    """Per-episode rows from a CSV file (``leaderboard_episodes.csv``) or an iterable."""
    if isinstance(source, (str, os.PathLike)):
        with open(source, newline="", encoding="utf-8") as fh:
            return list(csv.DictReader(fh))
    return [dict(r) for r in source]


def entry_of(row: Mapping[str, Any]) -> str:
    """The entry an episode row names (column ``entry``, else ``policy``)."""
    name = row.get("entry", row.get("policy"))
    if name in (None, ""):
        raise ValueError(f"episode row names no entry ('entry' or 'policy'): {dict(row)}")
    return str(name)


def _cells(
    rows: Sequence[Mapping[str, Any]], run_key: str
) -> tuple[tuple[str, ...], dict[str, dict[tuple[str, str], list[Mapping]]]]:
    tasks: dict[str, None] = {}
    cells: dict[str, dict[tuple[str, str], list[Mapping]]] = {}
    for row in rows:
        run = row.get(run_key)
        run = "0" if run in (None, "") else str(run)
        tasks.setdefault(str(row["track"]), None)
        cells.setdefault(entry_of(row), {}).setdefault((run, str(row["track"])), []).append(row)
    return tuple(tasks), cells


def _matrix(cells: dict[tuple[str, str], list[Mapping]], entry: str, tasks, value) -> tuple:
    runs = tuple(dict.fromkeys(run for run, _ in cells))
    out = np.empty((len(runs), len(tasks)))
    for i, run in enumerate(runs):
        for j, task in enumerate(tasks):
            reps = cells.get((run, task))
            if not reps:
                raise ValueError(f"entry {entry!r} has no episode of run {run!r} on {task!r}")
            out[i, j] = np.mean([value(r) for r in reps])  # replicates -> one observation
    return runs, out


def score_matrices(
    episodes: Sequence[Mapping[str, Any]],
    *,
    run_key: str = "train_seed",
    normalisation: str = "reference",
    reference: str = "P",
    classical: Sequence[str] = CLASSICAL,
    min_gap_px: float = 1.0,
) -> ScoreMatrices:
    """The ``(num_runs, num_tasks)`` score matrices of every entry (rules: module docstring).

    Args:
        episodes: per-episode rows with ``track``, ``completed``, ``completion``,
            ``rms_error_px`` and ``policy`` (or ``entry``).
        run_key: column naming an episode's run; missing or empty = run 0.
        normalisation: ``"reference"`` (0 = ``reference``, 1 = best of ``classical``) or
            ``"bounded"`` (``1 - e / 160 px``).
        reference: entry with tracking score 0.
        classical: entries whose best error per task has tracking score 1.
        min_gap_px: see :func:`normalise_error`.
    """
    if normalisation not in _NORMALISATIONS:
        raise ValueError(f"normalisation must be one of {_NORMALISATIONS}, got {normalisation!r}")
    if not episodes:
        raise ValueError("no episodes")
    tasks, cells = _cells(episodes, run_key)
    runs, completion, error = {}, {}, {}
    for entry, entry_cells in cells.items():
        runs[entry], completion[entry] = _matrix(
            entry_cells, entry, tasks, lambda r: float(r["completed"])
        )
        _, error[entry] = _matrix(
            entry_cells,
            entry,
            tasks,
            lambda r: float(lap_equivalent_error(float(r["rms_error_px"]), float(r["completion"]))),
        )
    if normalisation == "bounded":
        tracking = {k: 1.0 - e / LOST_LINE_ERROR_PX for k, e in error.items()}
    else:
        present = [c for c in classical if c in error]
        if reference not in error or not present:
            raise ValueError(
                f"reference normalisation needs the reference {reference!r} and a classical "
                f"entry of {tuple(classical)} among the episodes' entries {tuple(error)}"
            )
        ref = error[reference].mean(axis=0)
        best = np.min([error[c].mean(axis=0) for c in present], axis=0)
        tracking = {
            k: normalise_error(e, ref, best, min_gap_px=min_gap_px) for k, e in error.items()
        }
    scores = {"completion": completion, "tracking": tracking}
    return ScoreMatrices(tasks=tasks, runs=runs, scores=scores, error_px=error)


# ---------------------------------------------------------------------------- rliable
@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """NumPy's global generator seeded with ``seed`` inside, restored after."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def aggregates(scores: np.ndarray) -> np.ndarray:
    """Median, IQM, mean and optimality gap (at 1) of a score matrix (rliable.metrics)."""
    from rliable import metrics

    return np.array(
        [
            metrics.aggregate_median(scores),
            metrics.aggregate_iqm(scores),
            metrics.aggregate_mean(scores),
            metrics.aggregate_optimality_gap(scores),
        ]
    )


def interval_estimates(
    matrices: Mapping[str, np.ndarray],
    *,
    func=aggregates,
    reps: int = 2000,
    seed: int = 0,
    task_bootstrap: bool = True,
    level: float = 0.95,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Point estimates and percentile CIs (``2 x len(func(...))``) per entry, by
    ``rliable.library.get_interval_estimates``.
    """
    from rliable import library

    _check_reps(reps)
    with _seeded(seed):
        return library.get_interval_estimates(
            dict(matrices),
            func,
            reps=reps,
            task_bootstrap=task_bootstrap,
            confidence_interval_size=level,
        )


def _check_reps(reps: int) -> None:
    if not (isinstance(reps, (int, np.integer)) and reps >= 10):
        raise ValueError(f"reps must be an integer >= 10, got {reps!r}")


def _poi(stacked: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.probability_of_improvement(stacked[..., 0], stacked[..., 1])])


def improvement_probabilities(
    matrices: Mapping[str, np.ndarray],
    pairs: Sequence[tuple[str, str]] | None = None,
    *,
    reps: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[dict[str, float], dict[str, np.ndarray], dict[str, bool]]:
    """P(X > Y) with its CI for each pair ``(X, Y)`` (default: every ordered pair).

    Returns:
        point, interval (``[lo, hi]``) and whether tasks were resampled, keyed ``"X,Y"``.
    """
    from rliable import library

    _check_reps(reps)
    names = list(matrices)
    pairs = pairs or [(x, y) for x in names for y in names if x != y]
    point, interval, tasks_resampled = {}, {}, {}
    for x, y in pairs:
        a, b = np.asarray(matrices[x]), np.asarray(matrices[y])
        if a.shape[1] != b.shape[1]:
            raise ValueError(f"{x!r} and {y!r} have different task counts")
        n = max(len(a), len(b))
        if len(a) in (1, n) and len(b) in (1, n):  # a single run tiled is the same data
            stacked = np.stack([np.repeat(a, n // len(a), 0), np.repeat(b, n // len(b), 0)], -1)
            with _seeded(seed):
                p, ci = library.get_interval_estimates(
                    {"pair": stacked}, _poi, reps=reps, task_bootstrap=True,
                    confidence_interval_size=level,
                )  # fmt: skip
            tasks_resampled[f"{x},{y}"] = True
        else:
            from rliable import metrics

            with _seeded(seed):
                p, ci = library.get_interval_estimates(
                    {"pair": [a, b]}, metrics.probability_of_improvement, reps=reps,
                    confidence_interval_size=level,
                )  # fmt: skip
            tasks_resampled[f"{x},{y}"] = False
        point[f"{x},{y}"] = float(np.ravel(p["pair"])[0])
        interval[f"{x},{y}"] = np.ravel(ci["pair"])
    return point, interval, tasks_resampled


def performance_profiles(
    matrices: Mapping[str, np.ndarray], taus: np.ndarray, *, reps: int = 2000, seed: int = 0
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Score distributions (fraction of runs x tasks with score > tau) and their CIs.

    rliable's ``create_performance_profile`` and bootstrap, with its own profile
    (``run_score_deviation``: ``np.mean(scores > tau)`` at each tau through
    ``np.vectorize``) given as ``custom_profile_func`` in one array operation
    (:func:`score_distribution`): the same numbers bit for bit, in a fraction of the time.
    """
    from rliable import library

    _check_reps(reps)
    with _seeded(seed):
        return library.create_performance_profile(
            dict(matrices),
            np.asarray(taus),
            custom_profile_func=score_distribution,
            reps=reps,
            task_bootstrap=True,
        )


def score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """rliable's score distribution, ``np.mean(scores > tau)`` for each tau (float64).

    The mean of a boolean array is its count of True (an integer, exact in float64)
    divided by its size, whatever the order of the sum: so one comparison of every score
    with every tau, counted, then divided, is rliable's ``score_distributions`` bit for
    bit (``tests/test_stats.py``).
    """
    flat = np.asarray(scores).reshape(-1)
    taus = np.asarray(taus).reshape(-1)
    counts = np.count_nonzero(flat[None, :] > taus[:, None], axis=1)
    return counts / flat.size


# ---------------------------------------------------------------------------- power
def variance_components(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Variance components of the paired difference of two ``(runs, tasks)`` matrices.

    Model of a cell: ``value[s, t] = mu + task[t] + run[s] + noise[s, t]`` for each entry,
    the two entries independent given the tasks.

    Returns:
        ``(var_task, var_run, var_cell)``: the variance across tasks of the per-task
        difference of the mean cells (ddof 1); the run (training seed) effect, the
        variance of an entry's run means less its share of the cell noise, summed over
        both entries; the residual cell noise of both entries (two-way ANOVA). An entry
        with one run contributes 0 to the last two: they cannot be estimated from it.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or x.shape[1] < 2:
        raise ValueError(f"need the same >= 2 tasks, got shapes {x.shape} and {y.shape}")
    var_task = float(np.var(x.mean(axis=0) - y.mean(axis=0), ddof=1))
    var_run = var_cell = 0.0
    for m in (x, y):
        runs, tasks = m.shape
        if runs < 2:
            continue
        resid = m - m.mean(axis=1, keepdims=True) - m.mean(axis=0, keepdims=True) + m.mean()
        cell = float(np.sum(resid**2) / ((runs - 1) * (tasks - 1)))
        var_cell += cell
        var_run += max(float(np.var(m.mean(axis=1), ddof=1)) - cell / tasks, 0.0)
    return var_task, var_run, var_cell


def _z(level: float) -> float:
    from scipy.stats import norm

    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    return float(norm.ppf(0.5 + level / 2.0))


def ci_half_width(
    var_task: float, var_run: float, var_cell: float, tasks: int, runs: int, level: float = 0.95
) -> float:
    """Normal-approximation half-width of the CI of a mean paired difference over
    ``T = tasks`` tasks and ``S = runs`` runs per entry and task:
    ``z * sqrt(var_task / T + var_run / S + var_cell / (T * S))``.

    The run term does not shrink with more tasks: a training seed's policy is better or
    worse on every track.
    """
    if tasks < 1 or runs < 1:
        raise ValueError(f"need tasks >= 1 and runs >= 1, got {tasks} and {runs}")
    return _z(level) * math.sqrt(var_task / tasks + var_run / runs + var_cell / (tasks * runs))


def tasks_needed(
    var_task: float,
    var_run: float,
    var_cell: float,
    half_width: float,
    runs: int,
    level: float = 0.95,
) -> int | None:
    """Smallest number of tasks for which :func:`ci_half_width` is <= ``half_width``, or
    None when ``runs`` runs cannot reach it with any number of tasks.
    """
    if half_width <= 0:
        raise ValueError(f"half_width must be > 0, got {half_width}")
    budget = (half_width / _z(level)) ** 2 - var_run / runs
    if budget <= 0:
        return None
    return max(1, math.ceil((var_task + var_cell / runs) / budget - 1e-9))
