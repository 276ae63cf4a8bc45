"""The controllers for a batch of episodes: one ``act`` call for N observations.

A batch controller has ``reset(n)`` (start ``n`` episodes) and ``act(obs)`` with obs of
shape (n, 1), returning (n, 1) float32 actions, and ``name``. The classical ones do
element-wise the floating-point operations of their scalar twins
(:mod:`amr_gym.baselines.classical`, :mod:`amr_gym.baselines.pid`) in the same order, so
row i of a batch is the scalar controller bit for bit; :class:`BatchPPO` calls the
model's ``predict`` once per step for the whole batch. :func:`as_batch` builds the batch
twin of a scalar controller, or returns None for a controller that cannot act on a batch
(any user policy: the evaluation then runs it episode by episode).
"""

from __future__ import annotations

import numpy as np

from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator, PController
from amr_gym.baselines.lqg_delay import BatchLQGDelay, LQGDelayController
from amr_gym.baselines.pid import PIDController
from amr_gym.baselines.ppo import PPOPolicy

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2


def _centroids(obs: np.ndarray) -> np.ndarray:
    c = np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)[:, 0]
    if not np.all(np.isfinite(c)):
        raise ValueError(f"observations must be finite, got {c[~np.isfinite(c)][:3].tolist()}")
    return c


class BatchP:
    """:class:`PController` for a batch."""

    def __init__(self, scalar: PController) -> None:
        self.K, self.reference, self.name = scalar.K, scalar.reference, scalar.name

    def reset(self, n: int) -> None:
        """Stateless."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each observed centroid."""
        return (self.K * (self.reference - _centroids(obs))).astype(np.float32)[:, None]


class BatchLead:
    """:class:`LeadCompensator` for a batch."""

    def __init__(self, scalar: LeadCompensator) -> None:
        self.gain, self.c1, self.c0, self.p = scalar.gain, scalar.c1, scalar.c0, scalar.p
        self.reference, self.name = scalar.reference, scalar.name
        self.reset(0)

    def reset(self, n: int) -> None:
        """Zero the stored errors and outputs of ``n`` episodes."""
        self._e_prev = np.zeros(n)
        self._u_prev = np.zeros(n)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each observed centroid."""
        e = self.reference - _centroids(obs)
        u = self.p * self._u_prev + self.gain * (self.c1 * e - self.c0 * self._e_prev)
        self._e_prev, self._u_prev = e, u
        return u.astype(np.float32)[:, None]


class BatchPID:
    """:class:`PIDController` for a batch (with its anti-windup clip)."""

    def __init__(self, scalar: PIDController) -> None:
        self.design, self.reference, self.name = scalar.design, scalar.reference, scalar.name
        self.reset(0)

    def reset(self, n: int) -> None:
        """Zero the stored errors and outputs of ``n`` episodes."""
        self._e = np.zeros((2, n))
        self._u = np.zeros((2, n))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each observed centroid."""
        d = self.design
        e = self.reference - _centroids(obs)
        u = (
            (1.0 + d.p) * self._u[0]
            - d.p * self._u[1]
            + d.n2 * e
            + d.n1 * self._e[0]
            + d.n0 * self._e[1]
        )
        u = np.where(-paper.DV_MAX > u, -paper.DV_MAX, u)  # min(max(u, -DV_MAX), DV_MAX)
        u = np.where(paper.DV_MAX < u, paper.DV_MAX, u)
        self._e = np.stack([e, self._e[0]])
        self._u = np.stack([u, self._u[0]])
        return u.astype(np.float32)[:, None]


class BatchPPO:
    """:class:`PPOPolicy` for a batch: the same features, one ``predict`` per step."""

    def __init__(self, scalar: PPOPolicy) -> None:
        self.model, self.config, self.name = scalar.model, scalar.features.config, scalar.name
        self.reset(0)

    def reset(self, n: int) -> None:
        """Forget the histories of ``n`` episodes."""
        h = self.config.history
        self._errors = np.zeros((n, h))
        self._actions = np.zeros((n, h))
        self._integral = np.zeros(n)
        self._fresh = True

    def features(self, obs: np.ndarray) -> np.ndarray:
        """Push the observations; the feature vectors (n, size), float32."""
        error = (_centroids(obs) - paper.REFERENCE_PX) / _HALF_WIDTH
        if self._fresh:
            self._errors[:] = error[:, None]
            self._fresh = False
        else:
            self._errors = np.roll(self._errors, 1, axis=1)
            self._errors[:, 0] = error
        parts = [self._errors, self._actions]
        decay = self.config.integral_decay
        if decay is not None:
            self._integral = decay * self._integral + (1.0 - decay) * error
            parts.append(self._integral[:, None])
        return np.concatenate(parts, axis=1).astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each observed centroid (deterministic)."""
        action, _ = self.model.predict(self.features(obs), deterministic=True)
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        self._actions = np.roll(self._actions, 1, axis=1)
        self._actions[:, 0] = a
        return (a * self.config.action_limit_v).astype(np.float32)[:, None]


#: Scalar controller classes and their batch twins.
BATCH_TWINS: dict[type, type] = {
    PController: BatchP,
    LeadCompensator: BatchLead,
    PIDController: BatchPID,
    PPOPolicy: BatchPPO,
}
#: The delay-aware LQG's twin lives with it (:mod:`amr_gym.baselines.lqg_delay`).
BATCH_TWINS[LQGDelayController] = BatchLQGDelay


def as_batch(controller):
    """The batch twin of ``controller`` (exact type only: a subclass may act otherwise),
    the controller itself if it declares ``batched = True`` (it then has ``reset(n)`` and
    a batched ``act``), or None.
    """
    twin = BATCH_TWINS.get(type(controller))
    if twin is not None:
        return twin(controller)
    if getattr(controller, "batched", False):
        return controller
    return None
