"""Batch twins of the LQG, the feed-forward diagnostic and the SB3 policies (recurrent,
pixel and raw-centroid), as :mod:`amr_gym.baselines.batched` has them for P, lead, PID
and PPO: ``reset(n)`` starts ``n`` episodes together, ``act(obs)`` acts on all of them.

Exactness. :class:`BatchLQG` is the scalar :class:`~amr_gym.baselines.lqg.LQGController`
bit for bit: its element-wise steps are the scalar's, and its three matrix products per
step are stacked ``np.matmul`` calls (``(n, 1, m) @ (m, 1)`` and ``(m, m) @ (n, m, 1)``),
whose loop hands each row to the same BLAS routine (``ddot``, ``dgemv``) the scalar's
``c @ x`` and ``A @ x`` call on one vector; a plain ``X @ c`` would be one ``dgemv`` over
the batch, which sums in another order. :class:`BatchFeedforward` computes the scalar's
expression once per distinct track and step. The network twins call ``predict`` once per
step for the batch, so their actions agree with the scalar's to float32 rounding only
(torch sums a batch's products in another order than a single row's), as
:class:`~amr_gym.baselines.batched.BatchPPO` does.

:class:`BatchRecurrent` carries the LSTM state of every sub-env in one tensor pair and
passes ``episode_start`` per sub-env (True at each episode's first step, which zeroes
that sub-env's state inside sb3-contrib). :class:`BatchCNN` stacks the last frames of
every sub-env as ``(n, H, W, frames)`` uint8, as the scalar
:class:`~amr_gym.baselines.learned.ImageFeatures` does for one; the native vector env
does not batch image observations yet, so the leaderboards still run ``PPO-CNN`` in the
scalar loop (:func:`amr_gym.bench.batched.scalar_reason`).

This module imports no gymnasium; torch only through the models it is given.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from amr_gym import paper
from amr_gym.baselines.batched import BatchPPO, _centroids
from amr_gym.baselines.feedforward import FeedforwardController
from amr_gym.baselines.learned import IMAGE_SHAPE, CNNPolicy, RecurrentPolicy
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
        images = np.asarray(obs)
        want = (len(self._stack), *IMAGE_SHAPE)
        if images.shape != want or images.dtype != np.uint8:
            raise ValueError(
                f"expected uint8 camera images of shape {want} (obs_mode='image'), "
                f"got {images.dtype} {images.shape}"
            )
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


#: Scalar controller classes and their batch twins (this module's).
ENTRY_TWINS: dict[type, type] = {
    LQGController: BatchLQG,
    FeedforwardController: BatchFeedforward,
    RecurrentPolicy: BatchRecurrent,
    CNNPolicy: BatchCNN,
    RawSB3Policy: BatchRawSB3,
}
