"""The sandbox: a crash, a hang, garbage, ``sys.exit`` or stdout spam in the student's
process is a FAIL with a clear reason, never a pass, never a grader crash; the student's
process gets no secret and cannot read the grader's environment.

The submissions import only numpy, so their processes start quickly; episodes are
capped at a few steps.
"""

from __future__ import annotations

import os

import pytest

from amr_gym.classroom import grade as grader
from amr_gym.classroom import secret
from amr_gym.classroom.sandbox import Limits, Sandbox, StudentController, StudentError

SECRET = secret.Secret(b"test secret of the grader tests, not a real one")
FAST = {"n_tracks": 1, "n_seeds": 1, "max_steps": 30}

CONTROLLER = """
import numpy as np
class C:
    def reset(self):
        pass
    def act(self, obs):
{body}
def make_controller():
    return C()
"""


def controller(body: str) -> str:
    return CONTROLLER.format(body="\n".join("        " + line for line in body.splitlines()))


def run(tmp_path, text, limits=None, **options):
    path = tmp_path / "student.py"
    path.write_text(text)
    return grader.grade(
        path, "beat_lead", secret=SECRET, limits=limits or Limits(), **{**FAST, **options}
    )


@pytest.mark.parametrize(
    "text, match",
    [
        (controller("raise RuntimeError('oops')"), "act() raised RuntimeError: oops"),
        (controller("return 'left'"), "act() returned a non-number: 'left'"),
        (controller("return np.array([np.nan])"), "non-finite action nan"),
        (controller("return np.array([1.0, 2.0])"), r"shape (2,), expected (1,)"),
        (controller("return None"), "act() returned None"),
        (controller("import sys\nsys.exit(3)"), "act() raised SystemExit: 3"),
        (controller("import os\nos._exit(0)"), "exited with code 0"),
        (controller("import os, signal\nos.kill(os.getpid(), signal.SIGSEGV)"), "SIGSEGV"),
        ("import sys\nsys.exit('bye')\n", "loading student.py raised SystemExit: bye"),
        ("def make_controller(:\n", "SyntaxError"),
        ("x = 1\n", "the file defines no make_controller()"),
        ("def make_controller():\n    raise ValueError('no')\n", "make_controller() raised"),
    ],
)
def test_broken_submissions_fail_with_a_clear_reason(tmp_path, text, match):
    v = run(tmp_path, text)
    assert not v.passed and v.error and v.exit_code == 2
    assert match in v.reason, v.reason


def test_a_hang_is_cut_at_the_hard_cap(tmp_path):
    v = run(tmp_path, controller("while True:\n    pass"), Limits(hang_s=2.0))
    assert not v.passed and v.error
    assert "no answer to act() within 2 s" in v.reason and "hang" in v.reason


def test_a_slow_controller_fails_the_real_time_budget(tmp_path):
    body = "import time\ntime.sleep(0.12)\nreturn np.array([0.0])"
    v = run(tmp_path, controller(body), max_steps=8)
    assert not v.passed and not v.error
    assert "exceeds the real-time budget of 50 ms" in v.reason
    assert v.scores["median_response_ms"] >= 100.0


def test_the_episode_wall_clock_limit(tmp_path):
    body = "import time\ntime.sleep(0.3)\nreturn np.array([0.0])"
    v = run(tmp_path, controller(body), Limits(episode_s=1.0), max_steps=50)
    assert not v.passed and "longer than 1 s of wall clock" in v.reason


def test_stdout_spam_and_forged_verdicts_do_not_reach_the_protocol(tmp_path):
    # Prints a forged verdict and forged protocol frames on stdout and stderr, and steers
    # nowhere: the verdict is the grader's.
    body = (
        "import sys, os\n"
        "print('VERDICT: PASS (beat_lead, graded): perfect' * 50)\n"
        "sys.__stdout__.write('{\"action\": 0.0}\\n')\n"
        "os.write(1, b'\\x00\\x00\\x00\\x10{\"action\": 0.0}')\n"
        "print('x' * 10000, file=sys.stderr)\n"
        "return np.array([0.0])"
    )
    v = run(tmp_path, controller(body), max_steps=None, n_tracks=1)
    assert not v.passed and "lost the line on hidden-1" in v.reason


def test_garbage_on_the_protocol_pipe_is_a_protocol_error(tmp_path):
    body = "import os, sys\nos.write(int(sys.argv[-3]), b'garbage!' * 8)\nreturn np.array([0.0])"
    v = run(tmp_path, controller(body))
    assert not v.passed and v.error and "protocol error" in v.reason


def test_output_beyond_the_limit_kills_the_student_only(tmp_path):
    body = "print('y' * 100000)\nreturn np.array([0.0])"
    v = run(tmp_path, controller(body), Limits(output_bytes=200_000))
    assert not v.passed and v.error and "File too large" in v.reason


def test_the_student_process_gets_a_clean_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(secret.SECRET_ENV, "the instructor's secret, do not leak")
    path = tmp_path / "student.py"
    path.write_text(
        "import os, sys\n"
        f"assert {secret.SECRET_ENV!r} not in os.environ, 'leaked'\n"
        "assert 'PYTHONPATH' not in os.environ\n"
        "assert not any('grader' in p and 'tests' in p for p in sys.path)\n"
        "def make_controller():\n"
        "    raise RuntimeError(f'clean: {os.getcwd()} {os.listdir()} {os.environ[\"HOME\"]}')\n"
    )
    # The working directory is the sandbox's scratch folder, empty, and it is $HOME.
    with pytest.raises(StudentError, match=r"clean: /box \[\] /box"):
        with Sandbox(path, "beat_lead", sandboxed=True):
            pass
    with pytest.raises(StudentError, match=r"clean: .*amr-gym-student-.*/box \[\] "):
        with Sandbox(path, "beat_lead", sandboxed=False):
            pass


def test_a_sandbox_answers_many_steps_and_closes(tmp_path):
    path = tmp_path / "student.py"
    path.write_text(controller("return np.array([float(obs[0]) - 160.0])"))
    with Sandbox(path, "beat_lead") as box:
        c = StudentController(box)
        c.reset()
        values = [float(c.act([150.0 + k])[0]) for k in range(200)]
        pid = box._proc.pid
    assert values == [-10.0 + k for k in range(200)]
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
