"""The protocol and the leaderboard: split, rows, CIs, broken entries, reproduction of the
stored P and lead rows."""

import csv
import textwrap
from pathlib import Path

import numpy as np
import pytest

import amr_gym
from amr_gym.bench import leaderboard, scoring
from amr_gym.bench.protocol import (
    ENV_ID,
    EVAL_SEEDS,
    PROTOCOL_VERSION,
    TEST_TRACKS,
    TRAIN_TRACKS,
    VALIDATION_TRACKS,
    Protocol,
    default_plant,
    default_protocol,
    split_of,
    tiny_protocol,
)
from amr_gym.cli import main

RESULTS = Path(__file__).resolve().parent.parent / "results"

BROKEN = textwrap.dedent("""
    import numpy as np

    def raises(obs):
        raise RuntimeError("my policy broke")

    def nan(obs):
        return np.array([np.nan], dtype=np.float32)

    def wrong_shape(obs):
        return np.zeros(3, dtype=np.float32)

    def good(obs):
        return np.array([0.0015 * (160.0 - float(obs[0]))], dtype=np.float32)
""")


def test_split_is_disjoint_and_fixed():
    assert not set(TRAIN_TRACKS) & set(TEST_TRACKS)
    assert not set(TRAIN_TRACKS) & set(VALIDATION_TRACKS)
    assert not set(VALIDATION_TRACKS) & set(TEST_TRACKS)
    assert "competition" in TEST_TRACKS and split_of("competition") == "test"
    assert split_of("generated-7") == "train" and split_of("oval") == "none"
    p = default_protocol()
    assert p.tracks == TEST_TRACKS and p.seeds == EVAL_SEEDS and p.plant == default_plant()
    assert p.env_kwargs["measurement_noise_px"] > 0 and p.env_kwargs["start_offset_px"] > 0


def test_protocol_rejects_training_tracks_and_empty_sets():
    with pytest.raises(ValueError, match="overlap the training split: generated-3"):
        Protocol(tracks=("competition", "generated-3"))
    with pytest.raises(ValueError, match="needs tracks and seeds"):
        Protocol(seeds=())


def test_bootstrap_ci():
    mean, lo, hi = leaderboard.bootstrap_ci([1.0, 2.0, 3.0, 4.0, 100.0])
    assert mean == pytest.approx(22.0) and lo < mean < hi
    assert leaderboard.bootstrap_ci([1.0, 2.0, 3.0, 4.0, 100.0]) == (mean, lo, hi)
    assert leaderboard.bootstrap_ci([5.0]) == (5.0, 5.0, 5.0)
    assert all(np.isnan(leaderboard.bootstrap_ci([float("nan")])))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("board")
    path = out / "broken.py"
    path.write_text(BROKEN)
    specs = [
        "P",
        "lead",
        f"{path}:raises",
        f"{path}:nan",
        f"{path}:wrong_shape",
        f"{path}:good",
        f"{path}:absent",
    ]
    return out, leaderboard.run(specs, tiny_protocol(), out, progress=False)


def test_rows_record_versions_and_seeds(tiny_run):
    out, result = tiny_run
    rows = list(csv.DictReader((out / "leaderboard" / "leaderboard_episodes.csv").open()))
    assert {r["policy"] for r in rows} == {"P", "lead", "broken:good"}
    for r in rows:
        assert r["env_id"] == ENV_ID and r["package_version"] == amr_gym.__version__
        assert r["protocol_version"] == PROTOCOL_VERSION and r["protocol"] == "tiny"
        assert r["plant"] == tiny_protocol().plant and r["seed"] == "0"
    summary = list(csv.DictReader((out / "leaderboard" / "leaderboard.csv").open()))
    lead = next(r for r in summary if r["policy"] == "lead")
    assert float(lead["effort_vs_lead"]) == pytest.approx(1.0)
    assert (
        float(lead["rms_error_px_lo"])
        <= float(lead["rms_error_px"])
        <= float(lead["rms_error_px_hi"])
    )
    assert lead["seeds"] == "0" and lead["tracks"] == " ".join(TEST_TRACKS[:2])
    assert (out / "leaderboard" / "leaderboard.png").stat().st_size > 1000


def test_broken_entries_are_named_and_others_written(tiny_run):
    out, result = tiny_run
    messages = {f.policy.rsplit(":", 1)[1]: f.message for f in result.failures}
    assert set(messages) == {"raises", "nan", "wrong_shape", "absent"}
    episode = "on track 'competition', seed 0, step 0"
    assert "'broken:raises'" in messages["raises"] and episode in messages["raises"]
    assert "my policy broke" in messages["raises"]
    assert "non-finite" in messages["nan"] and episode in messages["nan"]
    assert "shape (3,)" in messages["wrong_shape"] and episode in messages["wrong_shape"]
    assert "has no attribute 'absent'" in messages["absent"]
    md = (out / "leaderboard" / "leaderboard.md").read_text()
    assert "## Entries that failed" in md and "my policy broke" in md
    assert "| lead |" in md and "| P |" in md and "| broken:good |" in md


def test_user_function_equals_p(tiny_run):
    _, result = tiny_run
    by = {(r["policy"], r["track"]): r for r in result.rows}
    for track in TEST_TRACKS[:2]:
        assert by[("broken:good", track)]["rms_error_px"] == by[("P", track)]["rms_error_px"]


def test_reproduces_the_stored_p_and_lead_rows():
    stored_path = RESULTS / "leaderboard" / "leaderboard_episodes.csv"
    if not stored_path.exists():
        pytest.skip("no stored leaderboard (run `amr-gym leaderboard`)")
    stored = list(csv.DictReader(stored_path.open()))
    plant = stored[0]["plant"]
    protocol = tiny_protocol(plant=plant)
    fresh = leaderboard.run(["P", "lead"], protocol, None, progress=False).rows
    fresh_rows = list(
        csv.DictReader(scoring.to_csv(fresh, leaderboard.EPISODE_FILE_COLUMNS).splitlines())
    )
    keys = [c for c in scoring.EPISODE_COLUMNS]
    wanted = {
        (r["policy"], r["track"], r["seed"]): r for r in stored if r["policy"] in ("P", "lead")
    }
    assert len(fresh_rows) == 4
    for row in fresh_rows:
        ref = wanted[(row["policy"], row["track"], row["seed"])]
        assert {k: row[k] for k in keys} == {k: ref[k] for k in keys}
        assert row["protocol_version"] == ref["protocol_version"]


def test_cli_writes_files_and_fails_on_a_broken_entry(tmp_path):
    path = tmp_path / "broken.py"
    path.write_text(BROKEN)
    code = main(
        [
            "leaderboard",
            "--protocol",
            "tiny",
            "--no-builtins",
            "--no-progress",
            "--out",
            str(tmp_path / "a"),
            "P",
        ]
    )
    assert code == 0 and (tmp_path / "a" / "leaderboard" / "leaderboard.md").exists()
    code = main(
        [
            "leaderboard",
            "--protocol",
            "tiny",
            "--no-builtins",
            "--no-progress",
            "--out",
            str(tmp_path / "b"),
            "P",
            f"{path}:nan",
        ]
    )
    assert code == 1
    assert "| P |" in (tmp_path / "b" / "leaderboard" / "leaderboard.md").read_text()


def test_batched_and_scalar_leaderboards_agree():
    # The batched loop (the native vector env) replaces the scalar one: the classical
    # entries' rows are the same bit for bit; PPO's the same episodes, scores within 1e-5.
    from amr_gym.bench import leaderboard as lb
    from amr_gym.bench.protocol import tiny_protocol

    protocol = tiny_protocol()
    kwargs = dict(protocol=protocol, out_dir=None, progress=False)
    scalar = lb.run(["P", "lead", "PID", "PPO"], batched=False, **kwargs).rows
    batched = lb.run(["P", "lead", "PID", "PPO"], batched=True, **kwargs).rows
    assert [r["policy"] for r in scalar] == [r["policy"] for r in batched]
    for a, b in zip(scalar, batched, strict=True):
        if a["policy"] != "PPO":
            assert a == b
            continue
        assert (a["steps"], a["end"], a["completed"]) == (b["steps"], b["end"], b["completed"])
        for key in ("rms_error_px", "rms_dv", "return"):
            assert b[key] == pytest.approx(a[key], rel=1e-5)


def test_torch_threads_are_restored():
    import torch

    from amr_gym.baselines.ppo import torch_threads

    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
