"""The statistics layer (amr_gym.bench.stats): cells, normalisation, rliable's estimates."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amr_gym.bench import stats
from amr_gym.bench.report.statistics import summarise

ROOT = Path(__file__).resolve().parents[1]
REPS = 200


def _episodes(errors: dict[str, list[float]], seeds=(0, 1), completed=None) -> list[dict]:
    """One row per (entry, track, seed); ``errors[entry][t]`` is the RMS error on track t."""
    rows = []
    for entry, errs in errors.items():
        for t, e in enumerate(errs):
            for s in seeds:
                done = 1.0 if completed is None else completed[entry][t]
                rows.append(
                    {"policy": entry, "track": f"t{t}", "seed": s, "completed": done,
                     "completion": done, "rms_error_px": e + 0.1 * s}
                )  # fmt: skip
    return rows


# ------------------------------------------------------------------------ aggregates
def test_aggregates_match_hand_computed_trimmed_mean():
    m = np.array([[0.0, 1.0, 2.0, 3.0], [4.0, 5.0, 6.0, 100.0]])
    median, iqm, mean, gap = stats.aggregates(m)
    # sorted: 0 1 2 3 4 5 6 100; the 25 % trimmed mean drops two at each end
    assert iqm == pytest.approx((2 + 3 + 4 + 5) / 4)
    assert median == pytest.approx(3.5)
    assert mean == pytest.approx(121 / 8)
    assert gap == pytest.approx(1 - 7 / 8)  # 1 - mean(min(score, 1))


def test_ci_shrinks_as_tasks_are_added():
    rng = np.random.default_rng(1)
    tasks = rng.normal(0.5, 0.2, size=(1, 64))
    widths = []
    for n in (4, 16, 64):
        _, ci = stats.interval_estimates({"a": tasks[:, :n]}, reps=REPS, seed=0)
        widths.append(ci["a"][1, 2] - ci["a"][0, 2])  # the mean's CI
    assert widths[0] > widths[1] > widths[2] > 0.0
    assert widths[2] < 0.4 * widths[0]  # ~ 1 / sqrt(T): 0.25 expected


def test_tasks_are_resampled_even_with_a_single_run():
    _, ci = stats.interval_estimates({"a": np.array([[0.0, 1.0, 0.0, 1.0]])}, reps=REPS)
    lo, hi = ci["a"][:, 2]
    assert lo < 0.3 and hi > 0.7  # runs only would give the zero-width [0.5, 0.5]


def test_same_seed_same_intervals_and_global_state_restored():
    m = {"a": np.random.default_rng(2).random((3, 6))}
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    _, ci1 = stats.interval_estimates(m, reps=REPS, seed=7)
    _, ci2 = stats.interval_estimates(m, reps=REPS, seed=7)
    _, ci3 = stats.interval_estimates(m, reps=REPS, seed=8)
    np.testing.assert_array_equal(ci1["a"], ci2["a"])
    assert not np.array_equal(ci1["a"], ci3["a"])
    np.testing.assert_array_equal(np.random.get_state()[1], before)


@pytest.mark.parametrize("reps", [0, 5, 2.5])
def test_bad_reps_are_refused(reps):
    with pytest.raises(ValueError, match="reps must be an integer >= 10"):
        stats.interval_estimates({"a": np.ones((1, 2))}, reps=reps)


# ------------------------------------------------------------ probability of improvement
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_score_distribution_is_rliables_bit_for_bit(dtype):
    """The vectorised profile equals rliable's own ``score_distributions`` (ties at tau,
    NaN scores and float32 matrices included), and the profiles with their bootstrap
    intervals equal those of rliable's default profile function."""
    from rliable import library

    rng = np.random.default_rng(4)
    scores = rng.normal(0.5, 0.3, size=(3, 41)).astype(dtype)
    scores[0, :5] = 0.25  # ties with a tau
    scores[1, 7] = np.nan
    taus = np.linspace(0.0, 1.0, 21)
    want = library.score_distributions(scores, taus)
    got = stats.score_distribution(scores, taus)
    assert got.dtype == want.dtype and np.array_equal(got, want)
    matrices = {"a": scores, "b": scores[::-1] * 0.9}
    profiles, cis = stats.performance_profiles(matrices, taus, reps=50, seed=2)
    with stats._seeded(2):
        ref_profiles, ref_cis = library.create_performance_profile(
            matrices, taus, reps=50, task_bootstrap=True
        )
    for key in matrices:
        assert np.array_equal(profiles[key], ref_profiles[key])
        assert np.array_equal(cis[key], ref_cis[key])


def test_probability_of_improvement_identical_and_dominating():
    rng = np.random.default_rng(3)
    a = rng.random((3, 5))
    m = {"a": a, "same": a.copy(), "better": a + 2.0}
    point, ci, tasks = stats.improvement_probabilities(
        m, [("a", "same"), ("better", "a"), ("a", "better")], reps=50
    )
    assert point["a,same"] == 0.5 and point["better,a"] == 1.0 and point["a,better"] == 0.0
    np.testing.assert_array_equal(ci["better,a"], [1.0, 1.0])
    np.testing.assert_array_equal(ci["a,better"], [0.0, 0.0])
    assert all(tasks.values())


def test_probability_of_improvement_of_one_run_against_many_resamples_tasks():
    a = np.array([[1.0, 0.0, 1.0, 0.0]])
    b = np.full((3, 4), 0.5)
    point, ci, tasks = stats.improvement_probabilities({"a": a, "b": b}, [("a", "b")], reps=REPS)
    assert point["a,b"] == pytest.approx(0.5) and tasks["a,b"]
    assert ci["a,b"][0] < 0.3 and ci["a,b"][1] > 0.7


# ------------------------------------------------------------------------ scores
def test_lap_equivalent_error_edge_cases():
    assert stats.lap_equivalent_error(12.0, 1.0) == pytest.approx(12.0)
    assert stats.lap_equivalent_error(12.0, 0.0) == pytest.approx(stats.LOST_LINE_ERROR_PX)
    half = stats.lap_equivalent_error(20.0, 0.5)
    assert half == pytest.approx(math.sqrt(0.5 * 20**2 + 0.5 * 160**2))
    # losing the line earlier never lowers the error, even with a small error so far
    assert stats.lap_equivalent_error(5.0, 0.2) > stats.lap_equivalent_error(50.0, 0.9)


@pytest.mark.parametrize(
    ("rms", "completion", "match"),
    [(-1.0, 1.0, "RMS errors must be finite"), (math.nan, 1.0, "RMS errors must be finite"),
     (1.0, 1.5, r"completion must be in \[0, 1\]"), (1.0, -0.1, r"completion must be in")],
)  # fmt: skip
def test_lap_equivalent_error_refuses_bad_input(rms, completion, match):
    with pytest.raises(ValueError, match=match):
        stats.lap_equivalent_error(rms, completion)


def test_reference_normalisation_zero_is_p_one_is_best_classical():
    eps = _episodes({"P": [60.0, 90.0], "PID": [10.0, 30.0], "X": [35.0, 0.0]}, seeds=(0,))
    sm = stats.score_matrices(eps)
    np.testing.assert_allclose(sm.scores["tracking"]["P"], [[0.0, 0.0]])
    np.testing.assert_allclose(sm.scores["tracking"]["PID"], [[1.0, 1.0]])
    np.testing.assert_allclose(sm.scores["tracking"]["X"], [[0.5, 1.5]])  # > 1 beats the best


def test_reference_normalisation_when_p_loses_the_line():
    # P lost the line at 10 % of the lap with a small error so far: its RMS (5 px) is below
    # the PID's, but its lap-equivalent error is not, and the PID still scores 1.
    eps = _episodes({"P": [5.0, 60.0], "PID": [10.0, 10.0]}, seeds=(0,),
                    completed={"P": [0.0, 1.0], "PID": [1.0, 1.0]})  # fmt: skip
    for row in eps:
        if row["policy"] == "P" and row["track"] == "t0":
            row["completion"] = 0.1
    sm = stats.score_matrices(eps)
    assert sm.error_px["P"][0, 0] > 150.0
    np.testing.assert_allclose(sm.scores["tracking"]["PID"], [[1.0, 1.0]])
    np.testing.assert_allclose(sm.scores["completion"]["P"], [[0.0, 1.0]])


def test_reference_normalisation_undefined_when_p_ties_the_best():
    eps = _episodes({"P": [20.0, 40.0], "PID": [20.0, 10.0]}, seeds=(0,))
    with pytest.raises(ValueError, match="undefined on task column"):
        stats.score_matrices(eps)
    sm = stats.score_matrices(eps, normalisation="bounded")
    np.testing.assert_allclose(sm.scores["tracking"]["PID"], [[1 - 20 / 160, 1 - 10 / 160]])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"normalisation": "zscore"}, "normalisation must be one of"),
     ({"reference": "nobody"}, "needs the reference 'nobody'")],
)  # fmt: skip
def test_score_matrices_refuse_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        stats.score_matrices(_episodes({"P": [20.0, 40.0], "PID": [1.0, 1.0]}), **kwargs)


def test_missing_cell_is_named():
    eps = [r for r in _episodes({"P": [20.0, 40.0], "PID": [1.0, 2.0]})]
    eps += [{**eps[0], "policy": "X", "train_seed": 1}, {**eps[0], "policy": "X", "train_seed": 2}]
    eps.append({**eps[2], "policy": "X", "train_seed": 1})
    with pytest.raises(ValueError, match="entry 'X' has no episode of run '2' on 't1'"):
        stats.score_matrices(eps)


# ------------------------------------------------------------------------ cells
def test_replicates_are_one_observation():
    eps = _episodes({"P": [60.0, 90.0, 50.0], "PID": [10.0, 30.0, 20.0]}, seeds=(0, 1))
    sm = stats.score_matrices(eps)
    assert sm.scores["tracking"]["PID"].shape == (1, 3)
    np.testing.assert_allclose(sm.error_px["PID"], [[10.05, 30.05, 20.05]])  # mean of seeds
    sm3 = stats.score_matrices(eps * 3)  # every episode three times
    for name in ("P", "PID"):
        np.testing.assert_allclose(sm3.error_px[name], sm.error_px[name], rtol=1e-12)
    _, ci = stats.interval_estimates(sm.error_px, reps=REPS)
    _, ci3 = stats.interval_estimates(sm3.error_px, reps=REPS)
    np.testing.assert_allclose(ci3["PID"], ci["PID"], rtol=1e-12)  # duplicates do not narrow it


def test_training_seeds_are_runs():
    eps = _episodes({"P": [60.0, 90.0], "PID": [10.0, 30.0]})
    eps += [{**r, "policy": "PPO", "train_seed": k} for k in (0, 1, 2) for r in eps[4:]]
    sm = stats.score_matrices(eps)
    assert sm.runs["PPO"] == ("0", "1", "2") and sm.runs["PID"] == ("0",)
    assert sm.error_px["PPO"].shape == (3, 2)


def test_committed_leaderboard_p_completion_track_level_is_wider():
    rows = stats.load_episodes(ROOT / "results" / "leaderboard" / "leaderboard_episodes.csv")
    p = [r for r in rows if r["policy"] == "P"]
    cells = stats.score_matrices(p, normalisation="bounded").scores["completion"]["P"]
    episodes = np.array([[float(r["completed"])] for r in p])
    pt, ci_cells = stats.interval_estimates({"P": cells}, reps=1000)
    _, ci_eps = stats.interval_estimates({"P": episodes}, reps=1000)
    assert cells.shape == (1, 9) and pt["P"][2] == pytest.approx(4 / 9)
    width = lambda ci: ci["P"][1, 2] - ci["P"][0, 2]  # noqa: E731
    assert width(ci_cells) > 1.8 * width(ci_eps)


# ------------------------------------------------------------------------ power
def test_variance_components_of_an_additive_matrix():
    task, run = np.array([0.0, 4.0, 1.0, 7.0]), np.array([-1.0, 0.0, 2.0])
    x = task[None, :] + run[:, None]
    y = np.zeros((1, 4))
    var_task, var_run, var_cell = stats.variance_components(x, y)
    assert var_task == pytest.approx(np.var(task, ddof=1))
    assert var_run == pytest.approx(np.var(run, ddof=1)) and var_cell == pytest.approx(0.0)


def test_tasks_needed_is_the_smallest_count_that_reaches_the_half_width():
    vt, vr, vc = 30.0, 0.5, 4.0
    for h, s in ((1.0, 5), (2.0, 1), (3.0, 10)):
        t = stats.tasks_needed(vt, vr, vc, h, s)
        width = [stats.ci_half_width(vt, vr, vc, n, s) for n in (t, t - 1)]
        assert width[0] <= h < width[1]
    assert stats.tasks_needed(vt, 5.0, vc, 1.0, 1) is None  # seeds, not tracks, are short
    with pytest.raises(ValueError, match="half_width must be > 0"):
        stats.tasks_needed(vt, vr, vc, 0.0, 1)


# ------------------------------------------------------------------------ report
def test_summarise_writes_the_report_and_figures(tmp_path):
    eps = _episodes({"P": [60.0, 90.0, 70.0], "PID": [10.0, 30.0, 12.0], "X": [9.0, 35.0, 11.0]})
    readme = summarise(eps, tmp_path / "stats", reps=20)
    text = readme.read_text()
    assert "| X | PID | tracking |" in text and "| PID | completion | IQM | 1.000 |" in text
    pngs = sorted(p.name for p in readme.parent.glob("*.png"))
    assert pngs == ["improvement_tracking.png", "intervals_completion.png",
                    "intervals_tracking.png", "profiles.png"]  # fmt: skip
    for name in pngs:
        assert (readme.parent / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(readme.parent.glob(".*tmp*"))
