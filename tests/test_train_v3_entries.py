"""Merging new entries into the committed v3 leaderboard (``amr_gym.train.v3_entries``)
and the ablations' intervals (``amr_gym.train.ablations``): file logic and statistics,
checked against hand-built inputs and independent computations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from amr_gym.bench.protocol_v3_data import ENTRY_FAMILIES, V3_ENTRIES
from amr_gym.train import ablations, v3_entries

RESULTS = Path(__file__).resolve().parents[1] / "results" / "leaderboard_v3"


def test_v3_lists_the_issue_22_entries_as_learned():
    for name in ("PPO-hist", "PPO-residual", "RPPO-hist"):
        assert name in V3_ENTRIES
        assert ENTRY_FAMILIES[name] == "learned"
    assert V3_ENTRIES[-3:] == ("PPO-hist", "PPO-residual", "RPPO-hist")  # after the old ones


def _set(tmp_path: Path, names: list[str]) -> tuple[Path, str]:
    """A fake result set: the committed header and two rows per name."""
    header = (RESULTS / "episodes.csv").read_text(encoding="utf-8").splitlines()[0] + "\n"
    width = header.count(",")
    result = tmp_path / "leaderboard_v3"
    result.mkdir()
    lines = [f"{n},{i}" + "," * (width - 1) + "\n" for n in names for i in range(2)]
    (result / "episodes.csv").write_text(header + "".join(lines), encoding="utf-8")
    return result, header


def _rows(tmp_path: Path, header: str, rows: dict[str, list[str]]) -> Path:
    new = tmp_path / "rows"
    new.mkdir()
    width = header.count(",")
    for name, lines in rows.items():
        text = "".join(line + "," * (width - 1) + "\n" for line in lines)
        (new / name).write_text(header + text, encoding="utf-8")
    return new


@pytest.mark.parametrize(
    "rows, message",
    [
        ({"x.csv": ["LQG,1"]}, "already has rows"),
        ({"x.csv": ["nobody,1"]}, "not in protocol v3's entries"),
        ({"x.csv": ["PPO-hist,1", "PPO-residual,2"]}, "one entry's rows"),
        ({"x.csv": ["PPO-hist,1"]}, "no rows for PPO-residual"),
    ],
)
def test_merge_rejects_rows_it_cannot_place(tmp_path, rows, message):
    old = [n for n in V3_ENTRIES if n not in ("PPO-hist", "PPO-residual")]
    result, header = _set(tmp_path, old)
    before = (result / "episodes.csv").read_bytes()
    with pytest.raises(ValueError, match=message):
        v3_entries.merge(_rows(tmp_path, header, rows), result)
    assert (result / "episodes.csv").read_bytes() == before  # nothing written


@pytest.mark.parametrize(
    "rows, replace, message",
    [
        ({"x.csv": ["PPO-hist,1"]}, ["PID"], "cannot replace PID: the new rows"),
        ({"x.csv": ["PPO-hist,1"]}, ["PPO-hist"], "cannot replace PPO-hist: .*episodes.csv"),
    ],
)
def test_replace_needs_rows_on_both_sides(tmp_path, rows, replace, message):
    result, header = _set(tmp_path, [n for n in V3_ENTRIES if n != "PPO-hist"])
    with pytest.raises(ValueError, match=message):
        v3_entries.combine(result, _rows(tmp_path, header, rows), replace)


def test_replace_puts_the_new_rows_in_the_old_ones_place(tmp_path):
    """The replaced entry's rows are the new ones, in its place in the protocol's order;
    every other line is the committed one, byte for byte."""
    result, header = _set(tmp_path, list(V3_ENTRIES))
    new = _rows(tmp_path, header, {"LQG.csv": ["LQG,new0", "LQG,new1", "LQG,new2"]})
    text, kept = v3_entries.combine(result, new, ["LQG"])
    old = (result / "episodes.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    lines = text.splitlines(keepends=True)
    assert lines[0] == header
    names = [line.split(",", 1)[0] for line in lines[1:]]
    assert names == [n for n in V3_ENTRIES for _ in range(3 if n == "LQG" else 2)]
    assert [ln for ln in lines[1:] if not ln.startswith("LQG,")] == kept
    assert kept == [ln for ln in old[1:] if not ln.startswith("LQG,")]
    assert [ln.split(",")[1] for ln in lines if ln.startswith("LQG,")] == ["new0", "new1", "new2"]
    with pytest.raises(ValueError, match="already has rows.*--replace LQG"):
        v3_entries.combine(result, new)


def test_merge_rejects_other_columns(tmp_path):
    result, _ = _set(tmp_path, list(V3_ENTRIES[:-2]))
    new = tmp_path / "rows"
    new.mkdir()
    (new / "PPO-hist.csv").write_text("policy,track\nPPO-hist,t\n", encoding="utf-8")
    with pytest.raises(ValueError, match="columns differ"):
        v3_entries.merge(new, result)


def test_entry_file_names_one_csv_per_entry(tmp_path):
    assert v3_entries.entry_file(tmp_path, "PPO-hist") == tmp_path / "PPO-hist.csv"
    assert v3_entries.entry_file(tmp_path, "a/b.zip").parent == tmp_path


def test_ablation_intervals_match_an_independent_mean_and_dominance():
    """Point estimates are the matrix means; a variant better on every task has
    P(better) = 1 against the reference, a worse one 0; intervals hold the point."""
    rng = np.random.default_rng(0)
    ref = 20 + rng.random((1, 30))
    errors = {"ref": ref, "better": ref - 5 + rng.random((3, 30)), "worse": ref + 10}
    laps = {k: np.ones_like(v) for k, v in errors.items()}
    laps["worse"][0, :15] = 0
    rows = {r["variant"]: r for r in ablations.summarise(errors, laps, reps=200)}
    for name, m in errors.items():
        assert rows[name]["lap_eq_px"] == pytest.approx(m.mean())
        assert rows[name]["lap_eq_low"] <= rows[name]["lap_eq_px"] <= rows[name]["lap_eq_high"]
    assert rows["better"]["poi"] == pytest.approx(1.0)
    assert rows["worse"]["poi"] == pytest.approx(0.0)
    assert rows["worse"]["laps_pct"] == pytest.approx(50.0)
    assert rows["better"]["seeds"] == 3 and "poi" not in rows["ref"]
    assert "| better | 3 | 100 |" in ablations.table(list(rows.values()))


@pytest.mark.parametrize(
    "errors, message",
    [
        ({"ref": np.ones((1, 3))}, "at least one variant"),
        ({"ref": np.ones((1, 3)), "x": np.ones((1, 4))}, "same tasks"),
    ],
)
def test_ablation_summary_rejects_bad_matrices(errors, message):
    laps = {k: np.ones_like(v) for k, v in errors.items()}
    with pytest.raises(ValueError, match=message):
        ablations.summarise(errors, laps, reps=50)


@pytest.mark.parametrize("text", ["nolabel", "=a", "label="])
def test_variant_spec_needs_a_label_and_a_directory(text):
    with pytest.raises(ValueError, match="label=dir"):
        ablations.parse_variant(text)


def test_variant_spec_parses_seeds():
    assert ablations.parse_variant("k = 4=a,b") == ("k = 4", [Path("a"), Path("b")])


def test_a_run_without_a_model_is_named(tmp_path):
    (tmp_path / "config.json").write_text('{"features": {}}', encoding="utf-8")
    with pytest.raises(FileNotFoundError, match="no best_model.zip"):
        ablations.controller_of(tmp_path)
