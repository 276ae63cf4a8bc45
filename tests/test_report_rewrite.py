"""The one report renders every committed result set again from its episode rows alone.

Each result set of ``results/`` that the report writes is rendered again from its
per-episode rows (no episode is run) into a temporary directory and compared with the
committed one, file by file: protocol v1's ``results/leaderboard`` (kinematic plant) and
``results/dynamic/leaderboard`` (dynamic plant), v2's ``results/leaderboard_v2``, v3's
``results/leaderboard_v3`` and the statistics report ``results/stats``.

Byte for byte: every Markdown file, the episode (and feasibility) rows, and every figure
but those named in :data:`ROUNDED`. The committed sets were written by the runs
themselves, from the episodes at full precision; their episode files keep 6 significant
digits (:func:`amr_gym.bench.scoring.to_csv`). So a summary CSV recomputed from the
episode file may differ from the committed one in its last digits (each cell is checked
to 1e-4 relative: a bootstrap percentile may move to the neighbouring resample), and a
curve figure drawn from those means by one level of a few anti-aliased pixels (checked).
``MANIFEST.json`` is compared on its file list and on the digests of the byte-identical
files: its ``environment`` block records the Python and packages of the machine that
writes it. Slow: minutes per tiered set (2000 bootstrap resamples per interval, as
committed).
"""

import csv
import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from amr_gym.bench import report, runner
from amr_gym.bench.protocols import protocol_by_name

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
#: Files recomputed from the 6-digit episode file: numbers to 1e-5, figures to a few pixels.
ROUNDED = {"leaderboard.csv", "curves.csv", "gap.csv", "leading.csv"}
ROUNDED |= {"robustness_classical.png", "robustness_learned.png"}
ROUNDED |= {f"tier_{t}.csv" for t in "abcde"}

pytestmark = pytest.mark.slow


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _same_csv(a: Path, b: Path) -> None:
    with a.open(newline="") as fa, b.open(newline="") as fb:
        ra, rb = list(csv.reader(fa)), list(csv.reader(fb))
    assert len(ra) == len(rb) and ra[0] == rb[0], a.name
    for x_row, y_row in zip(ra[1:], rb[1:], strict=True):
        for col, x, y in zip(ra[0], x_row, y_row, strict=True):
            try:
                fx, fy = float(x), float(y)
            except ValueError:
                assert x == y, (a.name, col)
                continue
            assert math.isclose(fx, fy, rel_tol=1e-4, abs_tol=1e-9) or (
                math.isnan(fx) and math.isnan(fy)
            ), (a.name, col, x, y)


def _same_png(a: Path, b: Path) -> None:
    import matplotlib.image as mpimg

    x, y = mpimg.imread(a), mpimg.imread(b)
    assert x.shape == y.shape, a.name
    off = np.abs(x - y).max(axis=-1)
    assert off.max() <= 2.5 / 255 and (off > 0).mean() < 1e-3, a.name


def _same_set(fresh: Path, committed: Path) -> None:
    """Every file of ``committed`` and nothing else is in ``fresh`` (see module)."""
    names = sorted(p.name for p in committed.iterdir())
    assert sorted(p.name for p in fresh.iterdir()) == names
    exact = [n for n in names if n not in ROUNDED and n != "MANIFEST.json"]
    differ = [n for n in exact if _sha(fresh / n) != _sha(committed / n)]
    assert not differ, f"rendered again, these differ from {committed}: {differ}"
    for name in set(names) & ROUNDED:
        (_same_png if name.endswith(".png") else _same_csv)(fresh / name, committed / name)
    if "MANIFEST.json" in names:
        got, want = (json.loads((d / "MANIFEST.json").read_text()) for d in (fresh, committed))
        assert sorted(got["files"]) == sorted(want["files"])
        assert all(got["files"][n] == want["files"][n] for n in exact)


def _copy(committed: Path, into: Path, names) -> Path:
    if not (committed / names[0]).exists():
        pytest.skip(f"no committed {committed / names[0]}")
    into.mkdir(parents=True)
    for name in names:
        if (committed / name).exists():
            shutil.copy(committed / name, into / name)
    return into


@pytest.mark.parametrize("name", ["v2", "v3"])
def test_a_tiered_result_set_renders_again(name, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the paper tier's section reads results/conditions/
    protocol = protocol_by_name(name)
    committed = RESULTS / protocol.result_set
    path = _copy(committed, tmp_path / protocol.result_set, ["episodes.csv", "feasibility.csv"])
    runner.rewrite(protocol, path)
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


def test_a_rounded_difference_is_caught(tmp_path):
    """The checks can fail: a number off in its 4th digit, a changed pixel."""
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("policy,x\nP,1.23456\n")
    b.write_text("policy,x\nP,1.23346\n")
    with pytest.raises(AssertionError):
        _same_csv(a, b)
    import matplotlib.pyplot as plt

    img = np.zeros((20, 20, 3))
    plt.imsave(a.with_suffix(".png"), img)
    img[:4, :4] = 1.0
    plt.imsave(b.with_suffix(".png"), img)
    with pytest.raises(AssertionError):
        _same_png(a.with_suffix(".png"), b.with_suffix(".png"))
