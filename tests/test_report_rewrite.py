"""The one report renders every committed result set again from its episode rows alone.

Each result set of ``results/`` that the report writes is rendered again from its
per-episode rows (no episode is run) into a temporary directory and compared with the
committed one, file by file: protocol v1's ``results/leaderboard`` (kinematic plant) and
``results/dynamic/leaderboard`` (dynamic plant), v2's ``results/leaderboard_v2``, v3's
``results/leaderboard_v3`` and the statistics report ``results/stats``.

Byte for byte, every file: the runs compute their tables, statistics and figures from
the episode rows as the episode file holds them (6 significant digits,
:func:`amr_gym.bench.report.as_written`), so a rendering from that file is the run's set.
``MANIFEST.json`` is compared on its file list and digests: its ``environment`` block
records the Python and packages of the machine that writes it. Slow: minutes per tiered
set (2000 bootstrap resamples per interval, as committed).
"""

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from amr_gym.bench import report, runner
from amr_gym.bench.protocols import protocol_by_name

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
pytestmark = pytest.mark.slow


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _same_set(fresh: Path, committed: Path) -> None:
    """Every file of ``committed`` and nothing else is in ``fresh``, byte for byte (the
    manifest: its file list and digests)."""
    names = sorted(p.name for p in committed.iterdir())
    assert sorted(p.name for p in fresh.iterdir()) == names
    exact = [n for n in names if n != "MANIFEST.json"]
    differ = [n for n in exact if _sha(fresh / n) != _sha(committed / n)]
    assert not differ, f"rendered again, these differ from {committed}: {differ}"
    if "MANIFEST.json" in names:
        got, want = (json.loads((d / "MANIFEST.json").read_text()) for d in (fresh, committed))
        assert got["files"] == want["files"]


def _copy(committed: Path, into: Path, names) -> Path:
    if not (committed / names[0]).exists():
        pytest.skip(f"no committed {committed / names[0]}")
    into.mkdir(parents=True)
    for name in names:
        if (committed / name).exists():
            shutil.copy(committed / name, into / name)
    return into


@pytest.mark.parametrize(("name", "workers"), [("v2", 1), ("v3", 2)])
def test_a_tiered_result_set_renders_again(name, workers, tmp_path, monkeypatch):
    """v3's tiers' statistics on a pool of two processes (as ``--workers auto`` has them
    here): the committed set too."""
    monkeypatch.chdir(ROOT)  # the paper tier's section reads results/conditions/
    protocol = protocol_by_name(name)
    committed = RESULTS / protocol.result_set
    path = _copy(committed, tmp_path / protocol.result_set, ["episodes.csv", "feasibility.csv"])
    runner.rewrite(protocol, path, workers=workers)
    _same_set(path, committed)


@pytest.mark.parametrize("where", ["leaderboard", "dynamic/leaderboard"])
def test_a_v1_result_set_renders_again(where, tmp_path):
    committed = RESULTS / where
    if not (committed / "leaderboard_episodes.csv").exists():
        pytest.skip(f"no committed {committed}")
    rows = report.read_rows(protocol_by_name("default"), committed)
    protocol = protocol_by_name("default", rows[0]["plant"])
    # the kinematic set ends with the shipped PPO's training seeds (the CLI adds them)
    seeds = RESULTS / "ppo" / "seeds.md"
    extra = (seeds.read_text(encoding="utf-8"),) if where == "leaderboard" else ()
    result = runner.RunResult(protocol, protocol.check_tiers(None), rows=rows,
                              extra_sections=extra)  # fmt: skip
    runner.write(result, tmp_path)
    _same_set(tmp_path / protocol.result_set, committed)


def test_the_statistics_report_renders_again(tmp_path):
    from amr_gym.bench.report.statistics import v1_report

    episodes = RESULTS / "leaderboard" / "leaderboard_episodes.csv"
    if not episodes.exists():
        pytest.skip(f"no committed {episodes}")
    v1_report(episodes, tmp_path / "stats")
    _same_set(tmp_path / "stats", RESULTS / "stats")
