"""The batch twins of LQG, feedforward and the SB3 policies (amr_gym/baselines/batched.py)
give the scalar loop's episodes, and the leaderboards say which path
each entry and block took."""

import csv
import logging
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from amr_gym.baselines.batched import BatchFeedforward, as_batch
from amr_gym.baselines.feedforward import FeedforwardController
from amr_gym.baselines.lqg import LQGController
from amr_gym.baselines.ppo import torch_threads
from amr_gym.bench import protocol
from amr_gym.bench import protocol_v2 as pv
from amr_gym.bench.batched import can_batch, evaluate_batched, run_batched, scalar_reason
from amr_gym.bench.evaluation import evaluate, run_episode

PROTOCOL = protocol.default_protocol()
#: A few held-out tracks: the tests compare two implementations, they tune nothing.
TRACKS = PROTOCOL.tracks[:3]
SEEDS = PROTOCOL.seeds[:2]
RESULTS = Path(__file__).resolve().parents[1] / "results"


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _assert_same_rows(scalar, batched):
    assert [list(r) for r in batched] == [list(r) for r in scalar]
    for s, b in zip(scalar, batched, strict=True):
        assert all(_same(s[k], b[k]) for k in s), (s, b)


@pytest.mark.parametrize("conditions", [None, "randomized", "shifted"])
@pytest.mark.parametrize("make", [LQGController, FeedforwardController])
def test_lqg_and_feedforward_rows_are_the_scalar_rows(make, conditions):
    kwargs = dict(PROTOCOL.env_kwargs)
    if conditions is not None:
        kwargs.update(conditions=conditions, max_episode_steps=400)
    assert can_batch(make(), kwargs)
    scalar = evaluate(make(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs, name="x")
    batched = evaluate_batched(make(), tracks=TRACKS, seeds=SEEDS, env_kwargs=kwargs, name="x")
    _assert_same_rows(scalar, batched)


def test_lqg_traces_are_the_scalar_traces_bit_for_bit():
    """Every step's centroid, dV and position, not only the scores."""
    episodes = [("competition", 3), ("oval", 4), ("competition", 5)]
    kwargs = {"plant": "kinematic", **protocol.CONDITIONS, "max_episode_steps": 300}
    batched = run_batched(LQGController(), episodes, env_kwargs=kwargs, name="LQG")
    for (track, seed), got in zip(episodes, batched, strict=True):
        env_kwargs = {k: v for k, v in kwargs.items() if k != "max_episode_steps"}
        env = gym.make("AMRTrack-v0", track=track, max_episode_steps=300, **env_kwargs)
        want = run_episode(LQGController(), env, seed, name="LQG")
        np.testing.assert_array_equal(got.centroid_px, want.centroid_px)
        np.testing.assert_array_equal(got.dv, want.dv)
        np.testing.assert_array_equal(got.xy, want.xy)
        assert got.row == want.row


def test_feedforward_twin_needs_its_tracks():
    batch = as_batch(FeedforwardController())
    assert isinstance(batch, BatchFeedforward)
    batch.reset(2)
    with pytest.raises(RuntimeError, match="no tracks: call set_tracks"):
        batch.act(np.zeros((2, 1), np.float32))
    with pytest.raises(TypeError, match="tracks must be Track objects, got str"):
        batch.set_tracks(["oval"])


def test_a_feedforward_subclass_is_not_given_the_tracks():
    """As in the scalar loop: only the class itself learns the episodes' tracks."""

    class Curious(FeedforwardController):
        pass

    assert as_batch(Curious()) is None and not can_batch(Curious())


def _recorded(policy, episodes, obs_mode, steps):
    """Observations and actions of ``policy`` in the scalar env, episode by episode."""
    out = []
    for track, seed in episodes:
        env = gym.make(
            "AMRTrack-v0",
            track=track,
            obs_mode=obs_mode,
            max_episode_steps=steps,
            **PROTOCOL.env_kwargs,
        )
        policy.reset()
        obs, _ = env.reset(seed=seed)
        observations, actions = [], []
        while True:
            action = policy.act(obs)
            observations.append(obs)
            actions.append(float(action[0]))
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        out.append((observations, actions))
    return out


def _batched_actions(batch, recorded):
    """The batch twin's actions on the recorded observations, stepped together (an
    episode that ended repeats its last observation; those actions are not compared).
    """
    n, steps = len(recorded), max(len(obs) for obs, _ in recorded)
    batch.reset(n)
    got = [[] for _ in range(n)]
    for k in range(steps):
        obs = np.stack([o[min(k, len(o) - 1)] for o, _ in recorded])
        actions = batch.act(obs)
        assert actions.shape == (n, 1) and actions.dtype == np.float32
        for i, (o, _) in enumerate(recorded):
            if k < len(o):
                got[i].append(float(actions[i, 0]))
    return got


#: Float32 rounding of a network that sums a batch in another order than one row.
NETWORK_ATOL_V = 1e-6


def test_recurrent_twin_carries_each_episodes_lstm_state():
    """Three episodes of different lengths stepped together give each one's scalar
    actions; a second reset(n) starts them afresh (episode_start)."""
    from amr_gym.baselines.learned import shipped_rppo

    episodes = [(TRACKS[0], 0), (TRACKS[1], 1), (TRACKS[2], 0)]
    with torch_threads(1):
        recorded = _recorded(shipped_rppo(), episodes, "centroid", 60)
        batch = as_batch(shipped_rppo())
        for _ in range(2):
            got = _batched_actions(batch, recorded)
            for (_, want), mine in zip(recorded, got, strict=True):
                np.testing.assert_allclose(mine, want, rtol=0, atol=NETWORK_ATOL_V)
    # The actions differ between episodes: the state is not shared.
    assert got[0][:10] != got[1][:10]


def test_cnn_twin_is_the_scalar_policy_on_stacked_images():
    """The twin on the scalar env's images, stacked (batched on the vector env's images:
    tests/test_batched_images.py)."""
    from amr_gym.baselines.learned import shipped_cnn

    episodes = [(TRACKS[0], 0), (TRACKS[1], 1)]
    with torch_threads(1):
        recorded = _recorded(shipped_cnn(), episodes, "image", 25)
        got = _batched_actions(as_batch(shipped_cnn()), recorded)
    for (_, want), mine in zip(recorded, got, strict=True):
        np.testing.assert_allclose(mine, want, rtol=0, atol=NETWORK_ATOL_V)
    assert scalar_reason(shipped_cnn(), {"obs_mode": "image"}) is None
    with pytest.raises(ValueError, match=r"expected uint8 camera images of shape \(1, 60, 80"):
        batch = as_batch(shipped_cnn())
        batch.reset(1)
        batch.act(np.zeros((1, 1), np.float32))


def test_raw_sb3_twin_is_the_scalar_policy():
    from stable_baselines3 import PPO

    from amr_gym.baselines.loader import RawSB3Policy

    env = gym.make("AMRTrack-v0", track="oval")
    model = PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=64, batch_size=64)
    scalar = RawSB3Policy(model, "raw")
    obs = np.linspace(0.0, 320.0, 17, dtype=np.float32)[:, None]
    with torch_threads(1):
        want = [float(scalar.act(o)[0]) for o in obs]
        got = as_batch(scalar).act(obs)
    np.testing.assert_allclose(got[:, 0], want, rtol=0, atol=NETWORK_ATOL_V)


@pytest.mark.slow
def test_rppo_rows_match_the_scalar_rows():
    """As PPO's (tests/test_batched_eval.py): same steps, ends and laps, scores to 1e-5."""
    from amr_gym.baselines.learned import shipped_rppo

    kwargs = PROTOCOL.env_kwargs
    with torch_threads(1):
        scalar = evaluate(shipped_rppo(), tracks=TRACKS, seeds=SEEDS[:1], env_kwargs=kwargs)
        batched = evaluate_batched(
            shipped_rppo(), tracks=TRACKS, seeds=SEEDS[:1], env_kwargs=kwargs
        )
    for s, b in zip(scalar, batched, strict=True):
        assert (s["steps"], s["end"], s["completed"]) == (b["steps"], b["end"], b["completed"])
        for key in ("rms_error_px", "max_error_px", "rms_dv", "return"):
            assert b[key] == pytest.approx(s[key], rel=1e-5), key


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        # Images, the raster centroid and disturbances are batched now.
        ({"obs_mode": "image"}, None),
        ({"centroid_method": "raster", "disturbances": "paper"}, None),
        ({"plant": "dynamic"}, "plant 'dynamic' is not batched"),
        ({"render_mode": "rgb_array"}, "rendering is not batched"),
        ({"wind": 1.0}, "env keyword wind is not batched"),
        ({"conditions": "windy"}, "conditions the vector env does not apply"),
        (PROTOCOL.env_kwargs, None),
    ],
)
def test_scalar_reason_names_what_the_vector_env_lacks(kwargs, reason):
    assert scalar_reason(LQGController(), kwargs) == reason


def test_a_user_policy_has_no_twin():
    class Mine:
        def reset(self):
            pass

        def act(self, obs):
            return np.zeros(1, np.float32)

    assert scalar_reason(Mine(), PROTOCOL.env_kwargs) == "no batch twin for Mine"


def _v2_block(tier, index=0):
    return pv.tier_blocks(tier, scale=0.05)[index]


@pytest.mark.parametrize("spec", ["LQG", "feedforward"])
def test_v2_blocks_batched_are_the_scalar_loops(spec):
    """A tier (a) block and a shifted-robot block of tier (d) (the robot a dict)."""
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.leaderboard import run_entry

    entry = load_entry(spec)
    shift = next(b for b in pv.tier_blocks("d", scale=0.05) if b.labels.get("shift") == "speed")
    for block in (_v2_block("a"), shift):
        batched = run_entry(entry, block.protocol(), batched=True)
        scalar = run_entry(entry, block.protocol(), batched=False)
        _assert_same_rows(scalar, batched)


def test_run_entry_logs_its_path_and_why(caplog):
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.leaderboard import run_entry

    entry = load_entry("LQG")
    dynamic = pv.block("c", ("oval",), (0,), {"plant": "dynamic", "max_episode_steps": 5})
    fast = pv.block("a", ("oval",), (0, 1), {"max_episode_steps": 5})
    with caplog.at_level(logging.INFO, logger="amr_gym.bench"):
        run_entry(entry, dynamic.protocol(), label="tier c")
        run_entry(entry, fast.protocol())
        run_entry(entry, fast.protocol(), batched=False)
    assert caplog.messages == [
        "LQG on tier c: scalar loop (plant 'dynamic' is not batched)",
        "LQG on protocol v2-a: vector env (2 episodes batched)",
        "LQG on protocol v2-a: scalar loop (batched=False)",
    ]


def test_v2_logs_one_line_per_entry_and_block(caplog):
    from amr_gym.bench import leaderboard_v2 as lb

    with caplog.at_level(logging.INFO, logger="amr_gym.bench"):
        result = lb.run(["P", "LQG"], ("a",), None, scale=0.01, progress=False)
    assert not result.failures
    n = len(pv.tier_blocks("a", scale=0.01)[0].episodes)
    assert caplog.messages == [
        f"P on tier a: vector env ({n} episodes batched)",
        f"LQG on tier a: vector env ({n} episodes batched)",
    ]
    assert [r["policy"] for r in result.rows] == ["P"] * n + ["LQG"] * n


def test_block_labels_name_the_shift_and_member():
    labels = {lb for t in ("d", "e") for lb in map(_label, pv.tier_blocks(t, scale=0.05))}
    assert "tier d, shift latency 2" in labels and "tier e, member 1" in labels


def _label(block):
    from amr_gym.bench.leaderboard_v2 import block_label

    return block_label(block)


def test_batched_rows_are_the_committed_v2_rows():
    """LQG and feedforward now run batched; their tier (a) and (d) rows, as written to
    ``episodes.csv``, are the committed result set's (which the scalar loop wrote)."""
    from amr_gym.bench import leaderboard_v2 as lb
    from amr_gym.bench import scoring

    stored_path = RESULTS / "leaderboard_v2" / "episodes.csv"
    if not stored_path.exists():
        pytest.skip("no stored v2 result set")
    with stored_path.open(encoding="utf-8", newline="") as f:
        stored = {
            (r["policy"], r["tier"], r["shift"], r["shift_size"], r["track"], r["seed"]): r
            for r in csv.DictReader(f)
        }
    blocks = [
        b for b in pv.tier_blocks("d", scale=0.01) if can_batch(LQGController(), b.env_kwargs)
    ]
    blocks = [*pv.tier_blocks("a", scale=0.01), *blocks[::4]]
    rows = [r for n in ("LQG", "feedforward") for r in lb._run_builtin(n, blocks, False, None, n)]
    text = scoring.to_csv(rows, lb.EPISODE_FILE_COLUMNS)
    fresh = list(csv.DictReader(text.splitlines()))
    assert len(fresh) == len(rows) > 20
    for row in fresh:
        key = (row["policy"], row["tier"], row["shift"], row["shift_size"], row["track"])
        assert row == stored[(*key, row["seed"])]


def test_cli_logs_the_paths_and_no_progress_hides_the_bars(tmp_path, capsys):
    from amr_gym.cli import main

    args = ["leaderboard", "--protocol", "tiny", "--no-builtins", "--out", str(tmp_path)]
    assert main([*args, "--no-progress", "P"]) == 0
    err = capsys.readouterr().err
    assert "P on protocol tiny: vector env (2 episodes batched)" in err
    assert "episode/s" not in err and "%|" not in err
    assert main([*args, "P"]) == 0
    assert "%|" in capsys.readouterr().err  # the bar, with its rate and ETA


def test_evaluate_no_progress_hides_the_bar(tmp_path, capsys):
    """A user's file runs in its own process, with a bar unless --no-progress."""
    from amr_gym.cli import main

    policy = tmp_path / "zero.py"
    policy.write_text("import numpy as np\n\ndef act(obs):\n    return np.zeros(1, np.float32)\n")
    args = ["evaluate", "--policy", f"{policy}:act", "--track", "oval", "--out", str(tmp_path)]
    assert main([*args, "--no-progress"]) == 0
    assert "%|" not in capsys.readouterr().err
    assert main(args) == 0
    assert "%|" in capsys.readouterr().err
