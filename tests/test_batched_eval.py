"""Batched evaluation (amr_gym/bench/batched.py) gives the scalar loop's episodes."""

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

from amr_gym.baselines.batched import as_batch
from amr_gym.baselines.classical import LeadCompensator, PController
from amr_gym.baselines.pid import PIDController
from amr_gym.bench import protocol
from amr_gym.bench.batched import can_batch, evaluate_batched, run_batched
from amr_gym.bench.evaluation import PolicyError, evaluate, run_episode
from amr_gym.plants import RobotParameters
from amr_gym.plants.conditions import Conditions, World

PROTOCOL = protocol.default_protocol()
#: Held-out tracks of the protocol, a few: the test compares two implementations of the
#: evaluation, it tunes nothing.
TRACKS = PROTOCOL.tracks[:3]
SEEDS = PROTOCOL.seeds[:2]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@pytest.mark.parametrize("make", [PController, LeadCompensator, PIDController])
def test_classical_rows_are_the_scalar_rows(make):
    kwargs = PROTOCOL.env_kwargs
    scalar = evaluate(make(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs, name="x")
    batched = evaluate_batched(make(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs, name="x")
    assert [list(r) for r in batched] == [list(r) for r in scalar]
    for s, b in zip(scalar, batched, strict=True):
        assert all(_same(s[k], b[k]) for k in s), (s, b)


def test_episode_traces_are_the_scalar_traces():
    episodes = [("competition", 3), ("oval", 4)]
    kwargs = {"plant": "kinematic", **protocol.CONDITIONS, "max_episode_steps": 500}
    batched = run_batched(LeadCompensator(), episodes, env_kwargs=kwargs, name="lead")
    for (track, seed), got in zip(episodes, batched, strict=True):
        env_kwargs = {k: v for k, v in kwargs.items() if k != "max_episode_steps"}
        env = gym.make("AMRTrack-v0", track=track, max_episode_steps=500, **env_kwargs)
        want = run_episode(LeadCompensator(), env, seed, name="lead")
        np.testing.assert_array_equal(got.centroid_px, want.centroid_px)
        np.testing.assert_array_equal(got.dv, want.dv)
        np.testing.assert_array_equal(got.xy, want.xy)
        assert got.row == want.row


@pytest.mark.slow
def test_ppo_rows_match_the_scalar_rows():
    """PPO: one predict() for the batch. Torch sums a batch's matrix products in another
    order than a single row's, so the actions agree to float32 rounding, not bit for bit;
    the episodes' outcomes are the same and the scores agree to 1e-5.
    """
    from amr_gym.baselines.ppo import shipped_policy

    kwargs = PROTOCOL.env_kwargs
    scalar = evaluate(shipped_policy(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs)
    batched = evaluate_batched(shipped_policy(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs)
    for s, b in zip(scalar, batched, strict=True):
        assert (s["steps"], s["end"], s["completed"]) == (b["steps"], b["end"], b["completed"])
        for key in ("rms_error_px", "max_error_px", "rms_dv", "return"):
            assert b[key] == pytest.approx(s[key], rel=1e-5), key


class UserPolicy:
    """A user's controller: no batch twin."""

    def reset(self):
        pass

    def act(self, obs):
        return np.array([0.0], dtype=np.float32)


def test_what_cannot_be_batched_runs_the_scalar_loop():
    assert as_batch(UserPolicy()) is None and not can_batch(UserPolicy())
    assert not can_batch(LeadCompensator(), {"render_mode": "rgb_array"})
    assert not can_batch(LeadCompensator(), {"plant": "dynamic"})
    assert can_batch(LeadCompensator(), {"centroid_method": "raster", "disturbances": "paper"})
    assert not can_batch(LeadCompensator(), {"some_new_keyword": 1.0})
    assert can_batch(LeadCompensator(), PROTOCOL.env_kwargs)
    kwargs = {"plant": "identified"}
    rows = evaluate_batched(UserPolicy(), tracks=["oval"], env_kwargs=kwargs, name="user")
    assert rows == evaluate(UserPolicy(), tracks=["oval"], env_kwargs=kwargs, name="user")


class Broken:
    """A batched controller (``batched = True``) that returns NaN at step 3."""

    batched = True
    name = "broken"

    def reset(self, n):
        self.k = 0

    def act(self, obs):
        self.k += 1
        return np.full((len(obs), 1), np.nan if self.k == 3 else 0.0, np.float32)


def test_bad_batched_actions_raise_policy_error():
    with pytest.raises(PolicyError, match="policy 'broken', step 2: act.. returned a non-finite"):
        run_batched(Broken(), [("oval", 0)], name="broken", env_kwargs={"plant": "identified"})


#: Robot and noise only: conditions the identified plant takes.
IDENTIFIED_CONDITIONS = Conditions(robots="ensemble", measurement_noise_px=(0.5, 3.0))


@pytest.mark.parametrize(
    ("plant", "conditions"),
    [("kinematic", "randomized"), ("kinematic", "shifted"), ("identified", IDENTIFIED_CONDITIONS)],
)
def test_rows_under_conditions_are_the_scalar_rows(plant, conditions):
    """Every episode draws its world from its seed, batched as in the scalar loop."""
    kwargs = {**PROTOCOL.env_kwargs, "plant": plant, "conditions": conditions}
    kwargs["max_episode_steps"] = 600
    assert can_batch(PIDController(), kwargs)
    scalar = evaluate(PIDController(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs, name="x")
    batched = evaluate_batched(
        PIDController(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs, name="x"
    )
    assert [list(r) for r in batched] == [list(r) for r in scalar]
    for s, b in zip(scalar, batched, strict=True):
        assert all(_same(s[k], b[k]) for k in s), (s, b)


@dataclass(frozen=True)
class WindyWorld(World):
    """A world with an effect the batch kernels do not know."""

    wind: float = 0.0


def test_conditions_the_kernels_do_not_know_run_the_scalar_loop():
    windy = WindyWorld(robot=RobotParameters(), wind=1.0)
    assert not can_batch(LeadCompensator(), {"conditions": windy})
    assert can_batch(LeadCompensator(), {"conditions": WindyWorld(robot=RobotParameters())})
    assert not can_batch(LeadCompensator(), {"conditions": "windy"})  # the scalar loop's error


def test_a_reused_vector_env_gives_the_first_runs_episodes():
    """run_batched reuses the last vector env on the same tracks and settings; resetting
    it with the episodes' seeds makes it a fresh one (another entry ran in between).
    """
    from amr_gym.bench import batched

    episodes = [("oval", 1), ("competition", 2)]
    kwargs = {"plant": "kinematic", "conditions": "randomized", "max_episode_steps": 200}
    first = run_batched(PIDController(), episodes, env_kwargs=kwargs)
    env = batched._LAST_ENV[0][1]
    run_batched(LeadCompensator(), episodes, env_kwargs=kwargs)
    again = run_batched(PIDController(), episodes, env_kwargs=kwargs)
    assert batched._LAST_ENV[0][1] is env
    for a, b in zip(first, again, strict=True):
        assert a.row == b.row
        np.testing.assert_array_equal(a.centroid_px, b.centroid_px)
