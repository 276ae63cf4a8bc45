"""Bad command lines are argparse errors (exit status 2, naming what is allowed), found
before any work is done (issue 10, item 21)."""

from __future__ import annotations

import pytest

import amr_gym
from amr_gym.cli import COMMANDS, build_parser, main
from amr_gym.plants import PLANTS


def _usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    return " ".join(capsys.readouterr().err.split())


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--plant", "foo"], f"unknown plant 'foo': expected one of {', '.join(PLANTS)}"),
        (["--track", "nosuch"], "unknown track 'nosuch': expected one of competition, oval"),
        (["--laps", "0"], "argument --laps: expected an integer >= 1, got 0"),
        (["--episodes", "-1"], "argument --episodes: expected an integer >= 1, got -1"),
        (["--timeout", "0"], "argument --timeout: expected a finite number > 0"),
        (["--policy", "x|y.py:f"], "entry 'x|y:f': the name may not contain '|'"),
    ],
)
def test_evaluate_rejects_bad_options(argv, message, capsys, tmp_path):
    err = _usage_error(["evaluate", "--out", str(tmp_path), *argv], capsys)
    assert message in err and "usage: amr-gym evaluate" in err


def test_an_unwritable_out_is_refused_before_running(tmp_path, capsys):
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("")
    err = _usage_error(["evaluate", "--out", str(not_a_dir / "sub")], capsys)
    assert "is not a directory" in err
    # /proc refuses new files even to root, for whom access() always says yes
    err = _usage_error(["leaderboard", "--protocol", "tiny", "--out", "/proc/amr-gym"], capsys)
    assert "argument --out: /proc/amr-gym: cannot write in /proc" in err


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"amr-gym {amr_gym.__version__}"


def test_duplicate_entry_names_are_an_error(capsys, tmp_path):
    err = _usage_error(
        ["leaderboard", "--protocol", "tiny", "--out", str(tmp_path), "lead=P"], capsys
    )
    assert "two entries are named 'lead' ('lead' and 'lead=P')" in err
    assert not (tmp_path / "leaderboard").exists()


@pytest.mark.parametrize("filename", ["a|b.py", "new\nline.py"])
def test_names_that_break_the_table_are_an_error(filename, capsys, tmp_path):
    path = tmp_path / filename
    path.write_text("def good(obs):\n    return [0.0]\n")
    argv = ["leaderboard", "--protocol", "tiny", "--no-builtins", "--out", str(tmp_path)]
    err = _usage_error([*argv, f"{path}:good"], capsys)
    assert "the name may not contain" in err and "NAME=SPEC" in err


def test_failure_messages_cannot_add_table_rows():
    from amr_gym.bench import leaderboard
    from amr_gym.bench.protocol import tiny_protocol

    result = leaderboard.Result(tiny_protocol())
    result.failures.append(leaderboard.Failure("x", "boom\n| fake | 100 |"))
    md = leaderboard.markdown(result)
    assert "- boom \\| fake \\| 100 \\|" in md
    assert not [line for line in md.splitlines() if line.startswith("| fake")]


def test_help_shows_no_sphinx_markup():
    parser = build_parser()
    texts = [parser.format_help()]
    choices = parser._subparsers._group_actions[0].choices
    texts += [choices[name].format_help() for name in choices]
    assert len(texts) == len(COMMANDS) + 1
    for text in texts:
        assert ":mod:" not in text and ":class:" not in text and "``" not in text
