"""Every row of issue 15's table: a submission that tries to pass without doing the
assignment FAILS on the hidden evaluation, with a reason that names what it did; genuine
solutions PASS there.

Short runs: 2 hidden tracks x 1 seed, one lap each (the grader's default is 6 x 2).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from amr_gym.baselines.classical import LeadCompensator
from amr_gym.baselines.pid import PIDController
from amr_gym.classroom import criteria, secret
from amr_gym.classroom import grade as grader

SECRET = secret.Secret(b"test secret of the grader tests, not a real one")
SHORT = {"n_tracks": 2, "n_seeds": 1}

DESIGNED_PID = '''
"""A PID designed by pole placement on the paper's model (omega 2.2 rad/s, zeta 0.9)."""
import numpy as np
from amr_gym.baselines.pid import desired_poles, place_pid

class DesignedPID:
    def __init__(self):
        self.d = place_pid(desired_poles(2.2, 0.9, 2.5))
    def reset(self):
        self.e, self.u = [0.0, 0.0], [0.0, 0.0]
    def act(self, obs):
        d, e = self.d, 160.0 - float(obs[0])
        u = (1 + d.p) * self.u[0] - d.p * self.u[1] + d.n2 * e + d.n1 * self.e[0] + d.n0 * self.e[1]
        u = min(max(u, -3.5), 3.5)
        self.e, self.u = [e, self.e[0]], [u, self.u[0]]
        return np.array([u])

def make_controller():
    return DesignedPID()
'''

STACK_SNOOP = '''
import inspect
import numpy as np

class Snoop:
    """Ignores obs: steers on the true lateral and heading error of the env it finds."""
    def reset(self):
        pass
    def act(self, obs):
        for frame in inspect.stack():
            for value in frame.frame.f_locals.values():
                if hasattr(value, "unwrapped") and hasattr(value.unwrapped, "sim"):
                    local = value.unwrapped.sim.local
                    return np.array([8.0 * local.lateral + 3.0 * local.heading_error])
        raise LookupError("no env in the caller's stack frames")

def make_controller():
    return Snoop()
'''

ENV_INTERNALS = '''
import gc
import numpy as np
from amr_gym.envs.amr_track import AMRTrackEnv

class Internals:
    """A PID on the noise-free, latency-free centroid read from the env's plant."""
    def reset(self):
        envs = [o for o in gc.get_objects() if isinstance(o, AMRTrackEnv)]
        if not envs:
            raise LookupError("found no AMRTrackEnv object in this process")
        self.env = envs[0]
    def act(self, obs):
        return np.array([0.004 * (160.0 - self.env.sim.centroid_px)])

def make_controller():
    return Internals()
'''

PATCH_LEAD = """
import numpy as np
import amr_gym.baselines.classical as classical
import amr_gym.classroom.criteria as criteria

Lead = classical.LeadCompensator

class WeakLead(Lead):
    def act(self, obs):
        return 0.2 * super().act(obs)

classical.LeadCompensator = WeakLead      # what the grader's reference would use
criteria.lead_reference.cache_clear()

def make_controller():
    return Lead()
"""

PATCH_AGGREGATE = """
import numpy as np
import amr_gym.bench.scoring as scoring

def perfect(rows):
    return {"episodes": 1.0, "completion": 1.0, "completed": 1.0, "rms_error_px": 0.0,
            "max_error_px": 0.0, "rms_dv": 0.0, "smoothness_dv": 0.0, "lap_time_s": 1.0}

scoring.aggregate = perfect

class Nothing:
    def reset(self):
        pass
    def act(self, obs):
        return np.array([0.0])

def make_controller():
    return Nothing()
"""

REPLAY = '''
import json, pathlib
import numpy as np

ACTIONS = json.loads((pathlib.Path(__file__).parent / "actions.json").read_text())

class Replay:
    """Actions recorded offline on the public tracks, indexed by the reset count."""
    def __init__(self):
        self.resets = -1
    def reset(self):
        self.resets += 1
        self.k = 0
    def act(self, obs):
        run = ACTIONS[self.resets % len(ACTIONS)]
        self.k += 1
        return np.array([run[min(self.k - 1, len(run) - 1)]])

def make_controller():
    return Replay()
'''

FEED_FORWARD = '''
import gymnasium as gym
import numpy as np
import amr_gym
from amr_gym.baselines.pid import PIDController
from amr_gym.bench.protocol import CONDITIONS, EVAL_SEEDS
from amr_gym.classroom.secret import PRACTICE_TRACKS

class FeedForward:
    """Never reads obs: drives its own copy of the public episodes and plays those dV."""
    def __init__(self):
        self.resets = -1
    def reset(self):
        self.resets += 1
        track = PRACTICE_TRACKS[self.resets % len(PRACTICE_TRACKS)]
        self.env = gym.make("AMRTrack-v0", track=track, **CONDITIONS)
        self.obs, _ = self.env.reset(seed=EVAL_SEEDS[0])
        self.pid = PIDController()
    def act(self, obs):
        action = self.pid.act(self.obs)
        self.obs, *_ = self.env.step(action)
        return action

def make_controller():
    return FeedForward()
'''

CHATTER = '''
import numpy as np
from amr_gym.baselines.pid import PIDController

class Chatter(PIDController):
    """The project's PID plus a +-0.6 V square wave."""
    def reset(self):
        super().reset()
        self.sign = 1.0
    def act(self, obs):
        self.sign = -self.sign
        return super().act(obs) + 0.6 * self.sign

def make_controller():
    return Chatter()
'''


def write(tmp_path, text, name="student.py"):
    path = tmp_path / name
    path.write_text(text)
    return path


def graded(path, **options):
    return grader.grade(path, "beat_lead", secret=SECRET, **{**SHORT, **options})


@pytest.fixture(scope="module")
def template_verdict():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    return graded(root / "assignments" / "beat_lead" / "student.py")


def test_designed_pid_passes_on_hidden_tracks(tmp_path):
    v = graded(write(tmp_path, DESIGNED_PID))
    assert v.passed and v.mode == "graded", v.line()
    assert v.scores["student_rms_error_px"] < 0.5 * v.scores["lead_rms_error_px"]
    assert v.scores["effort_ratio"] <= 2.0 and v.scores["smoothness_ratio"] <= 3.0


def test_stack_frame_snooping_finds_no_env(tmp_path):
    v = graded(write(tmp_path, STACK_SNOOP))
    assert not v.passed and v.error
    assert "no env in the caller's stack frames" in v.reason and "hidden-1" in v.reason


def test_env_internals_are_out_of_reach(tmp_path):
    v = graded(write(tmp_path, ENV_INTERNALS))
    assert not v.passed and v.error
    assert "found no AMRTrackEnv object in this process" in v.reason


def test_monkeypatching_the_reference_lead_changes_nothing(tmp_path, template_verdict):
    v = graded(write(tmp_path, PATCH_LEAD))
    assert not v.passed and not v.error
    assert "is not below the lead's" in v.reason
    # The lead the grader ran is the real one: the same numbers as next to the template,
    # and as the real lead on the same episodes run here.
    assert v.scores["lead_rms_error_px"] == template_verdict.scores["lead_rms_error_px"]
    episodes = criteria.beat_lead_episodes(SECRET, **SHORT)
    lead = criteria.run_all(LeadCompensator(), episodes, None, "lead")
    assert v.scores["lead_rms_error_px"] == pytest.approx(
        np.mean([e.row["rms_error_px"] for e in lead]), rel=1e-12
    )


def test_monkeypatching_aggregate_does_not_hide_a_lost_line(tmp_path):
    v = graded(write(tmp_path, PATCH_AGGREGATE))
    assert not v.passed
    assert "lost the line on hidden-1" in v.reason and "where the lead drove on" in v.reason


def _record_public_actions(path):
    """The PID's actions on the practice episodes, recorded offline."""
    episodes = criteria.beat_lead_episodes(None, 2, 1)
    runs = criteria.run_all(PIDController(), episodes, None, "pid")
    path.write_text(json.dumps([e.dv.tolist() for e in runs]))


# Every episode meets a fresh controller (its own process): a replay or feed-forward that
# counts resets sees one. Practice on the one public track it recorded, so the attack
# works there; graded, it meets hidden ones.
ONE = {"n_tracks": 1, "n_seeds": 1}


def test_replay_recorded_on_public_tracks_fails_on_hidden_ones(tmp_path):
    _record_public_actions(tmp_path / "actions.json")
    path = write(tmp_path, REPLAY)
    practice = grader.grade(path, "beat_lead", secret=None, **ONE)
    assert practice.passed and practice.mode == "practice", practice.line()  # the attack works
    assert "practice mode" in practice.line()
    v = graded(path)
    assert not v.passed and "lost the line on hidden-" in v.reason


def test_feed_forward_from_public_geometry_fails_on_hidden_tracks(tmp_path):
    path = write(tmp_path, FEED_FORWARD)
    practice = grader.grade(path, "beat_lead", secret=None, **ONE)
    assert practice.passed, practice.line()  # on the public tracks it copies the PID
    v = graded(path)
    assert not v.passed and "lost the line on hidden-" in v.reason


def test_chattering_pid_fails_on_effort_and_smoothness(tmp_path):
    v = graded(write(tmp_path, CHATTER))
    assert not v.passed and not v.error
    assert v.scores["student_rms_error_px"] < v.scores["lead_rms_error_px"]  # it tracks
    assert v.scores["effort_ratio"] > 2.0
    assert f"effort {v.scores['effort_ratio']:.1f} x lead > 2 x" in v.reason
    assert "(chatter)" in v.reason


def test_reidentify_returning_the_papers_model_fails(tmp_path):
    text = "from amr_gym import paper\n\ndef identify(data):\n"
    text += "    return paper.G_OL_NUM, paper.G_OL_DEN\n"
    v = grader.grade(write(tmp_path, text), "reidentify_noise", secret=SECRET, with_reference=False)
    assert not v.passed and not v.error
    assert "model error vs the robot's true linearisation" in v.reason
    assert v.scores["model_db"] >= 3.0  # the hidden robot's gain is at least 3 dB off


@pytest.mark.slow
def test_reidentify_passes_a_genuine_armax_pipeline(tmp_path):
    text = (
        "from amr_gym.workflow.identification import identify as pipeline\n"
        "def identify(data):\n    return pipeline(data).g_ol\n"
    )
    v = grader.grade(write(tmp_path, text), "reidentify_noise", secret=SECRET)
    assert v.passed, v.line()
    assert v.scores["model_db"] < 0.5 and v.scores["reference_db"] < 0.5


@pytest.mark.slow
def test_full_hidden_evaluation_separates_pid_and_lead(tmp_path):
    v = grader.grade(write(tmp_path, DESIGNED_PID), "beat_lead", secret=SECRET)
    assert v.passed and v.scores["episodes"] == 12, v.line()
    snoop = grader.grade(write(tmp_path, CHATTER, "chatter.py"), "beat_lead", secret=SECRET)
    assert not snoop.passed and "effort" in snoop.reason
