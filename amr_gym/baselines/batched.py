"""The controllers for a batch of episodes: one ``act`` call for N observations.

A batch controller has ``reset(n)`` (start ``n`` episodes) and ``act(obs)`` with obs of
shape (n, 1), returning (n, 1) float32 actions, and ``name``. The classical ones do
element-wise the floating-point operations of their scalar twins
(:mod:`amr_gym.baselines.classical`, :mod:`amr_gym.baselines.pid`) in the same order, so
row i of a batch is the scalar controller bit for bit; :class:`BatchPPO` calls the
model's ``predict`` once per step for the whole batch. :func:`as_batch` builds the batch
twin of a scalar controller, or returns None for a controller that cannot act on a batch
(any user policy: the evaluation then runs it episode by episode).

The twins of LQG, the feed-forward diagnostic and the other SB3 policies (recurrent,
pixel, raw centroid) follow at the end of the file. :class:`BatchLQG` is the scalar
:class:`~amr_gym.baselines.lqg.LQGController` bit for bit: its element-wise steps are the
scalar's, and its matrix products are stacked ``np.matmul`` calls (``(n, 1, m) @ (m, 1)``
and ``(m, m) @ (n, m, 1)``), whose loop hands each row to the BLAS routine (``ddot``,
``dgemv``) that the scalar's ``c @ x`` and ``A @ x`` call on one vector; a plain
``X @ c`` would be one ``dgemv`` over the batch, which sums in another order.
:class:`BatchFeedforward` computes the scalar's expression once per distinct track and
step. The network twins call ``predict`` once per step for the batch, so their actions
agree with the scalar's to float32 rounding only, as :class:`BatchPPO`'s do.
:class:`BatchRecurrent` carries every sub-env's LSTM state and passes ``episode_start``
per sub-env (True at its first step, which zeroes its state in sb3-contrib).
:class:`BatchCNN` stacks every sub-env's last frames, ``(n, H, W, frames)`` uint8,
from the native vector env's ``(n, 60, 80, 1)`` uint8 images (``obs_mode="image"``, each
the scalar env's image). On those camera paths (images, the raster centroid) the batch's
float32 rounding would part the trajectories by up to a few percent, so the network
entries (the residual's :class:`~amr_gym.baselines.residual.BatchResidual` too) act
there through their exact twins (:func:`amr_gym.baselines.exact_batch.exact_twin`: the
same twin, its ``predict`` replaced by one whose every row is a batch of one's, bit for
bit: ``tests/test_exact_batch.py``, ``tests/test_batched_images.py``), or, for a model
that has none, through :class:`PerEpisode` (the scalar controller per episode).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator, PController
from amr_gym.baselines.lqg_delay import BatchLQGDelay, LQGDelayController
from amr_gym.baselines.pid import PIDController
from amr_gym.baselines.ppo import PPOPolicy
from amr_gym.baselines.residual import BatchResidual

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
        action = self._predict(self.features(obs))
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        self._actions = np.roll(self._actions, 1, axis=1)
        self._actions[:, 0] = a
        return (a * self.config.action_limit_v).astype(np.float32)[:, None]

    def _predict(self, features: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(features, deterministic=True)
        return action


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
    twin = BATCH_TWINS.get(type(controller)) or _entry_twins().get(type(controller))
    if twin is not None:
        return twin(controller)
    if getattr(controller, "batched", False):
        return controller
    return None


class PerEpisode:
    """A network entry on a batch, exactly: one copy of the scalar controller per episode
    (its own histories, frame stack or LSTM state; the model shared), each ``act`` on its
    own observation, so each episode's actions are the scalar loop's bit for bit.

    :func:`amr_gym.bench.batched.run_batched` uses it for a network entry on the
    vector env's per-robot camera paths (raster or threshold centroid, image
    observations) that has no exact twin (:func:`amr_gym.baselines.exact_batch.exact_twin`:
    a policy in training mode, an unknown layer chain): there one ``predict`` for the
    batch (the twins above), whose float32 rounding differs from a single observation's,
    parts the trajectories by up to a few percent in the scores (whole pixels amplify it:
    PPO-CNN's tier-(c) scores moved by 3e-2 relative), whereas on the fast centroid it
    stays below 1e-5. Its cost is the scalar loop's controller cost.

    Args:
        scalar: the scalar controller (its ``model`` is shared, the rest copied).
    """

    def __init__(self, scalar) -> None:
        self.scalar, self.name = scalar, getattr(scalar, "name", type(scalar).__name__)
        self.reset(0)

    def reset(self, n: int) -> None:
        """``n`` fresh copies of the scalar controller, each reset."""
        model = getattr(self.scalar, "model", None)
        memo = {} if model is None else {id(model): model}
        self._copies = [copy.deepcopy(self.scalar, dict(memo)) for _ in range(n)]
        for c in self._copies:
            c.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Each copy's action on its own observation, ``(n, 1)``."""
        out = [
            np.asarray(c.act(o), dtype=np.float32) for c, o in zip(self._copies, obs, strict=True)
        ]
        return np.stack(out).reshape(len(out), 1)


#: The twins whose ``predict`` runs once for the batch (float32 rounding differs from the
#: scalar's): :class:`PerEpisode` replaces them where that matters.
NETWORK_TWINS: tuple[type, ...] = (BatchPPO,)


# --- The twins of LQG, the feed-forward diagnostic and the other SB3 policies ----------

if TYPE_CHECKING:
    from amr_gym.baselines.feedforward import FeedforwardController
    from amr_gym.baselines.learned import CNNPolicy, RecurrentPolicy
    from amr_gym.baselines.loader import RawSB3Policy
    from amr_gym.baselines.lqg import LQGController
    from amr_gym.world.track import Track


def _rows_dot(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``x[i] @ v`` for every row, each by the BLAS call of a single ``x[i] @ v``."""
    return np.matmul(x[:, None, :], v[:, None])[:, 0, 0]


def _clip_dv(u: np.ndarray) -> np.ndarray:
    """``min(max(u, -DV_MAX), DV_MAX)`` element-wise, as Python's min and max do it."""
    u = np.where(-paper.DV_MAX > u, -paper.DV_MAX, u)
    return np.where(paper.DV_MAX < u, paper.DV_MAX, u)


class BatchLQG:
    """:class:`~amr_gym.baselines.lqg.LQGController` for a batch (module doc)."""

    def __init__(self, scalar: LQGController) -> None:
        self.design, self.reference, self.name = scalar.design, scalar.reference, scalar.name
        self._f = self.design.feedback
        self.reset(0)

    def reset(self, n: int) -> None:
        """Forget the estimates of ``n`` episodes (the first observation sets each)."""
        self._x = np.zeros((n, self.design.a.shape[0]))
        self._fresh = np.ones(n, dtype=np.bool_)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each observed centroid."""
        d, m = self.design, self.design.model
        y = _centroids(obs) - self.reference
        if self._fresh.any():  # LQGController._initial_state, row by row
            rows = np.flatnonzero(self._fresh)
            self._x[rows] = 0.0
            self._x[rows, 0] = y[rows] / m.c[0]
            self._x[rows, m.order + 1 :] = y[rows, None]
            self._fresh[:] = False
        x = self._x + d.l * (y - _rows_dot(self._x, d.c))[:, None]
        u = _clip_dv(_rows_dot(x, self._f))
        self._x = np.matmul(d.a, x[:, :, None])[:, :, 0] + d.b * u[:, None]
        return u.astype(np.float32)[:, None]


class BatchFeedforward:
    """:class:`~amr_gym.baselines.feedforward.FeedforwardController` for a batch: sub-env
    ``i`` steers along ``tracks[i]`` (:meth:`set_tracks`, which the batched evaluation
    calls for this class exactly, as the scalar loop calls ``set_track``).
    """

    def __init__(self, scalar: FeedforwardController) -> None:
        self.robot, self.ts, self.name = scalar.robot, scalar.ts, scalar.name
        self._default = scalar.track
        self.tracks: list[Track] | None = None
        self.reset(0)

    def set_tracks(self, tracks: Sequence[Track]) -> None:
        """Steer sub-env ``i`` along ``tracks[i]`` from the next ``reset(n)`` on."""
        from amr_gym.world.track import Track

        bad = [type(t).__name__ for t in tracks if not isinstance(t, Track)]
        if bad:
            raise TypeError(f"tracks must be Track objects, got {bad[0]}")
        self.tracks = list(tracks)

    def reset(self, n: int) -> None:
        """Back to the start line, all ``n`` episodes."""
        self._n, self._k = n, 0

    def _dv(self, track: Track) -> float:
        """``FeedforwardController.act``'s dV at step ``self._k`` on ``track``."""
        step = self.robot.nominal_speed * self.ts
        reference = track.reference
        s = reference.wrap_s(track.start_s + (self._k + 0.5) * step)
        dv = self.robot.curvature_voltage(reference.curvature_at(s))
        return min(max(dv, -paper.DV_MAX), paper.DV_MAX)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The curve's voltage of every sub-env's track now; ``obs`` is ignored."""
        n = len(obs)
        tracks = self.tracks
        if tracks is None and self._default is not None:
            tracks = [self._default] * n
        if tracks is None:
            raise RuntimeError(
                "BatchFeedforward has no tracks: call set_tracks(tracks) before reset(n)"
            )
        if len(tracks) != n:
            raise ValueError(f"{len(tracks)} tracks for a batch of {n} observations")
        by_track: dict[int, float] = {}
        out = np.empty((n, 1), dtype=np.float32)
        for i, track in enumerate(tracks):
            if id(track) not in by_track:
                by_track[id(track)] = self._dv(track)
            out[i, 0] = by_track[id(track)]
        self._k += 1
        return out


class BatchRecurrent(BatchPPO):
    """:class:`~amr_gym.baselines.learned.RecurrentPolicy` for a batch: the features of
    :class:`~amr_gym.baselines.batched.BatchPPO`, the LSTM state per sub-env, reset at
    each episode's first step through ``episode_start``.
    """

    def __init__(self, scalar: RecurrentPolicy) -> None:
        self.model, self.config, self.name = scalar.model, scalar.features.config, scalar.name
        self.reset(0)

    def reset(self, n: int) -> None:
        """Forget the histories and LSTM states of ``n`` episodes."""
        super().reset(n)
        self.state: tuple[np.ndarray, ...] | None = None
        self._start = np.ones(n, dtype=np.bool_)

    def _predict(self, features: np.ndarray) -> np.ndarray:
        action, self.state = self.model.predict(
            features, state=self.state, episode_start=self._start.copy(), deterministic=True
        )
        self._start[:] = False
        return action


def camera_images(obs: Any, n: int, shape: tuple[int, int, int]) -> np.ndarray:
    """``obs`` as ``n`` camera images of an image stack of ``shape`` (height, width,
    frames): ``(n, height, width, 1)`` uint8.

    Raises:
        ValueError: another shape or dtype (naming both).
    """
    images = np.asarray(obs)
    want = (n, *shape[:2], 1)
    if images.shape != want or images.dtype != np.uint8:
        raise ValueError(
            f"expected uint8 camera images of shape {want} (obs_mode='image'), "
            f"got {images.dtype} {images.shape}"
        )
    return images


class BatchCNN:
    """:class:`~amr_gym.baselines.learned.CNNPolicy` for a batch: the frame stacks of
    ``n`` episodes, ``(n, H, W, frames)`` uint8, newest frame in channel 0.
    """

    def __init__(self, scalar: CNNPolicy) -> None:
        self.model, self.name = scalar.model, scalar.name
        self.config = scalar.features.config
        self.channels_first = scalar.channels_first
        self.reset(0)

    def reset(self, n: int) -> None:
        """Forget the frame stacks of ``n`` episodes."""
        self._stack = np.zeros((n, *self.config.shape), dtype=np.uint8)
        self._fresh = True

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """Push one camera image per sub-env, ``(n, 60, 80, 1)`` uint8; the stacks."""
        images = camera_images(obs, len(self._stack), self.config.shape)
        if self._fresh:
            self._stack[:] = images
            self._fresh = False
        else:
            self._stack = np.roll(self._stack, 1, axis=3)
            self._stack[..., :1] = images
        return self._stack.copy()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each sub-env's camera image (deterministic)."""
        stack = self.observe(obs)
        if self.channels_first:
            stack = np.ascontiguousarray(np.moveaxis(stack, 3, 1))
        action, _ = self.model.predict(stack, deterministic=True)
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        return (a * self.config.action_limit_v).astype(np.float32)[:, None]


class BatchRawSB3:
    """:class:`~amr_gym.baselines.loader.RawSB3Policy` (a zip on the raw centroid) for a
    batch.
    """

    def __init__(self, scalar: RawSB3Policy) -> None:
        self.model, self.scale, self.name = scalar.model, scalar.scale, scalar.name

    def reset(self, n: int) -> None:
        """Stateless."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each observed centroid."""
        x = np.asarray(obs, dtype=np.float32).reshape(len(obs), 1)
        action, _ = self.model.predict(x, deterministic=True)
        return (np.asarray(action, dtype=np.float32).reshape(-1, 1) * self.scale).astype(np.float32)


@functools.cache
def _entry_twins() -> dict[type, type]:
    """The scalar classes of LQG, feedforward and the SB3 policies and their batch twins
    (imported when first asked for: the SB3 policies' modules are heavier).
    """
    from amr_gym.baselines.feedforward import FeedforwardController
    from amr_gym.baselines.learned import CNNPolicy, RecurrentPolicy
    from amr_gym.baselines.loader import RawSB3Policy
    from amr_gym.baselines.lqg import LQGController
    from amr_gym.baselines.residual import BatchResidual, ResidualPolicy

    return {
        LQGController: BatchLQG,
        FeedforwardController: BatchFeedforward,
        RecurrentPolicy: BatchRecurrent,
        CNNPolicy: BatchCNN,
        RawSB3Policy: BatchRawSB3,
        ResidualPolicy: BatchResidual,
    }


NETWORK_TWINS += (BatchRecurrent, BatchCNN, BatchRawSB3, BatchResidual)
