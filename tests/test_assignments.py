"""The assignment templates run, and the autograder's verdicts are right."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from amr_gym.bench import protocol

ROOT = Path(__file__).resolve().parents[1]


def load_grader():
    from amr_gym.classroom import grade

    return grade


@pytest.fixture(scope="module")
def grader():
    return load_grader()


#: The verdicts below are about the identified plant (the paper's model); the grader runs
#: on any plant (its default is the env's).
TINY = protocol.tiny_protocol("identified")

LEAD_WITH_INTEGRATOR = '''
import numpy as np
from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator

class LeadI(LeadCompensator):
    """The paper's lead plus integral action (Ki = 0.002 V/(px s))."""
    def reset(self):
        super().reset()
        self.integral = 0.0
    def act(self, obs):
        self.integral += 0.002 * paper.TS * (self.reference - float(obs[0]))
        return np.array([super().act(obs)[0] + self.integral], dtype=np.float32)

def make_controller():
    return LeadI()
'''


def write(tmp_path, folder, text):
    path = tmp_path / folder / "student.py"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_beat_lead_template_ties_and_fails(grader):
    # The template is the paper's lead itself: equal RMS error, so not strictly better.
    v = grader.grade(ROOT / "assignments" / "beat_lead" / "student.py", protocol=TINY)
    assert not v.passed and not v.error and v.exit_code == 1
    assert "not below the lead's" in v.line()
    assert v.scores["student"]["rms_error_px"] == v.scores["lead"]["rms_error_px"]


def test_beat_lead_passes_a_better_controller(grader, tmp_path):
    v = grader.grade(write(tmp_path, "beat_lead", LEAD_WITH_INTEGRATOR), protocol=TINY)
    assert v.passed and v.exit_code == 0, v.line()
    assert v.scores["student"]["rms_error_px"] < v.scores["lead"]["rms_error_px"]


def test_beat_lead_fails_the_p_controller(grader, tmp_path):
    text = (
        "from amr_gym.baselines.classical import PController\ndef make_controller():\n"
        "    return PController()\n"
    )
    v = grader.grade(write(tmp_path, "beat_lead", text), protocol=TINY)
    assert not v.passed and "completes 50% of the episodes" in v.reason


@pytest.mark.parametrize(
    "text, match",
    [
        ("def make_controller():\n    raise RuntimeError('oops')\n", "RuntimeError: oops"),
        ("x = 1\n", "no make_controller"),
        (
            "import numpy as np\nclass C:\n    def reset(self): pass\n"
            "    def act(self, obs): return np.array([np.nan])\n"
            "def make_controller():\n    return C()\n",
            "non-finite action",
        ),
        ("def make_controller(:\n", "SyntaxError"),
    ],
)
def test_beat_lead_reports_broken_student_code(grader, tmp_path, text, match):
    v = grader.grade(write(tmp_path, "beat_lead", text), protocol=TINY)
    assert v.error and v.exit_code == 2 and match in v.reason


def test_reidentify_template_fails_with_noise(grader):
    # Least-squares ARX on closed-loop data with noise is biased: the template fails.
    v = grader.grade(ROOT / "assignments" / "reidentify_noise" / "student.py", plant="identified")
    assert not v.passed and not v.error
    assert "below the reference pipeline" in v.reason or "unstable" in v.reason


def test_reidentify_passes_the_armax_pipeline(grader, tmp_path):
    text = (
        "from amr_gym.workflow.identification import identify as pipeline\n"
        "def identify(data):\n    return pipeline(data).g_ol\n"
    )
    v = grader.grade(write(tmp_path, "reidentify_noise", text), plant="identified")
    assert v.passed, v.line()
    assert v.scores["max_mag_err_db"] < 1.0


def test_reidentify_fails_a_wrong_model(grader, tmp_path):
    # The paper's G_ol with the unstable pole moved (0.001 s^2 + 0.0004 s - 0.002): wrong.
    text = "def identify(data):\n    return [5.446], [0.001, 0.0004, -0.002]\n"
    v = grader.grade(write(tmp_path, "reidentify_noise", text), plant="identified")
    assert not v.passed and not v.error


def test_grade_command_line_prints_a_verdict(tmp_path):
    path = write(tmp_path, "anything", "x = 1\n")
    run = subprocess.run(
        [sys.executable, "-m", "amr_gym.classroom.grade", str(path), "--assignment", "beat_lead"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 2
    assert "VERDICT: ERROR (beat_lead): the file defines no make_controller()" in run.stdout


def test_unknown_assignment_is_named(grader, tmp_path):
    with pytest.raises(ValueError, match="unknown assignment 'nowhere'"):
        grader.grade(write(tmp_path, "nowhere", "x = 1\n"))
