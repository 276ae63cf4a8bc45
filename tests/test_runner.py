"""One runner and one report for every protocol version: a few tasks of v1, v2 and v3
through :func:`amr_gym.bench.runner.run` give, row for row, the committed result sets'
episodes (``results/leaderboard*/``), and no result file holds a wall-clock time."""

import csv
import logging
import math
from pathlib import Path

import pytest

from amr_gym.bench import report, runner, scoring
from amr_gym.bench.protocol import Protocol
from amr_gym.bench.protocols import PROTOCOLS, from_v1, protocol_by_name

RESULTS = Path(__file__).resolve().parents[1] / "results"
KEY = ("policy", "tier", "shift", "shift_size", "member", "track", "seed")


def _stored(path: Path, key=KEY) -> dict[tuple, dict[str, str]]:
    if not path.exists():
        pytest.skip(f"no committed {path}")
    with path.open(encoding="utf-8", newline="") as f:
        return {tuple(r.get(k, "") for k in key): r for r in csv.DictReader(f)}


def _fresh(rows, columns) -> list[dict[str, str]]:
    return list(csv.DictReader(scoring.to_csv(rows, columns).splitlines()))


def test_every_protocol_version_is_a_value_of_the_one_table():
    assert set(PROTOCOLS) == {"default", "tiny", "v2", "v3"}
    layouts = {n: protocol_by_name(n).report for n in PROTOCOLS}
    assert layouts == {"default": "v1", "tiny": "v1", "v2": "v2", "v3": "tiered"}
    assert set(layouts.values()) <= set(report.LAYOUTS)
    assert sum(len(b.episodes) for b in protocol_by_name("default").blocks["all"]) == 45
    with pytest.raises(ValueError, match="unknown protocol 'v9': expected one of default"):
        protocol_by_name("v9")
    with pytest.raises(ValueError, match="protocol v3 runs on its own plant"):
        protocol_by_name("v3", "dynamic")


def test_v1_tasks_through_the_runner_are_the_committed_rows(caplog):
    from amr_gym.bench.leaderboard import EPISODE_FILE_COLUMNS

    stored = _stored(
        RESULTS / "leaderboard" / "leaderboard_episodes.csv", ("policy", "track", "seed")
    )
    protocol = Protocol(tracks=("competition", "generated-1003"), seeds=(0, 4))
    with caplog.at_level(logging.INFO, logger="amr_gym.timing"):
        result = runner.run(from_v1(protocol), ["P", "lead", "PID"], None, None, progress=False)
    assert not result.failures
    fresh = _fresh(result.rows, EPISODE_FILE_COLUMNS)
    assert len(fresh) == 3 * 4
    for row in fresh:
        assert row == stored[(row["policy"], row["track"], row["seed"])]
    # the wall time goes to the log, not into a file
    assert any("protocol default wall time: " in m for m in caplog.messages)


def test_v2_tasks_through_the_runner_are_the_committed_rows():
    stored = _stored(RESULTS / "leaderboard_v2" / "episodes.csv")
    protocol = protocol_by_name("v2")
    result = runner.run(protocol, ["P", "PID"], ("a", "e"), None, scale=0.01, progress=False)
    assert not result.failures
    fresh = _fresh(result.rows, report.V2_EPISODE_COLUMNS)
    assert len(fresh) == 2 * (10 + 5 + 1)
    for row in fresh:
        assert row == stored[tuple(row[k] for k in KEY)]


def test_v3_tasks_through_the_runner_are_the_committed_rows():
    """Screened tasks (replacements included) and their world digests as committed."""
    stored = _stored(RESULTS / "leaderboard_v3" / "episodes.csv")
    result = runner.run(
        protocol_by_name("v3"), ["P", "lead"], ("a", "b"), None, scale=0.03, progress=False
    )
    assert not result.failures
    fresh = _fresh(result.rows, report.EPISODE_COLUMNS)
    assert len(fresh) >= 2 * 7
    for row in fresh:
        assert row == stored[tuple(row[k] for k in KEY)]


@pytest.mark.parametrize("name", ["leaderboard", "leaderboard_v2", "leaderboard_v3"])
def test_no_committed_result_file_holds_a_wall_time(name):
    path = RESULTS / name
    if not path.exists():
        pytest.skip(f"no committed {path}")
    for file in path.glob("*.md"):
        text = file.read_text(encoding="utf-8").lower()
        assert "wall time" not in text and "seconds" not in text, file


def _bytes(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def test_a_result_set_renders_again_from_its_csvs(tmp_path):
    """``runner.rewrite``: the set of a small v3 run (two tiers, so the robustness curves,
    the gap and the figures are drawn), re-rendered from its episodes.csv and
    feasibility.csv alone, is the run's set byte for byte: every file, the statistics and
    the PNGs included (both are computed from the rows as episodes.csv holds them)."""
    protocol = protocol_by_name("v3")
    specs, tiers = ["P", "lead", "PID"], ("a", "d")
    result = runner.run(protocol, specs, tiers, tmp_path / "run", scale=0.03, reps=50)
    ran = tmp_path / "run" / protocol.result_set
    again = tmp_path / "again" / protocol.result_set
    again.mkdir(parents=True)
    for name in ("episodes.csv", "feasibility.csv"):
        (again / name).write_bytes((ran / name).read_bytes())
    runner.rewrite(protocol, again, scale=0.03, reps=50)
    files = _bytes(ran)
    assert {"README.md", "tier_d.csv", "curves.csv", "MANIFEST.json"} <= set(files)
    assert any(name.endswith(".png") for name in files)
    assert "## Feasibility (privileged reference)" in files["README.md"].decode()
    assert _bytes(again) == files
    assert result.seconds["total"] > 0
    # The tiers' statistics on a pool of two processes: the same set.
    pooled = tmp_path / "pooled" / protocol.result_set
    pooled.mkdir(parents=True)
    for name in ("episodes.csv", "feasibility.csv"):
        (pooled / name).write_bytes((ran / name).read_bytes())
    runner.rewrite(protocol, pooled, scale=0.03, reps=50, workers=2)
    assert _bytes(pooled) == files


def test_a_v1_result_set_renders_again_from_its_episode_file(tmp_path):
    """The same for v1's table over episodes: its leaderboard.csv, Markdown and figure
    from ``leaderboard_episodes.csv`` alone are the run's, byte for byte."""
    protocol = protocol_by_name("tiny")
    runner.run(protocol, ["P", "lead"], None, tmp_path / "run", progress=False)
    ran = tmp_path / "run" / protocol.result_set
    rows = report.read_rows(protocol, ran)
    result = runner.RunResult(protocol, protocol.check_tiers(None), rows=rows)
    runner.write(result, tmp_path / "again")
    files = _bytes(ran)
    assert {"leaderboard.csv", "leaderboard.png"} <= set(files)
    assert _bytes(tmp_path / "again" / protocol.result_set) == files


def test_a_row_as_written_keeps_six_digits():
    row = {"policy": "P", "rms_error_px": 12.3456789, "completion": 1 / 3, "steps": 17}
    (back,) = report.as_written([row], "v2")
    assert back["rms_error_px"] == 12.3457 and back["completion"] == 0.333333
    assert back["policy"] == "P" and back["steps"] == "17"
    assert math.isnan(report.as_written([{"rms_error_px": math.nan}], "v2")[0]["rms_error_px"])
