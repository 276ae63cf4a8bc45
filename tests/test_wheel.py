"""The built wheel works from anywhere: shipped weights and config are package data, the
leaderboard and the trainer run outside the checkout (issue 10, item 17)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, timeout=900):
    # no PYTHONPATH: the checkout must not leak into the fresh venv
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert out.returncode == 0, f"{cmd}: {out.stdout[-2000:]}\n{out.stderr[-4000:]}"
    return out


@pytest.mark.slow
def test_the_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    # build from a copy: setuptools writes build/ and *.egg-info next to the sources
    src = tmp_path / "src"
    shutil.copytree(
        ROOT, src, ignore=shutil.ignore_patterns(".venv", "runs", "*.egg-info", "build")
    )
    _run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-w", str(dist)], tmp_path)
    (wheel,) = dist.glob("amr_gym-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "amr_gym/baselines/weights/ppo.zip" in names
    assert "amr_gym/train/configs/ppo.json" in names
    top = {n.split("/", 1)[0] for n in names}
    assert not top & {"baselines", "train", "assignments", "tests", "results"}, top

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path)
    python = venv / "bin" / "python"
    pip = [str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    _run([*pip, "torch==2.13.0"], tmp_path, timeout=1800)
    _run([*pip, f"{wheel}[train]"], tmp_path, timeout=1800)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    amr_gym = venv / "bin" / "amr-gym"
    out = _run([str(amr_gym), "leaderboard", "--protocol", "tiny", "--no-progress"], elsewhere)
    assert "| PPO |" in out.stdout and "| lead |" in out.stdout
    board = elsewhere / "results" / "leaderboard"
    assert {p.name for p in board.iterdir()} >= {"leaderboard.md", "leaderboard.png"}
    _run(
        [str(python), "-c", f"from amr_gym.utils.atomic import verify; verify({str(board)!r})"],
        elsewhere,
    )
    out = _run([str(python), "-m", "amr_gym.train.ppo", "--help"], elsewhere)
    assert "usage: python -m amr_gym.train.ppo" in out.stdout
    where = _run([str(python), "-c", "import amr_gym; print(amr_gym.__file__)"], elsewhere)
    assert str(venv) in where.stdout
