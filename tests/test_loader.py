"""Loading leaderboard entries: built-ins, user files and SB3 zips."""

import textwrap

import numpy as np
import pytest

from amr_gym.baselines import (
    FeedforwardController,
    LeadCompensator,
    LQGController,
    PController,
)
from amr_gym.baselines.loader import EntryError, FunctionPolicy, RawSB3Policy, load_entry
from amr_gym.baselines.pid import PIDController
from amr_gym.bench.evaluation import evaluate

USER_FILE = textwrap.dedent("""
    import numpy as np

    class Gain:
        def __init__(self):
            self.k = 0.0015
        def reset(self):
            pass
        def act(self, obs):
            return np.array([self.k * (160.0 - float(obs[0]))], dtype=np.float32)

    def policy(obs):
        return np.array([0.0015 * (160.0 - float(obs[0]))], dtype=np.float32)

    def make():
        return Gain()

    instance = Gain()

    class NoReset:
        def act(self, obs):
            return np.zeros(1, dtype=np.float32)

    no_reset = NoReset()
    not_a_policy = 42
""")


@pytest.fixture
def user_file(tmp_path):
    path = tmp_path / "my_policy.py"
    path.write_text(USER_FILE)
    return path


@pytest.mark.parametrize(
    "spec, cls",
    [
        ("P", PController),
        ("lead", LeadCompensator),
        ("PID", PIDController),
        ("LQG", LQGController),
        ("feedforward", FeedforwardController),
    ],
)
def test_builtins(spec, cls):
    entry = load_entry(spec)
    assert entry.name == spec and isinstance(entry.controller, cls)


@pytest.mark.parametrize("attr", ["Gain", "policy", "make", "instance", "no_reset"])
def test_user_callables_load_and_act(user_file, attr):
    entry = load_entry(f"{user_file}:{attr}")
    assert entry.name == f"my_policy:{attr}"
    entry.controller.reset()
    action = np.asarray(entry.controller.act(np.array([170.0], dtype=np.float32)))
    assert action.shape == (1,) and np.isfinite(action).all()


def test_function_is_wrapped(user_file):
    assert isinstance(load_entry(f"{user_file}:policy").controller, FunctionPolicy)


def test_user_policy_is_scored_like_the_p_controller(user_file):
    # The user's Gain is the paper's P controller: identical rows.
    entry = load_entry(f"mine={user_file}:Gain")
    assert entry.name == "mine"
    kwargs = {"measurement_noise_px": 1.0, "start_offset_px": 10.0}
    user = evaluate(entry.controller, tracks=["oval"], seeds=[3], env_kwargs=kwargs)[0]
    ref = evaluate(PController(), tracks=["oval"], seeds=[3], env_kwargs=kwargs)[0]
    for key in ("rms_error_px", "rms_dv", "completion", "steps"):
        assert user[key] == ref[key]


@pytest.mark.parametrize(
    "spec, match",
    [
        ("nope.py:policy", "no file nope.py"),
        ("{f}:missing", "has no attribute 'missing'"),
        ("{f}:not_a_policy", "neither a controller"),
        ("{f}:1bad", "not a Python name"),
        ("no_such_builtin", "expected one of P, lead, PID, LQG, PPO, feedforward"),
        ("missing.zip", "no model file missing.zip"),
    ],
)
def test_bad_specs_name_the_entry(user_file, spec, match):
    with pytest.raises(EntryError, match=match):
        load_entry(spec.format(f=user_file))


def test_import_error_is_reported(tmp_path):
    path = tmp_path / "broken.py"
    path.write_text("raise RuntimeError('boom at import')\n")
    with pytest.raises(EntryError, match="broken:policy.*boom at import"):
        load_entry(f"{path}:policy")


def test_sb3_zips(tmp_path):
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO

    import amr_gym  # noqa: F401
    from amr_gym.baselines.ppo import PPOPolicy
    from amr_gym.train.ppo import save_model
    from amr_gym.train.wrappers import PolicyObservation

    # A raw-observation model (the env as is, actions in volts).
    raw = PPO("MlpPolicy", gym.make("AMRTrack-v0"), n_steps=64, batch_size=64, seed=0, device="cpu")
    raw.save(str(tmp_path / "raw.zip"))
    entry = load_entry(str(tmp_path / "raw.zip"))
    assert entry.name == "raw" and isinstance(entry.controller, RawSB3Policy)
    assert entry.controller.scale == 1.0
    row = evaluate(entry.controller, tracks=["straight"], seeds=[0], name=entry.name)[0]
    assert row["policy"] == "raw" and row["steps"] > 0

    # A model trained on the policy's features carries its config.
    from amr_gym.baselines.ppo import FeatureConfig

    features = FeatureConfig()
    env = PolicyObservation(gym.make("AMRTrack-v0"), features)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu")
    save_model(model, tmp_path / "feat.zip", features)
    entry = load_entry(f"feat-model={tmp_path / 'feat.zip'}")
    assert entry.name == "feat-model" and isinstance(entry.controller, PPOPolicy)

    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(EntryError, match="'junk'.*not a loadable SB3 PPO zip"):
        load_entry(str(tmp_path / "junk.zip"))
