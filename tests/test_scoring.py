"""Metrics, evaluation loop, result files and the CLI."""

import json
import math
import os

import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym.baselines import LeadCompensator
from amr_gym.bench import scoring
from amr_gym.bench.evaluation import PolicyError, evaluate
from amr_gym.cli import main


def test_episode_metrics_against_hand_computation():
    m = scoring.episode_metrics(
        [3.0, -4.0], [0.1, -0.1], completion=0.5, completed=False, lap_time_s=None
    )
    assert_allclose(m["rms_error_px"], math.sqrt(12.5))
    assert m["max_error_px"] == 4.0
    assert_allclose(m["rms_dv"], 0.1)
    assert_allclose(m["smoothness_dv"], (0.1 + 0.2) / 2)
    assert math.isnan(m["lap_time_s"]) and m["completed"] == 0.0


def test_episode_metrics_reject_empty_records():
    with pytest.raises(ValueError, match="non-empty"):
        scoring.episode_metrics([], [], completion=0, completed=False, lap_time_s=None)


def test_aggregate_skips_missing_lap_times():
    rows = [{k: 1.0 for k in scoring.METRICS}, {k: 3.0 for k in scoring.METRICS}]
    rows[1]["lap_time_s"] = math.nan
    agg = scoring.aggregate(rows)
    assert agg["rms_error_px"] == 2.0 and agg["lap_time_s"] == 1.0 and agg["episodes"] == 2


def test_write_atomic_leaves_the_old_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "r.csv"
    scoring.write_atomic(path, "old\n")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600

    def boom(*_):
        raise OSError("disk full")

    monkeypatch.setattr(scoring.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        scoring.write_atomic(path, "new\n")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]


def test_json_is_strict():
    text = scoring.to_json({"a": math.nan, "b": [np.float64(1.5), np.int64(2)]})
    assert json.loads(text) == {"a": None, "b": [1.5, 2]}


class _Broken:
    def reset(self):
        pass

    def act(self, obs):
        return np.array([np.nan, 1.0])


def test_broken_policy_error_names_the_episode():
    with pytest.raises(
        PolicyError,
        match=r"policy 'bad' on track 'oval', seed 4, step 0: "
        r"act\(\) returned shape \(2,\)",
    ):
        evaluate(
            _Broken(), tracks=["oval"], seeds=[4], name="bad", env_kwargs={"plant": "identified"}
        )


def test_evaluation_is_deterministic_and_seeds_matter_with_noise():
    kw = {"plant": "identified", "measurement_noise_px": 2.0, "start_offset_px": 20.0}
    a = evaluate(LeadCompensator(), tracks=["oval"], seeds=[0, 1], env_kwargs=kw)
    b = evaluate(LeadCompensator(), tracks=["oval"], seeds=[0, 1], env_kwargs=kw)
    assert a == b
    assert a[0]["rms_error_px"] != a[1]["rms_error_px"]


def test_cli_evaluate_writes_csv_and_json(tmp_path, capsys):
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "lead",
                "--plant",
                "identified",
                "--track",
                "oval",
                "--episodes",
                "2",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "rms_error_px" in printed
    data = json.loads((tmp_path / "evaluate_lead" / "evaluate_lead.json").read_text())
    assert data["episodes"][0]["policy"] == "lead"
    assert len(data["episodes"]) == 2 and data["mean"]["completed"] == 1.0
    lines = (tmp_path / "evaluate_lead" / "evaluate_lead.csv").read_text().splitlines()
    assert lines[0].split(",") == list(scoring.EPISODE_COLUMNS) and len(lines) == 3


def test_cli_rejects_unknown_policy(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["evaluate", "--policy", "pid9", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert (
        "entry 'pid9': expected one of P, lead, PID, LQG, PPO, feedforward"
        in capsys.readouterr().err
    )


def test_cli_evaluate_takes_the_leaderboard_entries(tmp_path):
    assert main(["evaluate", "--policy", "p", "--plant", "identified", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "evaluate_P" / "evaluate_P.json").read_text())
    assert data["episodes"][0]["end"] == "line_lost"  # Sec. V: P cannot complete the lap
