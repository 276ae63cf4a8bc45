"""Batched evaluation on the vector env's image paths (the raster centroid under
``randomized``, image observations) gives the scalar loop's rows, AMRTrack-v0 and v1."""

import math

import pytest

from amr_gym.baselines.classical import PController
from amr_gym.baselines.lqg import LQGController
from amr_gym.baselines.ppo import torch_threads
from amr_gym.bench import protocol
from amr_gym.bench.batched import can_batch, evaluate_batched, run_batched
from amr_gym.bench.evaluation import evaluate, run_episodes

PROTOCOL = protocol.default_protocol()
#: A few held-out tracks: the tests compare two implementations, they tune nothing.
TRACKS = PROTOCOL.tracks[:2]
SEEDS = PROTOCOL.seeds[:2]
#: Protocol v3 tier (c)'s settings (a world per task, the raster centroid), shortened.
RASTER = {**PROTOCOL.env_kwargs, "conditions": "randomized", "centroid_method": "raster"}
RASTER["max_episode_steps"] = 300


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _assert_same_rows(scalar, batched):
    assert [list(r) for r in batched] == [list(r) for r in scalar]
    for s, b in zip(scalar, batched, strict=True):
        assert all(_same(s[k], b[k]) for k in s), (s, b)


@pytest.mark.parametrize("make", [PController, LQGController])
def test_raster_randomized_rows_are_the_scalar_rows(make):
    assert can_batch(make(), RASTER)
    scalar = evaluate(make(), tracks=TRACKS, seeds=SEEDS, env_kwargs=RASTER, name="x")
    batched = evaluate_batched(make(), tracks=TRACKS, seeds=SEEDS, env_kwargs=RASTER, name="x")
    _assert_same_rows(scalar, batched)


@pytest.mark.parametrize("make", [PController, LQGController])
def test_v1_raster_randomized_rows_are_the_scalar_rows(make):
    """Protocol v3's tier (c) on AMRTrack-v1: a world per task, ended on ground truth."""
    pairs = [(t, s) for t in TRACKS for s in SEEDS]
    kw = {"env_kwargs": RASTER, "name": "x", "env_id": "AMRTrack-v1"}
    scalar = run_episodes(make(), pairs, **kw)
    batched = [ep.row for ep in run_batched(make(), pairs, **kw)]
    _assert_same_rows(scalar, batched)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["PPO", "PPO-residual", "RPPO-hist"])
def test_network_raster_randomized_rows_are_the_scalar_rows(name):
    """A network acts through its exact batch twin on the camera paths (each layer in a
    batch form that keeps every row's result): bit for bit the scalar loop (a batch's
    predict would part the trajectories by up to a few percent through whole pixels)."""
    from amr_gym.baselines.loader import load_entry

    pairs = [(t, s) for t in TRACKS for s in SEEDS]
    kw = {"env_kwargs": RASTER, "name": name, "env_id": "AMRTrack-v1"}
    with torch_threads(1):
        scalar = run_episodes(load_entry(name).controller, pairs, **kw)
        batched = [ep.row for ep in run_batched(load_entry(name).controller, pairs, **kw)]
    _assert_same_rows(scalar, batched)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["AMRTrack-v0", "AMRTrack-v1"])
def test_cnn_image_rows_are_the_scalar_rows(env_id):
    """PPO-CNN batched gets the (n, 60, 80, 1) uint8 images its scalar self gets."""
    from amr_gym.baselines.learned import shipped_cnn

    kwargs = {**RASTER, "obs_mode": "image", "max_episode_steps": 200}
    assert can_batch(shipped_cnn(), kwargs)
    pairs = [(t, s) for t in TRACKS for s in SEEDS]
    kw = {"env_kwargs": kwargs, "name": "cnn", "env_id": env_id}
    with torch_threads(1):
        scalar = run_episodes(shipped_cnn(), pairs, **kw)
        batched = [ep.row for ep in run_batched(shipped_cnn(), pairs, **kw)]
    _assert_same_rows(scalar, batched)


def test_per_episode_copies_share_the_model_not_the_state():
    from amr_gym.baselines.batched import PerEpisode
    from amr_gym.baselines.ppo import shipped_policy

    scalar = shipped_policy()
    batch = PerEpisode(scalar)
    batch.reset(2)
    a, b = batch._copies
    assert a.model is scalar.model and b.model is scalar.model
    assert a.features is not b.features and a.features is not scalar.features
