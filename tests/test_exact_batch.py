"""PPO-CNN on a batch with its leading layers batched (amr_gym.baselines.exact_batch):
every action SB3's ``predict`` of one observation, bit for bit; the layers it batches are
those that give each row its batch-of-one result, found by measurement."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402

from amr_gym.baselines import exact_batch  # noqa: E402
from amr_gym.baselines.exact_batch import ExactBatchCNN  # noqa: E402
from amr_gym.baselines.learned import CNNPolicy, ImageFeatures, shipped_cnn  # noqa: E402
from amr_gym.baselines.ppo import shipped_policy, torch_threads  # noqa: E402
from amr_gym.bench import protocol  # noqa: E402

PROTOCOL = protocol.default_protocol()
#: Tier (c)'s camera path (a world per task, raster centroid), image observations.
IMAGE = {**PROTOCOL.env_kwargs, "conditions": "randomized", "centroid_method": "raster"}
IMAGE.update(obs_mode="image")
PAIRS = [(t, s) for t in PROTOCOL.tracks[:2] for s in PROTOCOL.seeds[:2]]


def _predict_entry() -> CNNPolicy:
    """The shipped PPO-CNN acting through SB3's own ``predict`` (the forward off)."""
    entry = shipped_cnn()
    entry.model._forward = None
    return entry


@pytest.mark.parametrize("threads", [1, 2])
def test_actions_are_those_of_predict_on_real_episodes(threads):
    """Four scalar envs stepped by the scalar entry (SB3's predict, one image at a time);
    the batch twin is given the same images and must return the same actions at every
    step, the stacks' first frames and the steps after included."""
    envs = [gym.make("AMRTrack-v1", track=t, **IMAGE) for t, _ in PAIRS]
    scalars = [_predict_entry() for _ in PAIRS]
    batch = ExactBatchCNN(shipped_cnn())
    batch.reset(len(PAIRS))
    obs = np.stack([env.reset(seed=s)[0] for env, (_, s) in zip(envs, PAIRS, strict=True)])
    with torch_threads(threads):
        for _ in range(40):
            want = np.stack([s.act(o) for s, o in zip(scalars, obs, strict=True)])
            got = batch.act(obs)
            assert got.dtype == np.float32 and got.shape == (len(PAIRS), 1)
            assert np.array_equal(got, want)
            obs = np.stack([env.step(a)[0] for env, a in zip(envs, want, strict=True)])
    for env in envs:
        env.close()
    (lead,) = batch.lead.values()
    assert 0 <= lead <= len(batch.layers)


def test_the_batched_layers_are_exactly_those_that_keep_each_row():
    """Each layer the twin runs on the whole batch gives every row the output of a batch
    of one; the first layer it runs row by row does not (or none is left)."""
    batch = ExactBatchCNN(shipped_cnn())
    rng = np.random.default_rng(3)
    x = torch.from_numpy(rng.random((6, *batch.policy.observation_space.shape), np.float32))
    with torch.inference_mode():
        k = batch._leading(x)
        for layer in batch.layers[:k]:
            one = torch.cat([layer(x[i : i + 1]) for i in range(len(x))])
            x = layer(x)
            assert torch.equal(x, one)
        if k < len(batch.layers):
            one = torch.cat([batch.layers[k](x[i : i + 1]) for i in range(len(x))])
            assert not torch.equal(batch.layers[k](x), one)


class _MixRows(torch.nn.Module):
    """A layer that couples the rows of a batch: never batch-invariant."""

    def forward(self, x):
        return x + x.mean(dim=0, keepdim=True)


def test_a_layer_that_couples_rows_is_run_row_by_row():
    batch = ExactBatchCNN(shipped_cnn())
    batch.layers = [torch.nn.ReLU(), _MixRows(), torch.nn.ReLU()]
    x = torch.linspace(-1.0, 1.0, 12).reshape(4, 3)
    with torch.inference_mode():
        assert batch._leading(x) == 1
        assert batch._leading(x[:1]) == 0  # a batch of one: nothing to gain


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
