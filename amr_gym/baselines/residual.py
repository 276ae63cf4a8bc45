"""Residual RL on the delay-aware LQG (``PPO-residual``): the applied dV is LQG-delay's
dV plus a learned correction of at most ``residual_limit_v`` volts.

Per step, for each episode (:class:`ResidualFeatures`, one class for training, the
scalar entry and its batch twin, so they cannot drift):

1. the LQG-delay's filter (:class:`~amr_gym.baselines.lqg_delay.Kernel`, the same
   design) takes the observed centroid (measurement update) and gives its dV ``u``;
2. the policy sees the history of :class:`~amr_gym.baselines.ppo.PolicyFeatures` (the
   last ``history`` normalised centroids, the last ``history`` applied dVs over
   ``action_limit_v``, clipped to [-1, 1], the optional leaky integral) and ``u`` over
   ``action_limit_v``, clipped to [-1, 1], last;
3. the applied dV is ``clip(u + residual_limit_v * a, -3.5, 3.5)`` for the policy's
   action ``a`` in [-1, 1];
4. the filter's time update takes the **applied** dV (its model then sees the input
   the robot got; the LQG's anti-windup does the same with its clipped dV).

With ``a = 0`` this is LQG-delay exactly (the same kernel, the same operations): a
policy that learns nothing is the classical entry. ``residual_limit_v`` (default 0.3 V)
is the documented range of the correction; the curves of the training tracks ask for up
to about 0.25 V, LQG-delay's dV stays within +-1 V on them.

This module imports no gymnasium; the SB3 model is whatever has ``predict`` (a
:class:`~amr_gym.baselines.sb3_zip.SafeModel` from the shipped zip).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym import paper
from amr_gym.baselines.lqg_delay import Kernel, LQGDelayController

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2

#: Name of the attribute of a saved residual model that carries its :class:`ResidualConfig`.
RESIDUAL_ATTRIBUTE = "amr_residual"


@dataclass(frozen=True)
class ResidualConfig:
    """The residual entry's pre-processing and action scale.

    Args:
        history: past frames and past applied dVs in the observation (>= 1).
        residual_limit_v: the correction of the policy action 1.0, volts (0, 3.5].
        action_limit_v: the scale of the dVs in the observation (and of the shaping's
            effort terms), volts (0, 3.5].
        integral_decay: decay of the leaky error integral, in [0, 1); None: no integral.
    """

    history: int = 8
    residual_limit_v: float = 0.3
    action_limit_v: float = 1.0
    integral_decay: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.history, bool) or not isinstance(self.history, int) or self.history < 1:
            raise ValueError(f"history must be an integer >= 1, got {self.history!r}")
        for name in ("residual_limit_v", "action_limit_v"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name} must be a number in (0, {paper.DV_MAX}], got {value!r}")
            if not (math.isfinite(value) and 0 < value <= paper.DV_MAX):
                raise ValueError(f"{name} must be in (0, {paper.DV_MAX}], got {value!r}")
        if self.integral_decay is not None and not 0.0 <= self.integral_decay < 1.0:
            raise ValueError(
                f"integral_decay must be None or in [0, 1), got {self.integral_decay!r}"
            )

    @property
    def size(self) -> int:
        """Length of the feature vector."""
        return 2 * self.history + (self.integral_decay is not None) + 1

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ResidualConfig:
        """From a config's ``features`` section or a zip's ``amr_residual`` (unknown keys
        are an error).
        """
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown residual settings: {', '.join(sorted(unknown))}")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain data, for JSON and for the saved model."""
        return asdict(self)

    def batch(self, n: int) -> ResidualFeatures:
        """The features of ``n`` episodes."""
        return ResidualFeatures(n, self)


class ResidualFeatures:
    """The residual entry's state for ``n`` episodes: histories, the LQG-delay filter's
    estimates and its dV of this step (module doc). Same methods as
    :class:`amr_gym.train.vec_env.BatchFeatures`.
    """

    def __init__(self, n: int, config: ResidualConfig | None = None) -> None:
        self.config = config or ResidualConfig()
        self.lqg = LQGDelayController()
        self.kernel: Kernel = self.lqg.kernel
        h = self.config.history
        self.errors = np.zeros((n, h))
        self.actions = np.zeros((n, h))
        self.integral = np.zeros(n)
        self.fresh = np.ones(n, dtype=np.bool_)
        self.x = np.zeros((self.kernel.a.shape[0], n))  # the filter's prediction
        self.x_post = np.zeros_like(self.x)  # after this step's measurement update
        self.u = np.zeros(n)  # LQG-delay's dV of this step

    def __len__(self) -> int:
        return len(self.errors)

    def reset(self, mask: np.ndarray) -> None:
        """Forget the episodes of ``mask`` (the next observation starts them)."""
        self.errors[mask] = 0.0
        self.actions[mask] = 0.0
        self.integral[mask] = 0.0
        self.x[:, mask] = 0.0
        self.x_post[:, mask] = 0.0
        self.u[mask] = 0.0
        self.fresh[mask] = True

    def observe(self, centroid: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Push the centroids of ``mask`` (all by default); every episode's features."""
        c = np.asarray(centroid, dtype=np.float64).reshape(-1)
        if c.shape != (len(self),):
            raise ValueError(f"expected {len(self)} centroids, got shape {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ValueError(f"observations must be finite, got {c[~np.isfinite(c)][:3].tolist()}")
        mask = np.ones(len(c), dtype=np.bool_) if mask is None else np.asarray(mask, np.bool_)
        error = (c - paper.REFERENCE_PX) / _HALF_WIDTH
        fresh, old = mask & self.fresh, mask & ~self.fresh
        self.errors[fresh] = error[fresh, None]
        self.errors[old, 1:] = self.errors[old, :-1]
        self.errors[old, 0] = error[old]
        decay = self.config.integral_decay
        if decay is not None:
            self.integral[mask] = decay * self.integral[mask] + (1.0 - decay) * error[mask]
        idx = np.flatnonzero(mask)
        if idx.size:
            y = c[idx] - self.lqg.reference
            m = self.lqg.design.model
            x = self.x[:, idx]
            starts = self.fresh[idx]
            if starts.any():
                x[:, starts] = self.kernel.initial_state(y[starts], m.order, float(m.c[0]))
            k = self.kernel
            x = x + k.l[:, None] * (y - k._dot(k.c, x))[None, :]
            u = k._dot(k.f, x)
            self.x_post[:, idx] = x
            self.u[idx] = np.clip(u, -paper.DV_MAX, paper.DV_MAX)
        self.fresh[mask] = False
        return self._features()

    def _features(self) -> np.ndarray:
        scale = self.config.action_limit_v
        parts = [self.errors, self.actions]
        if self.config.integral_decay is not None:
            parts.append(self.integral[:, None])
        parts.append(np.clip(self.u / scale, -1.0, 1.0)[:, None])
        return np.concatenate(parts, axis=1).astype(np.float32)

    def record(self, actions: np.ndarray) -> np.ndarray:
        """The applied dVs (volts) for the policy's actions (clipped to [-1, 1]); stores
        them in the history and runs the filter's time update with them.
        """
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(len(self)), -1.0, 1.0)
        dv = np.clip(self.u + self.config.residual_limit_v * a, -paper.DV_MAX, paper.DV_MAX)
        self.actions[:, 1:] = self.actions[:, :-1]
        self.actions[:, 0] = np.clip(dv / self.config.action_limit_v, -1.0, 1.0)
        k = self.kernel
        self.x = np.stack(
            [k._dot(k.a[i], self.x_post) + k.b[i] * dv for i in range(self.x.shape[0])]
        )
        return dv


def _config_of(model: Any) -> ResidualConfig:
    stored = getattr(model, RESIDUAL_ATTRIBUTE, None)
    if stored is None:
        raise ValueError(
            f"the model carries no residual config (attribute {RESIDUAL_ATTRIBUTE!r}): not a "
            "residual model of amr_gym.train.dr"
        )
    config = ResidualConfig.from_dict(stored)
    if tuple(model.observation_space.shape) != (config.size,):
        raise ValueError(
            f"model observes shape {model.observation_space.shape}, the residual features "
            f"have shape {(config.size,)}"
        )
    return config


class ResidualPolicy:
    """A residual PPO model as a controller: raw centroid in, LQG-delay's dV plus the
    model's correction out (deterministic).

    Args:
        model: a path to a model zip (loaded without unpickling) or a loaded model
            carrying ``amr_residual``.
        name: the entry's name in result rows.
    """

    def __init__(self, model: Any, name: str = "PPO-residual") -> None:
        if isinstance(model, (str, Path)):
            from amr_gym.baselines.ppo import load_model

            model = load_model(model)
        self.config = _config_of(model)
        self.model = model
        self.name = name
        self.training: dict[str, Any] = dict(getattr(model, "amr_training", None) or {})
        self.reset()

    def reset(self) -> None:
        """Forget the episode."""
        self.features = ResidualFeatures(1, self.config)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The applied dV for the observed centroid."""
        feats = self.features.observe(np.asarray(obs, dtype=np.float64).reshape(-1)[:1])
        action, _ = self.model.predict(feats, deterministic=True)
        return self.features.record(np.asarray(action).reshape(1)).astype(np.float32)


class BatchResidual:
    """:class:`ResidualPolicy` for a batch (:mod:`amr_gym.baselines.batched`): the same
    features for ``n`` episodes, one ``predict`` per step (actions equal the scalar's to
    float32 rounding, as :class:`~amr_gym.baselines.batched.BatchPPO`'s).
    """

    def __init__(self, scalar: ResidualPolicy) -> None:
        self.model, self.config, self.name = scalar.model, scalar.config, scalar.name
        self.reset(0)

    def reset(self, n: int) -> None:
        """Start ``n`` episodes."""
        self.features = ResidualFeatures(n, self.config)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The applied dV of every episode, shape (n, 1)."""
        feats = self.features.observe(np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)[:, 0])
        action, _ = self.model.predict(feats, deterministic=True)
        return self.features.record(np.asarray(action).reshape(-1)).astype(np.float32)[:, None]
