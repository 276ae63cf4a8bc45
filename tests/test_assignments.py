"""The assignment templates run and fail; practice mode says so; the secret's draws are
hidden, deterministic and disjoint from the public splits; the command line grades a
file and a folder (CSV, Markdown reports, figures)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amr_gym.bench import protocol
from amr_gym.classroom import grade as grader
from amr_gym.classroom import reidentify, secret
from amr_gym.plants.ensemble import load_ensemble
from amr_gym.world.tracks import FAMILIES

ROOT = Path(__file__).resolve().parents[1]
SECRET = secret.Secret(b"test secret of the grader tests, not a real one")
SHORT = {"n_tracks": 2, "n_seeds": 1}
TEMPLATE = ROOT / "assignments" / "beat_lead" / "student.py"


def test_beat_lead_template_ties_and_fails_in_practice_mode():
    v = grader.grade(TEMPLATE, secret=None, **SHORT)
    assert not v.passed and not v.error and v.exit_code == 1 and v.mode == "practice"
    assert "VERDICT: FAIL (beat_lead, practice)" in v.line()
    assert "not below the lead's" in v.reason
    assert v.scores["student_rms_error_px"] == v.scores["lead_rms_error_px"]


def test_reidentify_template_fails_on_the_hidden_robot():
    # Least-squares ARX on noisy closed-loop data is biased.
    path = ROOT / "assignments" / "reidentify_noise" / "student.py"
    v = grader.grade(path, secret=SECRET, with_reference=False)
    assert not v.passed and v.mode == "graded"
    assert "model error vs the robot's true linearisation" in v.reason or v.error


def test_load_secret_from_file_fd_and_environment(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(secret.SECRET_ENV, raising=False)
    assert secret.load_secret() is None
    monkeypatch.setenv(secret.SECRET_ENV, "x" * 20)
    loaded = secret.load_secret()
    assert loaded == secret.Secret(b"x" * 20)
    assert "x" * 20 not in repr(loaded)
    # Accepted with a loud warning, and gone from the grader's environment at once.
    assert f"WARNING: the secret came from ${secret.SECRET_ENV}" in capsys.readouterr().err
    assert secret.SECRET_ENV not in os.environ and secret.load_secret() is None
    path = tmp_path / "secret.txt"
    path.write_text("  a secret from a file, 32 chars \n")
    path.chmod(0o600)
    assert secret.load_secret(path).key == b"a secret from a file, 32 chars"
    assert capsys.readouterr().err == ""
    path.chmod(0o644)
    secret.load_secret(path)
    assert "is readable by other users (mode 644): chmod 600" in capsys.readouterr().err
    read, write = os.pipe()
    os.write(write, b"a secret through a descriptor\n")
    os.close(write)
    assert secret.load_secret(fd=read).key == b"a secret through a descriptor"
    with pytest.raises(OSError):
        os.close(read)  # read to its end and closed


@pytest.mark.parametrize(
    "raw, match",
    [
        (b"short", "holds 5 characters: use at least 16"),
        (b"", "is empty; make one with: python -c"),
        (b"  \n\n", "is empty"),
        (b"\xff\xfe\x00binary, not the secret file", "is not UTF-8 text"),
        (b"first line of a long file\nsecond line of it", "holds several lines"),
        (b"a secret with a \x07 bell in it", "holds control characters"),
        (b"x" * 5000, "holds 5000 bytes: a secret is one short line"),
    ],
)
def test_a_malformed_secret_is_a_clear_error(tmp_path, raw, match):
    path = tmp_path / "secret.txt"
    path.write_bytes(raw)
    with pytest.raises(secret.SecretError, match=f"the secret file {path} {match}"):
        secret.load_secret(path)
    read, write = os.pipe()
    os.write(write, raw)
    os.close(write)
    with pytest.raises(secret.SecretError, match="the secret on file descriptor"):
        secret.load_secret(fd=read)
    with pytest.raises(secret.SecretError, match="not both"):
        secret.load_secret(path, fd=0)


def test_command_line_names_a_malformed_secret_without_a_traceback(tmp_path):
    empty = tmp_path / "secret.txt"
    empty.write_text("")
    env = {k: v for k, v in os.environ.items() if k != secret.SECRET_ENV}
    env["PYTHONPATH"] = str(ROOT)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "amr_gym.classroom.grade",
            str(TEMPLATE),
            "--secret-file",
            str(empty),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert run.returncode == 2
    assert f"error: the secret file {empty} is empty" in run.stderr
    assert "Traceback" not in run.stderr and "VERDICT" not in run.stdout


def test_hidden_draws_are_deterministic_secret_dependent_and_not_public():
    tracks = secret.hidden_tracks(SECRET, "beat_lead", 50)
    assert tracks == secret.hidden_tracks(SECRET, "beat_lead", 50)
    other = secret.hidden_tracks(secret.Secret(b"another secret, also for tests"), "beat_lead", 50)
    assert not set(tracks) & set(other)
    public = set(protocol.TRAIN_TRACKS) | set(protocol.VALIDATION_TRACKS)
    assert not set(tracks) & (public | set(protocol.TEST_TRACKS))
    assert all(int(t.split("-")[1]) >= secret.HIDDEN_SEED_BASE for t in tracks)
    assert {t.rsplit("-", 1)[0] for t in tracks} == set(FAMILIES)  # 50 draws: every family
    robot, camera = secret.hidden_robot(SECRET, "beat_lead")
    assert (robot, camera) in {(m.robot, m.camera) for m in load_ensemble()}
    assert (robot, camera) != (type(robot)(), type(camera)())
    default = secret.perturbed_robot(np.random.default_rng(0), scale=0.0)
    assert default == (type(robot)(), type(camera)())


def test_the_hidden_robot_is_away_from_the_papers():
    for key in (b"secret number one for the tests", b"secret number two for the tests"):
        plant = reidentify.hidden_plant(secret.Secret(key))
        import control as ct

        from amr_gym import paper

        db, _ = reidentify.model_errors(
            ct.tf(list(paper.G_OL_NUM), list(paper.G_OL_DEN)), plant.transfer_function()
        )
        assert db >= reidentify.MIN_GAIN_DB - 0.1


def test_unknown_assignment_is_named(tmp_path):
    path = tmp_path / "nowhere" / "student.py"
    path.parent.mkdir()
    path.write_text("x = 1\n")
    with pytest.raises(ValueError, match="unknown assignment 'nowhere'"):
        grader.grade(path)


def test_command_line_grades_a_file_in_practice_mode(tmp_path):
    path = tmp_path / "anything.py"
    path.write_text("x = 1\n")
    env = {k: v for k, v in os.environ.items() if k != secret.SECRET_ENV}
    env["PYTHONPATH"] = str(ROOT)
    run = subprocess.run(
        [sys.executable, "-m", "amr_gym.classroom.grade", str(path), "--assignment", "beat_lead"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert run.returncode == 2, run.stdout + run.stderr
    assert "PRACTICE MODE" in run.stdout
    assert (
        "VERDICT: FAIL (beat_lead, practice): the file defines no make_controller()" in run.stdout
    )


@pytest.mark.slow
def test_batch_grading_writes_csv_reports_and_figures(tmp_path):
    subs = tmp_path / "submissions"
    (subs / "alice").mkdir(parents=True)
    (subs / "alice" / "student.py").write_text(TEMPLATE.read_text())
    (subs / "bob.py").write_text("def make_controller():\n    raise RuntimeError('bob')\n")
    out = tmp_path / "out"
    env = {**os.environ, secret.SECRET_ENV: SECRET.key.decode(), "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "assignments.grade", "--batch", str(subs)]
    cmd += ["--assignment", "beat_lead", "--out", str(out), "--tracks", "1", "--seeds", "1"]
    run = subprocess.run(
        cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False, timeout=600
    )
    assert run.returncode == 0, run.stdout + run.stderr
    rows = list(csv.DictReader((out / "grades.csv").open()))
    assert [r["student"] for r in rows] == ["alice", "bob"]
    assert [r["verdict"] for r in rows] == ["FAIL", "FAIL"]
    assert rows[0]["mode"] == "graded" and "not below the lead's" in rows[0]["reason"]
    assert rows[1]["error"] == "1" and "RuntimeError: bob" in rows[1]["reason"]
    alice = (out / "alice.md").read_text()
    assert "**Verdict: FAIL** (graded)" in alice and "![trajectories](alice.png)" in alice
    assert (out / "alice.png").read_bytes()[:4] == b"\x89PNG"
    assert "generated-" not in alice  # hidden tracks are labelled, never named
