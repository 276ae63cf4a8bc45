"""SB3 policies on a batch (amr_gym.baselines.exact_batch): every action SB3's ``predict``
of one observation, bit for bit; each layer runs in the first batch form that gives every
row its batch-of-one result, found by measurement (MLP, recurrent and CNN entries)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402

from amr_gym.baselines import exact_batch  # noqa: E402
from amr_gym.baselines.batched import BatchRecurrent  # noqa: E402
from amr_gym.baselines.classical import PController  # noqa: E402
from amr_gym.baselines.exact_batch import (  # noqa: E402
    BATCH,
    LSTM,
    PRODUCTS,
    ROWS,
    ExactBatchCNN,
    ExactBatchModel,
    exact_twin,
)
from amr_gym.baselines.learned import (  # noqa: E402
    CNNPolicy,
    ImageFeatures,
    shipped_cnn,
    shipped_dr,
    shipped_rppo_hist,
)
from amr_gym.baselines.ppo import shipped_policy, torch_threads  # noqa: E402
from amr_gym.baselines.residual import BatchResidual  # noqa: E402
from amr_gym.bench import protocol  # noqa: E402

PROTOCOL = protocol.default_protocol()
#: Tier (c)'s camera path (a world per task, raster centroid), image observations.
IMAGE = {**PROTOCOL.env_kwargs, "conditions": "randomized", "centroid_method": "raster"}
IMAGE.update(obs_mode="image")
#: The same without images: the centroid entries' camera path.
RASTER = {k: v for k, v in IMAGE.items() if k != "obs_mode"}
PAIRS = [(t, s) for t in PROTOCOL.tracks[:2] for s in PROTOCOL.seeds[:2]]


def _predict_twin(entry):
    """``entry`` acting through SB3's own ``predict`` (the forward off)."""
    entry.model._forward = None
    return entry


def _step_against_predict(make, batch, kwargs, threads: int, steps: int) -> None:
    """Four scalar envs stepped by scalar entries of ``make`` (SB3's predict, one
    observation at a time); ``batch`` is given the same observations and must return the
    same actions at every step, the first (episodes start) and the steps after included."""
    envs = [gym.make("AMRTrack-v1", track=t, **kwargs) for t, _ in PAIRS]
    scalars = [_predict_twin(make()) for _ in PAIRS]
    batch.reset(len(PAIRS))
    obs = np.stack([env.reset(seed=s)[0] for env, (_, s) in zip(envs, PAIRS, strict=True)])
    with torch_threads(threads):
        for _ in range(steps):
            want = np.stack([s.act(o) for s, o in zip(scalars, obs, strict=True)])
            got = batch.act(obs)
            assert got.dtype == np.float32 and got.shape == (len(PAIRS), 1)
            assert np.array_equal(got, want)
            obs = np.stack([env.step(a)[0] for env, a in zip(envs, want, strict=True)])
    for env in envs:
        env.close()


@pytest.mark.parametrize("threads", [1, 2])
def test_actions_are_those_of_predict_on_real_episodes(threads):
    """PPO-CNN's twin on tier (c)'s images (its frame stacks included)."""
    batch = ExactBatchCNN(shipped_cnn())
    _step_against_predict(shipped_cnn, batch, IMAGE, threads, 40)
    forms = batch.model.forms[(len(PAIRS), threads, False)]
    assert len(forms) == len(batch.model.layers) and set(forms) <= {BATCH, PRODUCTS, ROWS}


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("make", [shipped_dr, shipped_rppo_hist])
def test_centroid_networks_act_as_predict_on_real_raster_episodes(make, threads):
    """An MLP and a recurrent entry (its LSTM state per episode, reset at the start) on
    tier (c)'s raster centroid."""
    batch = exact_twin(make())
    assert isinstance(batch.model, ExactBatchModel)
    _step_against_predict(make, batch, RASTER, threads, 60)
    if batch.model.recurrent:  # the first step (episodes start) and the rest: two keys
        assert sorted(k[2] for k in batch.model.forms if k[1] == threads) == [False, True]


def _walk(model: ExactBatchModel, x, forms):
    """Each layer's input and output on ``x`` row by row, with its measured form."""
    state = None
    if model.recurrent:
        state = model._lstm_inputs(len(x), None, np.ones(len(x), dtype=np.bool_))
    for layer, form in zip(model.layers, forms, strict=True):
        out, state = model._apply(layer, ROWS, x, state)
        yield layer, form, x, out
        x = out


@pytest.mark.parametrize("make", [shipped_dr, shipped_rppo_hist, shipped_cnn])
def test_each_layer_takes_the_first_form_that_keeps_every_row(make):
    """A layer in form 'batch' gives every row its batch-of-one output on the whole batch;
    one in 'products' does so through one matrix product per row and not on the batch;
    one in 'rows' through neither. Measured forms agree with an independent check."""
    entry = make()
    model = ExactBatchModel(entry.model)
    space = model.policy.observation_space
    rng = np.random.default_rng(3)
    obs = rng.integers(0, 256, (8, *space.shape)).astype(space.dtype)
    if space.dtype != np.uint8:
        obs = rng.normal(0.0, 0.5, (8, *space.shape)).astype(space.dtype)
    start = np.ones(8, dtype=np.bool_) if model.recurrent else None
    with torch.inference_mode():
        model.predict(obs, None, start)
        (forms,) = model.forms.values()
        x = model._preprocess(torch.from_numpy(obs), space, model.policy.normalize_images)
        for layer, form, xin, rows in _walk(model, x, forms):
            if layer == LSTM:
                assert form in (BATCH, ROWS)
                continue
            on_batch = torch.equal(layer(xin), rows)
            assert (form == BATCH) == on_batch, (layer, form)
            if exact_batch._has_products(layer) and not on_batch:
                products = torch.equal(exact_batch._products(layer, xin), rows)
                assert (form == PRODUCTS) == products, (layer, form)


@pytest.mark.parametrize(
    "conv",
    [
        dict(in_channels=3, out_channels=8, kernel_size=3),
        dict(in_channels=4, out_channels=6, kernel_size=(3, 5), stride=2, padding=1),
        dict(in_channels=2, out_channels=5, kernel_size=3, dilation=2, bias=False),
        dict(in_channels=32, out_channels=32, kernel_size=3),  # PPO-CNN's third
    ],
)
def test_convolution_products_are_the_convolution(conv):
    """A Conv2d's per-row products (unfold, then weight @ columns) have its output's shape
    and values (to float32 rounding; whether bit for bit is for the probes to decide:
    which kernels agree is the torch build's and the CPU's, so no test asserts a form)."""
    torch.manual_seed(0)
    layer = torch.nn.Conv2d(**conv)
    x = torch.randn(5, conv["in_channels"], 11, 13)
    with torch.inference_mode():
        got, want = exact_batch._products(layer, x), layer(x)
    assert got.shape == want.shape
    assert torch.allclose(got, want, rtol=1e-5, atol=1e-5)
    assert not exact_batch._has_products(torch.nn.Conv2d(4, 4, 3, groups=2))


class _MixRows(torch.nn.Module):
    """A layer that couples the rows of a batch: never batch-invariant."""

    def forward(self, x):
        return x + x.mean(dim=0, keepdim=True)


def test_a_layer_that_couples_rows_is_run_row_by_row():
    model = ExactBatchModel(shipped_dr().model)
    model.layers = [torch.nn.ReLU(), _MixRows(), torch.nn.ReLU()]
    assert model.measure(4) == [BATCH, ROWS, BATCH]
    assert model.measure(1) == [ROWS, ROWS, ROWS]  # a batch of one: nothing to gain


@pytest.mark.parametrize("n", [2, 3, 5])
def test_a_form_that_holds_by_chance_on_one_batch_is_not_taken(n):
    """The action layer on a batch of 2 or 3 gives every row its own result on about
    half of random batches (and on a first step's mostly-zero features): the probes must
    see through it, so every later batch is exact."""
    entry = shipped_policy()
    model = ExactBatchModel(entry.model)
    rng = np.random.default_rng(n)
    with torch_threads(1):
        for _ in range(200):
            obs = rng.normal(0.0, 0.3, (n, 17)).astype(np.float32)
            want = np.stack([entry.model.predict(o, deterministic=True)[0] for o in obs])
            assert np.array_equal(model.predict(obs)[0], want)
    assert model.forms[(n, 1, False)][-1] == ROWS


def test_exact_twins_of_every_network_twin():
    """Every shipped network entry has an exact twin, its features the scalar twin's and
    its model the exact batch model; a classical entry or a subclass has none."""
    from amr_gym.baselines.learned import shipped_hist, shipped_residual, shipped_rppo

    for make in (shipped_policy, shipped_dr, shipped_hist, shipped_rppo, shipped_rppo_hist):
        twin = exact_twin(make())
        assert isinstance(twin.model, ExactBatchModel)
    assert isinstance(exact_twin(shipped_rppo()), BatchRecurrent)
    assert isinstance(exact_twin(shipped_residual()), BatchResidual)
    assert isinstance(exact_twin(shipped_cnn()), ExactBatchCNN)
    assert exact_twin(PController()) is None
    entry = shipped_dr()
    entry.model.policy.train()  # training mode: predict would switch it, so no twin
    assert exact_twin(entry) is None


def test_bad_batches_are_refused_by_name():
    model = ExactBatchModel(shipped_dr().model)
    with pytest.raises(ValueError, match=r"observations of shape \(n, 17\), got \(17,\)"):
        model.predict(np.zeros(17, dtype=np.float32))
    with pytest.raises(ValueError, match=r"got \(0, 17\)"):
        model.predict(np.zeros((0, 17), dtype=np.float32))
    with pytest.raises(ValueError, match="deterministic actions only"):
        model.predict(np.zeros((2, 17), dtype=np.float32), deterministic=False)
    model.policy.train()
    with pytest.raises(ValueError, match="the policy is in training mode"):
        model.predict(np.zeros((2, 17), dtype=np.float32))
    model.policy.eval()
    recurrent = ExactBatchModel(shipped_rppo_hist().model)
    obs = np.zeros((3, 8), dtype=np.float32)
    bad = (np.zeros((1, 2, 64)), np.zeros((1, 2, 64)))
    with pytest.raises(ValueError, match=r"LSTM state of two arrays of shape \(1, 3, 64\)"):
        recurrent.predict(obs, bad, np.ones(3, dtype=np.bool_))
    with pytest.raises(ValueError, match="expected 3 episode starts, got 2"):
        recurrent.predict(obs, None, np.ones(2, dtype=np.bool_))
    with pytest.raises(TypeError, match="expected an SB3 actor-critic policy in eval mode"):
        ExactBatchModel(object())


def test_frame_stacks_are_those_of_the_scalar_features():
    batch = ExactBatchCNN(shipped_cnn())
    batch.reset(2)
    singles = [ImageFeatures(batch.config) for _ in range(2)]
    rng = np.random.default_rng(0)
    for _ in range(5):
        images = rng.integers(0, 256, size=(2, 60, 80, 1), dtype=np.uint8)
        stacks = batch.observe(images)
        for i, f in enumerate(singles):
            assert np.array_equal(stacks[i], f.observe(images[i]))


def test_bad_images_and_other_entries_are_refused():
    batch = ExactBatchCNN(shipped_cnn())
    batch.reset(2)
    with pytest.raises(ValueError, match=r"uint8 camera images of shape \(2, 60, 80, 1\)"):
        batch.observe(np.zeros((2, 60, 80, 1), dtype=np.float32))
    with pytest.raises(ValueError, match="got uint8 \\(3, 60, 80, 1\\)"):
        batch.observe(np.zeros((3, 60, 80, 1), dtype=np.uint8))
    assert exact_batch.supports(shipped_cnn())
    assert not exact_batch.supports(shipped_policy())
    with pytest.raises(TypeError, match="expected a CNNPolicy .*got PPOPolicy"):
        ExactBatchCNN(shipped_policy())

    class Sub(CNNPolicy):
        pass

    sub = Sub.__new__(Sub)
    assert not exact_batch.supports(sub)  # a subclass may act otherwise
