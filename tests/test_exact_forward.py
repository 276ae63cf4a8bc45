"""The exact per-row forward (amr_gym/baselines/forward.py): every SB3 entry's action on
one observation is SB3's ``predict``'s bit for bit (random and real observations, whole
episodes, one and two torch threads), and the network entries on the vector env's camera
paths still give the scalar loop's rows."""

import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402

from amr_gym.baselines.forward import Forward, supports  # noqa: E402
from amr_gym.baselines.learned import SHIPPED  # noqa: E402
from amr_gym.baselines.loader import load_entry  # noqa: E402
from amr_gym.baselines.ppo import SHIPPED_MODEL, load_model, torch_threads  # noqa: E402
from amr_gym.bench import protocol  # noqa: E402
from amr_gym.bench.batched import run_batched  # noqa: E402
from amr_gym.bench.evaluation import run_episode, run_episodes  # noqa: E402

#: Every shipped zip, by entry name.
ZIPS = {"PPO": SHIPPED_MODEL, **SHIPPED}
PROTOCOL = protocol.default_protocol()
#: Held-out tracks and seeds: the tests compare two computations, they tune nothing.
PAIRS = [(t, s) for t in PROTOCOL.tracks[:2] for s in PROTOCOL.seeds[:1]]
#: Protocol v3 tier (c)'s camera path (a world per task, the raster centroid), shortened.
RASTER = {**PROTOCOL.env_kwargs, "conditions": "randomized", "centroid_method": "raster"}
RASTER["max_episode_steps"] = 150


def _observations(model, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` observations in (and a little beyond) the model's box."""
    space = model.observation_space
    if space.dtype == np.uint8:
        return [rng.integers(0, 256, size=space.shape, dtype=np.uint8) for _ in range(n)]
    x = rng.uniform(-1.5, 1.5, size=(n, *space.shape)).astype(np.float32)
    x[:2] = [np.full(space.shape, -1.0), np.full(space.shape, 1.0)]  # the box's corners
    return list(x)


def _assert_identical(got, want) -> None:
    assert got.dtype == want.dtype and got.shape == want.shape
    assert np.array_equal(got, want), np.max(np.abs(got.astype(float) - want))


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("name", sorted(ZIPS))
def test_every_shipped_zip_acts_as_predict_bit_for_bit(name, threads):
    model = load_model(ZIPS[name])
    assert model._forward is not None  # the safe loader's model predicts through it
    rng = np.random.default_rng(0)
    fast_state = slow_state = None
    with torch_threads(threads):
        for k, obs in enumerate(_observations(model, 60, rng)):
            start = np.array([k % 25 == 0])  # an episode start now and then (the LSTM's)
            got, fast_state = model.predict(obs, fast_state, start, deterministic=True)
            want, slow_state = model.policy.predict(obs, slow_state, start, deterministic=True)
            _assert_identical(got, want)
            batch_got, _ = model.predict(obs[None], None, None, deterministic=True)
            batch_want, _ = model.policy.predict(obs[None], None, None, deterministic=True)
            _assert_identical(batch_got, batch_want)
            if model.kind == "recurrent":
                for a, b in zip(fast_state, slow_state, strict=True):
                    _assert_identical(a, b)
            else:
                assert fast_state is None and slow_state is None


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("name", sorted(ZIPS))
def test_every_shipped_zip_acts_on_a_batch_as_predict_bit_for_bit(name, threads):
    """A batch of n observations (n = 1, 2, 7, 10, 64: the vector env's blocks; the
    recurrent one with its (layers, n, hidden) state carried and episode starts): the
    actions and states of SB3's ``predict`` on that batch, bit for bit."""
    model = load_model(ZIPS[name])
    rng = np.random.default_rng(1)
    with torch_threads(threads):
        for n in (1, 2, 7, 10, 64):
            fast_state = slow_state = None
            for k in range(6):
                obs = np.stack(_observations(model, n + 2, rng)[2:])  # (the corners: above)
                start = rng.random(n) < 0.3 if k else None
                # (the forward itself, not predict behind it: None would mean predict)
                assert model._forward(obs, fast_state, start, deterministic=True) is not None
                got, fast_state = model.predict(obs, fast_state, start, deterministic=True)
                want, slow_state = model.policy.predict(obs, slow_state, start, deterministic=True)
                _assert_identical(got, want)
                if model.kind == "recurrent":
                    for a, b in zip(fast_state, slow_state, strict=True):
                        _assert_identical(a, b)


def test_what_the_forward_leaves_to_predict():
    """A stochastic action, a wrong shape, training mode, a recurrent state or episode
    starts of another batch size: ``None`` (the model's ``predict`` runs), so those
    results are predict's by construction."""
    model = load_model(SHIPPED_MODEL)
    forward, obs = model._forward, np.zeros(model.observation_space.shape, np.float32)
    assert forward(obs, deterministic=True) is not None
    assert forward(np.stack([obs, obs]), deterministic=True)[0].shape == (2, 1)
    assert forward(obs[None][:0], deterministic=True) is None  # an empty batch
    assert forward(obs, deterministic=False) is None
    assert forward(obs[:-1], deterministic=True) is None
    assert forward(obs.tolist(), deterministic=True) is None
    model.policy.set_training_mode(True)
    try:
        assert forward(obs, deterministic=True) is None
    finally:
        model.policy.set_training_mode(False)
    batch, _ = model.predict(np.stack([obs, obs]), deterministic=True)
    assert batch.shape == (2, 1)
    with pytest.raises(ValueError, match="Unexpected observation shape"):
        model.predict(obs[:-1], deterministic=True)
    recurrent = load_model(ZIPS["RPPO"])
    forward, obs = recurrent._forward, np.zeros(recurrent.observation_space.shape, np.float32)
    layers, _, hidden = recurrent.policy.lstm_hidden_state_shape
    two = np.zeros((layers, 2, hidden), np.float32)
    assert forward(np.stack([obs] * 3), (two, two), None, deterministic=True) is None
    assert forward(np.stack([obs] * 2), (two, two), np.zeros(3), deterministic=True) is None
    assert forward(np.stack([obs] * 2), two, None, deterministic=True) is None  # not a pair
    assert forward(np.stack([obs] * 2), (two, two), np.zeros(2), deterministic=True) is not None


def test_a_policy_it_does_not_cover_is_refused_by_name():
    assert not supports(object())
    with pytest.raises(TypeError, match="expected an SB3 actor-critic policy.*got object"):
        Forward(object())


def _rows_equal(a: list[dict], b: list[dict]) -> None:
    assert [list(r) for r in a] == [list(r) for r in b]
    for x, y in zip(a, b, strict=True):
        for key in x:
            nan = isinstance(x[key], float) and math.isnan(x[key]) and math.isnan(y[key])
            assert nan or x[key] == y[key], (key, x[key], y[key])


def _slow(controller):
    """``controller`` acting through SB3's own ``predict`` (the forward switched off)."""
    controller.model._forward = None
    return controller


@pytest.mark.parametrize("name", ["PPO-DR", "RPPO", "PPO-residual", "RPPO-hist", "PPO-CNN"])
def test_scalar_episodes_are_those_of_predict(name):
    """Real observations: whole scalar episodes on the raster camera, step by step the
    trajectory of SB3's ``predict``."""
    kwargs = dict(RASTER)
    if name == "PPO-CNN":
        kwargs.update(obs_mode="image", max_episode_steps=80)
    track, seed = PAIRS[0]
    runs = []
    with torch_threads(1):
        for controller in (load_entry(name).controller, _slow(load_entry(name).controller)):
            env = gym.make("AMRTrack-v1", track=track, **kwargs)
            runs.append(run_episode(controller, env, seed, name=name))
            env.close()
    fast, slow = runs
    _rows_equal([fast.row], [slow.row])
    for key in ("centroid_px", "dv", "xy"):
        assert np.array_equal(getattr(fast, key), getattr(slow, key)), key


@pytest.mark.parametrize("name", ["PPO-DR", "RPPO", "PPO-residual", "RPPO-hist"])
def test_per_episode_rows_on_the_camera_path_are_the_scalar_loop(name):
    """The vector env's raster path (PerEpisode, each copy through the forward) against
    the scalar loop through SB3's ``predict``: the same rows."""
    kw = {"env_kwargs": RASTER, "name": name, "env_id": "AMRTrack-v1"}
    with torch_threads(1):
        batched = [ep.row for ep in run_batched(load_entry(name).controller, PAIRS, **kw)]
        scalar = run_episodes(_slow(load_entry(name).controller), PAIRS, **kw)
    _rows_equal(batched, scalar)


def test_a_raw_centroid_zip_acts_as_predict(tmp_path):
    """A user's zip on the raw (1,) centroid (RawSB3Policy), saved by SB3 and read by
    the safe loader: its actions over the image width are predict's."""
    from stable_baselines3 import PPO

    env = gym.make("AMRTrack-v0", track="oval")
    PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=64).save(tmp_path / "raw.zip")
    entry = load_entry(str(tmp_path / "raw.zip"))
    model = entry.controller.model
    assert type(entry.controller).__name__ == "RawSB3Policy" and model._forward is not None
    for centroid in np.linspace(-20.0, 340.0, 37, dtype=np.float32):
        got = entry.controller.act(np.array([centroid]))
        want, _ = model.policy.predict(np.array([centroid]), deterministic=True)
        expected = (want.reshape(1) * entry.controller.scale).astype(np.float32)
        _assert_identical(got, expected)
    assert torch.get_num_threads() >= 1
