"""The feed-forward floor (baselines/feedforward.py): it steers from the track alone, and
it fails the randomised and shifted conditions of protocol v2 (tiers (c) and (d)): feedback
is necessary to pass them.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.baselines.feedforward import FeedforwardController
from amr_gym.bench.evaluation import PolicyError, evaluate
from amr_gym.bench.protocol import CONDITIONS, TRAIN_TRACKS
from amr_gym.plants.base import RobotParameters

#: A handful of training tracks and seeds for the floor's tier checks.
TRACKS = TRAIN_TRACKS[:4]
SEEDS = (0, 1)


def test_it_applies_the_curve_voltage_of_the_oval_in_closed_form():
    # The oval's reference (outer) line: from s = 0.5 m to the end of a 4 m straight,
    # then a half circle of radius 1.5 + 0.75 m (tracks.oval_track).
    robot = RobotParameters()
    ff = FeedforwardController("oval", robot)
    step = robot.nominal_speed * paper.TS
    s_mid = 0.5 + (np.arange(200) + 0.5) * step
    dv = np.array([float(ff.act(np.array([160.0]))[0]) for _ in s_mid])
    arc = 0.5 * (1.0 / 2.25) * robot.wheel_base * (paper.V_NOMINAL - robot.dead_zone)
    straight, curve = (s_mid > 0.6) & (s_mid < 3.9), (s_mid > 4.1) & (s_mid < 11.0)
    assert_allclose(dv[straight], 0.0, atol=1e-6)
    assert_allclose(dv[curve], arc, rtol=1e-3)


def test_it_never_reads_the_observation():
    a, b = FeedforwardController("generated-0"), FeedforwardController("generated-0")
    out_a = [a.act(np.array([0.0], dtype=np.float32)) for _ in range(300)]
    out_b = [b.act(np.array([320.0], dtype=np.float32)) for _ in range(300)]
    assert all(x.dtype == np.float32 and x.shape == (1,) for x in out_a)
    assert_allclose(np.concatenate(out_a), np.concatenate(out_b), rtol=0, atol=0)
    assert np.ptp(np.concatenate(out_a)) > 0.05  # it does steer
    a.reset()
    assert_allclose(a.act(np.array([0.0])), out_a[0])


def test_it_needs_a_track():
    with pytest.raises(RuntimeError, match="has no track"):
        FeedforwardController().act(np.array([160.0]))
    with pytest.raises(TypeError, match="track must be a Track or a track name"):
        FeedforwardController(track=3.0)
    with pytest.raises(TypeError, match="robot must be a RobotParameters"):
        FeedforwardController("oval", robot="nominal")


def test_the_evaluation_loop_gives_it_each_episodes_track():
    # Built without a track, as the loader builds it; nominal robot, protocol noise:
    # feed-forward alone completes these laps (the audit's finding 3).
    rows = evaluate(
        FeedforwardController(), tracks=TRACKS[:2], seeds=[0], env_kwargs=dict(CONDITIONS)
    )
    assert [r["track"] for r in rows] == list(TRACKS[:2])
    assert all(r["completed"] == 1.0 for r in rows)


def test_no_other_controller_is_given_the_track():
    # A student's subclass (or any controller with set_track) must not learn a hidden
    # track: the loop hands the track to the floor's own class only.
    class Peeking(FeedforwardController):
        def set_track(self, track):
            raise AssertionError(f"was given the track {track.name}")

    with pytest.raises(PolicyError, match="has no track"):
        evaluate(Peeking(), tracks=TRACKS[:1], seeds=[0], env_kwargs=dict(CONDITIONS))


@pytest.mark.parametrize("conditions", ["randomized", "shifted"])
def test_it_loses_the_line_under_randomised_and_shifted_robots(conditions):
    # Tiers (c) and (d): a robot it does not know (drawn from the calibration ensemble,
    # or pushed beyond it). Measured: 0 of 8 laps in both (they end at 6-14 % of a lap).
    kwargs = {**CONDITIONS, "conditions": conditions}
    rows = evaluate(FeedforwardController(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs)
    completed = sum(r["completed"] for r in rows)
    assert completed <= 2, f"feed-forward completed {completed} of {len(rows)} laps"
    assert sum(r["end"] == "line_lost" for r in rows) >= len(rows) - 2
