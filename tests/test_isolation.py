"""User entries run in their own process: one bad entry cannot take the others down
(issue 10, items 5-8 and the garbage action of item 11 in the leaderboard)."""

from __future__ import annotations

import csv
import dataclasses
import textwrap

import pytest

from amr_gym.bench import isolation, leaderboard, scoring
from amr_gym.bench.protocol import ENV_ID, tiny_protocol
from amr_gym.cli import main

HOSTILE = textwrap.dedent("""
    import os, sys, time
    import numpy as np

    def good(obs):
        return np.array([0.0015 * (160.0 - float(obs[0]))], dtype=np.float32)

    def exits(obs):
        sys.exit(0)

    def interrupts(obs):
        raise KeyboardInterrupt

    def crashes(obs):
        os._exit(3)

    def hangs(obs):
        time.sleep(1e6)

    def string(obs):
        return "0.0"

    def chatty(obs):
        print("| fake | 100 [100, 100] | 0.00 |", flush=True)
        print("to stderr", file=sys.stderr, flush=True)
        return good(obs)

    class Module:
        training = True  # what every torch.nn.Module has

        def reset(self):
            pass

        def act(self, obs):
            return good(obs)
""")


#: One episode per entry keeps the board short (the hang costs the timeout).
ONE = dataclasses.replace(tiny_protocol(), tracks=tiny_protocol().tracks[1:])


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    path = tmp_path_factory.mktemp("hostile") / "hostile.py"
    path.write_text(HOSTILE)
    return path


@pytest.fixture(scope="module")
def board(hostile, tmp_path_factory):
    out = tmp_path_factory.mktemp("board")
    names = ["good", "exits", "interrupts", "crashes", "hangs", "string", "chatty", "Module"]
    specs = ["P"] + [f"{hostile}:{n}" for n in names]
    result = leaderboard.run(specs, ONE, out, progress=False, timeout_s=3.0)
    return out, result


def test_dead_entries_are_named_with_their_reason(board):
    _, result = board
    reasons = {f.policy.rsplit(":", 1)[1]: f.message for f in result.failures}
    assert set(reasons) == {"exits", "interrupts", "crashes", "hangs", "string"}
    assert "called sys.exit(0)" in reasons["exits"]
    assert "raised KeyboardInterrupt" in reasons["interrupts"]
    assert "process died (exit code 3)" in reasons["crashes"]
    assert "after 3 s (timeout); killed" in reasons["hangs"]
    assert "returned '0.0'" in reasons["string"] and "step 0" in reasons["string"]


def test_the_other_entries_are_scored_and_written(board):
    out, result = board
    scored = {s["policy"] for s in result.summaries}
    assert scored == {"P", "hostile:good", "hostile:chatty", "hostile:Module"}
    rows = list(csv.DictReader((out / "leaderboard" / "leaderboard_episodes.csv").open()))
    assert {r["policy"] for r in rows} == scored
    by = {(r["policy"], r["track"]): r for r in rows}
    for policy in ("hostile:good", "hostile:chatty", "hostile:Module"):
        for track in ONE.tracks:
            assert by[(policy, track)]["rms_error_px"] == by[("P", track)]["rms_error_px"]


def test_an_entrys_output_is_captured_not_mixed_into_the_table(board):
    out, result = board
    assert "| fake |" in result.outputs["hostile:chatty"]
    assert "to stderr" in result.outputs["hostile:chatty"]
    md = (out / "leaderboard" / "leaderboard.md").read_text()
    assert "| fake |" not in md


def test_cli_prints_the_table_without_the_entrys_output(hostile, tmp_path, capsys):
    code = main(
        ["leaderboard", "--protocol", "tiny", "--no-builtins", "--no-progress"]
        + ["--out", str(tmp_path), f"{hostile}:chatty", f"{hostile}:exits"]
    )
    captured = capsys.readouterr()
    assert code == 1
    assert "| hostile:chatty |" in captured.out and "| fake |" not in captured.out
    assert "hostile:chatty> | fake |" in captured.err
    assert "called sys.exit(0)" in captured.err


def test_isolated_rows_equal_in_process_rows(hostile):
    protocol = tiny_protocol()
    specs = ["P", f"{hostile}:good"]
    inside = leaderboard.run(specs, protocol, None, progress=False, isolate=False).rows
    outside = leaderboard.run(specs, protocol, None, progress=False, isolate=True).rows
    # a built-in forced through the child process gives the same rows too
    child = isolation.run_isolated(
        "P",
        protocol.episodes,
        env_id=ENV_ID,
        env_kwargs=protocol.env_kwargs,
        row_fields=protocol.row_fields(),
        with_source=True,
    )
    assert child.error is None
    columns = leaderboard.EPISODE_FILE_COLUMNS
    assert scoring.to_csv(inside, columns) == scoring.to_csv(outside, columns)
    assert scoring.to_csv(child.rows, columns) == scoring.to_csv(inside[:2], columns)
    for got, want in zip(child.rows, inside[:2], strict=True):
        assert got.keys() == want.keys()
        for key in want:
            same = got[key] == want[key] or (got[key] != got[key] and want[key] != want[key])
            assert same, (key, got[key], want[key])


def test_a_training_attribute_that_is_no_dict_runs_in_process(hostile):
    result = leaderboard.run(
        [f"{hostile}:Module"], tiny_protocol(), None, progress=False, isolate=False
    )
    assert not result.failures and len(result.rows) == 2


def test_timeout_must_be_positive():
    with pytest.raises(ValueError, match="timeout_s must be a positive number"):
        isolation.run_isolated("P", [("competition", 0)], timeout_s=0)


def test_a_wrong_plant_warning_comes_back_from_the_child(tmp_path):
    path = tmp_path / "trained.py"
    path.write_text(
        "class Trained:\n"
        "    training = {'plant': 'identified'}\n"
        "    def reset(self):\n        pass\n"
        "    def act(self, obs):\n        return [0.0015 * (160.0 - float(obs[0]))]\n"
    )
    with pytest.warns(UserWarning, match="trained on plant 'identified', the protocol runs"):
        result = leaderboard.run([f"{path}:Trained"], ONE, None, progress=False)
    assert not result.failures


def test_protocol_v2_passes_on_an_isolated_entrys_warning_once(tmp_path):
    """v2 runs an isolated entry once per tier block; its warning reaches the caller, once."""
    import warnings

    from amr_gym.bench import leaderboard_v2

    path = tmp_path / "trained.py"
    path.write_text(
        "class Trained:\n"
        "    training = {'plant': 'identified'}\n"
        "    def reset(self):\n        pass\n"
        "    def act(self, obs):\n        return [0.0015 * (160.0 - float(obs[0]))]\n"
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = leaderboard_v2.run(
            [f"{path}:Trained"], ("d",), None, scale=0.01, progress=False, reps=20
        )
    assert not result.failures and len(result.rows) > 1
    mine = [w for w in caught if "trained on plant 'identified'" in str(w.message)]
    assert len(mine) == 1


def test_evaluate_runs_a_file_policy_isolated(hostile, tmp_path, capsys):
    argv = ["evaluate", "--policy", f"{hostile}:chatty", "--track", "oval", "--out", str(tmp_path)]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "| fake |" not in captured.out and "hostile_chatty> | fake |" not in captured.err
    assert "hostile:chatty> | fake |" in captured.err
    from amr_gym.utils.atomic import verify

    manifest = verify(tmp_path / "evaluate_hostile_chatty")
    assert set(manifest["files"]) == {"evaluate_hostile_chatty.csv", "evaluate_hostile_chatty.json"}
    with pytest.raises(SystemExit, match="entry 'hostile:exits' called sys.exit"):
        main(["evaluate", "--policy", f"{hostile}:exits", "--out", str(tmp_path)])
