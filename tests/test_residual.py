"""The residual entry on LQG-delay (issue 22, item 2) and the history entry's zip."""

from __future__ import annotations

import numpy as np
import pytest

from amr_gym.baselines.lqg_delay import LQGDelayController
from amr_gym.baselines.residual import (
    BatchResidual,
    ResidualConfig,
    ResidualFeatures,
    ResidualPolicy,
)


class LinearModel:
    """A deterministic stand-in for an SB3 model: ``tanh(x @ w)``, row by row (float64,
    so a batch and a single row compute the same numbers).
    """

    def __init__(self, size: int, scale: float = 1.0, seed: int = 0) -> None:
        from gymnasium import spaces

        self.w = np.random.default_rng(seed).normal(size=size) * scale
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
        self.amr_residual = ResidualConfig().to_dict()

    def predict(self, x, state=None, episode_start=None, deterministic=True):
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        return np.array([[np.tanh(row @ self.w)] for row in x]), None


def test_config_errors_name_the_field_and_the_range():
    with pytest.raises(ValueError, match=r"residual_limit_v must be in \(0, 3.5\]"):
        ResidualConfig(residual_limit_v=0.0)
    with pytest.raises(ValueError, match="history must be an integer >= 1"):
        ResidualConfig(history=0)
    with pytest.raises(ValueError, match="unknown residual settings: gain"):
        ResidualConfig.from_dict({"gain": 1.0})
    assert ResidualConfig(history=4, integral_decay=0.9).size == 10


def test_a_zero_correction_is_lqg_delay_bit_for_bit():
    """With the policy's action 0 the entry is the classical controller exactly: the same
    dV and the same filter state after every step; the policy sees that dV last.
    """
    rng = np.random.default_rng(3)
    lqg = LQGDelayController()
    features = ResidualFeatures(1)
    for c in 160 + np.cumsum(rng.normal(0, 4, size=300)):
        expected = lqg.act(np.array([c]))
        feats = features.observe(np.array([c]))
        assert feats[0, -1] == np.float32(np.clip(features.u[0], -1.0, 1.0))
        dv = features.record(np.zeros(1))
        assert np.float32(dv[0]) == expected[0]
        np.testing.assert_array_equal(features.x, lqg._x)


def test_correction_is_clipped_to_its_range():
    features = ResidualFeatures(2, ResidualConfig(residual_limit_v=0.3))
    features.observe(np.array([160.0, 160.0]))
    dv = features.record(np.array([5.0, -5.0]))  # actions beyond [-1, 1]
    np.testing.assert_allclose(dv - features.u, [0.3, -0.3], atol=1e-12)


def test_batch_rows_are_single_episodes_with_resets_per_row():
    """Row i of the batch (reset on its own schedule) is a scalar run of its own."""
    rng = np.random.default_rng(5)
    n, steps = 4, 120
    model = LinearModel(ResidualConfig().size, scale=2.0)
    obs = 160 + np.cumsum(rng.normal(0, 5, size=(steps, n)), axis=0)
    resets = {37: np.array([True, False, False, True]), 80: np.array([False, True, False, False])}
    batch = ResidualFeatures(n)
    singles = [ResidualFeatures(1) for _ in range(n)]
    for k in range(steps):
        if k in resets:
            batch.reset(resets[k])
            for i in np.flatnonzero(resets[k]):
                singles[i] = ResidualFeatures(1)
        feats = batch.observe(obs[k])
        a = model.predict(feats)[0][:, 0]
        dv = batch.record(a)
        for i in range(n):
            f1 = singles[i].observe(obs[k, i : i + 1])
            np.testing.assert_array_equal(f1[0], feats[i])
            d1 = singles[i].record(model.predict(f1)[0][:, 0])
            assert d1[0] == dv[i]


def test_masked_observe_leaves_the_other_rows_alone():
    f = ResidualFeatures(3)
    f.observe(np.array([150.0, 160.0, 170.0]))
    f.record(np.zeros(3))
    x, u, errors = f.x.copy(), f.u.copy(), f.errors.copy()
    f.observe(np.array([100.0, 100.0, 100.0]), np.array([False, True, False]))
    np.testing.assert_array_equal(f.x[:, [0, 2]], x[:, [0, 2]])
    np.testing.assert_array_equal(f.u[[0, 2]], u[[0, 2]])
    np.testing.assert_array_equal(f.errors[[0, 2]], errors[[0, 2]])
    assert f.errors[1, 0] == pytest.approx(-60 / 160) and f.u[1] != u[1]


def test_bad_observations_are_refused():
    f = ResidualFeatures(2)
    with pytest.raises(ValueError, match="observations must be finite"):
        f.observe(np.array([np.nan, 160.0]))
    with pytest.raises(ValueError, match="expected 2 centroids"):
        f.observe(np.array([160.0]))


def test_policy_and_twin_act_alike():
    model = LinearModel(ResidualConfig().size, scale=1.5)
    scalar = ResidualPolicy(model)
    twin = BatchResidual(scalar)
    twin.reset(1)
    rng = np.random.default_rng(6)
    for c in 160 + np.cumsum(rng.normal(0, 4, size=80)):
        a = scalar.act(np.array([c], dtype=np.float32))
        b = twin.act(np.array([[c]], dtype=np.float32))
        assert a.shape == (1,) and b.shape == (1, 1)
        assert a[0] == b[0, 0]


def test_a_model_without_the_config_is_refused():
    model = LinearModel(ResidualConfig().size)
    del model.amr_residual
    with pytest.raises(ValueError, match="carries no residual config"):
        ResidualPolicy(model)
    model = LinearModel(5)
    with pytest.raises(ValueError, match=r"the residual features have shape \(17,\)"):
        ResidualPolicy(model)
