"""What a new user types works or says what to type (issue 23, item 5): built-in names in
any case, a suggestion for a near miss, and a leaderboard on the base install (no torch)
that skips the learned entries with one line instead of failing after writing."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from amr_gym.baselines.loader import LEARNED_ENTRIES, canonical_spec
from amr_gym.cli import main


@pytest.mark.parametrize(
    "given, want",
    [
        ("ppo", "PPO"),
        ("Lead", "lead"),
        ("lqg", "LQG"),
        ("ppo-dr", "PPO-DR"),
        ("p", "P"),
        ("FeedForward", "feedforward"),
        ("mine=ppo", "mine=PPO"),
        ("PPO", "PPO"),
        ("my_policy.py:make", "my_policy.py:make"),
        ("model.ZIP", "model.ZIP"),
        ("nosuch", "nosuch"),
    ],
)
def test_builtin_names_are_matched_in_any_case(given, want):
    assert canonical_spec(given) == want


def test_evaluate_takes_ppo_in_lower_case(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    for argv in (["ppo"], ["--policy", "PPO"]):
        out = tmp_path / argv[-1]
        assert main(["evaluate", *argv, "--track", "oval", "--out", str(out)]) == 0
        assert (out / "evaluate_PPO" / "evaluate_PPO.csv").is_file()
    lower, upper = (
        (tmp_path / d / "evaluate_PPO" / "evaluate_PPO.csv").read_text() for d in ("ppo", "PPO")
    )
    assert lower == upper


@pytest.mark.parametrize(
    "policy, hint", [("ppo-dx", "did you mean 'PPO-DR'?"), ("lqr", "did you mean 'LQG'?")]
)
def test_a_near_miss_gets_a_suggestion(policy, hint, capsys, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["evaluate", "--policy", policy, "--out", str(tmp_path)])
    assert info.value.code == 2
    assert hint in capsys.readouterr().err


def test_the_policy_is_given_once(capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(["evaluate", "lead", "--policy", "P", "--out", str(tmp_path)])
    assert "give the policy once" in capsys.readouterr().err


#: Makes torch (and SB3, which imports it) unimportable, as on ``pip install amr-gym``: a
#: finder ahead of all others that does not find them (``sys.modules[name] = None`` would
#: do too, but SciPy's array-API helpers read ``sys.modules["torch"]`` and fail on None).
NO_TORCH = """
import sys


class _NoTorch:
    @staticmethod
    def find_spec(name, path=None, target=None):
        if name.split(".")[0] in ("torch", "stable_baselines3", "sb3_contrib"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _NoTorch)
"""


def test_the_leaderboard_without_torch_skips_the_learned_entries(tmp_path):
    shim = tmp_path / "shim"
    shim.mkdir()
    (shim / "sitecustomize.py").write_text(NO_TORCH)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(shim), *sys.path])}
    probe = subprocess.run(
        [sys.executable, "-c", "import torch"], env=env, capture_output=True, text=True
    )
    assert probe.returncode != 0 and "torch" in probe.stderr  # the shim works
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-c", "import sys; from amr_gym.cli import main; sys.exit(main())"]
        + ["leaderboard", "--protocol", "tiny", "--no-progress", "--out", str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    skipped = [line for line in done.stderr.splitlines() if "learned entries" in line]
    assert skipped == [
        "skipping the learned entries PPO: they need the 'train' extra (pip install "
        "'amr-gym[train]'; ModuleNotFoundError: No module named 'torch')"
    ]
    with (out / "leaderboard" / "leaderboard.csv").open() as f:
        names = {row["policy"] for row in csv.DictReader(f)}
    assert names == {"P", "lead", "PID"} and not names & set(LEARNED_ENTRIES)
