"""A delay-aware classical entry, ``LQG-delay``: the LQG of :mod:`amr_gym.baselines.lqg`
(Kalman filter with a disturbance state and delay states, LQR, the same code) designed
on the nominal robot's linearisation with **3 frames** of latency instead of the robot's
2, with weights selected for the robots whose latency, motor lag and speed differ.

Why a longer predictor. The LQG predicts through exactly 2 frames. A longer latency is
an unmodelled delay in its loop: its delay margin (phase margin over crossover) is
``37.4 deg / 5.79 rad/s = 2.26`` frames, so it keeps total latency 4 and loses 5. A
predictor for 3 frames sits between the nominal robot and the long latencies: the
nominal robot is then one frame *shorter* than the model (phase lead at the crossover),
total latency 5 two frames longer. With the weights below the loop on the nominal robot
has 43.1 deg at 4.80 rad/s, a delay margin of 3.13 frames: stable (linear model) for
total latency 0 to 5, unstable at 6 (the PID also loses 6). Predictors for 4 or 5 frames
were tried too: they lose the nominal robot, or cost about 9 px nominally.

Selection (training tracks only; the searches were throw-away scripts, not committed):

1. Seeded random searches (log-uniform) over the predictor's latency (2, 3, 4 frames)
   and the weights that matter (:class:`~amr_gym.baselines.lqg.LQGWeights`: only the
   ratios ``y_max / u_max``, ``q_u / sigma_y^2`` and ``q_d / sigma_y^2`` change the
   gains, so ``u_max = 1`` V and ``sigma_y = 3`` px stay), about 1000 designs in six
   rounds, each round narrower around the best of the last. A design was kept if its
   linear loop (python-control) is stable for the nominal robot with total latency 2, 4
   and 5, motor lag x2, x3, speed x1.3 and lag x2 with latency 4 (the last round also
   latency 0 and 1, spectral radius below 0.995), and if it completes every episode on
   ``generated-0..7`` and ``sbend-0``, ``hairpin-0``, ``clothoid-0``, ``straights-0``
   (seed 0, protocol noise) on the nominal robot and under those shifts. Ranked by the
   mean RMS error over the nominal robot and the shifts.
2. The five best of the last round (all 3-frame predictors: a 2-frame one that keeps
   latency 5 costs about 8 px nominally, a 4-frame one about 9 px) were run once on the
   validation tracks (``V2_VALIDATION_TRACKS``, seed 0) under ten robots (latency 0, 1,
   2, 4, 5, lag x2 + latency 4, lag x3, x4, speed x1.3, x1.45); the lowest mean RMS
   error was kept and rounded: ``y_max = 3.5`` px, ``q_u = 1.5e-4`` V^2, ``q_d =
   1.25e-6`` V^2 per step.

The curve voltage is learned about 12 times faster than the LQG's (``q_d`` 1.25e-6
against 1e-7): the LQG's doc says a fast ``d`` loses the slow motors; with the lower
crossover of the longer predictor it does not (lag x4 kept). The cost is control
effort: the step-to-step change of dV is about twice the LQG's (``results/lqg_delay.md``).
Without the latency 0-1 constraint, designs with 1-2 px less error nominally exist, but
they lose the nominal robot with 1 frame of latency (over-prediction by 2 frames).

Everything else is the LQG's: the curve voltage as a random-walk input disturbance fed
forward (integral action), the clipped dV told to the filter (anti-windup), the same
initial estimate. :class:`Kernel` writes one step element by element so that the batch
twin :class:`BatchLQGDelay` is the scalar controller bit for bit.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from amr_gym import paper
from amr_gym.baselines.lqg import LQGDesign, LQGWeights, design_lqg
from amr_gym.plants.base import MAX_LATENCY_FRAMES, RobotParameters
from amr_gym.plants.linearisation import LinearModel, kinematic_model

#: The frames of latency the predictor assumes (the nominal robot has 2).
DESIGN_LATENCY_FRAMES = 3

#: The design's weights (module doc: selected on validation tracks among the
#: training-track search's best).
DELAY_WEIGHTS = LQGWeights(y_max=3.5, u_max=1.0, sigma_y=3.0, q_u=1.5e-4, q_d=1.25e-6)


def delay_model(
    design_latency: int = DESIGN_LATENCY_FRAMES, robot: RobotParameters | None = None
) -> LinearModel:
    """The nominal robot's kinematic linearisation with ``design_latency`` frames of
    latency in place of the robot's own.

    Raises:
        ValueError: ``design_latency`` is not an integer in ``[0, MAX_LATENCY_FRAMES]``.
    """
    if (
        isinstance(design_latency, bool)
        or not isinstance(design_latency, (int, np.integer))
        or not 0 <= design_latency <= MAX_LATENCY_FRAMES
    ):
        raise ValueError(
            f"design_latency must be an integer number of frames in "
            f"[0, {MAX_LATENCY_FRAMES}], got {design_latency!r}"
        )
    return replace(kinematic_model(robot), latency_frames=int(design_latency))


@dataclass(frozen=True)
class Kernel:
    """One step of the filter and regulator, written element by element so that a batch
    of ``n`` episodes (arrays of shape (n,)) and one episode (shape (1,)) do the same
    floating-point operations in the same order: the batch twin is the scalar controller
    bit for bit.

    Attributes:
        a, b, c, l: the augmented model and the filter's gain (:class:`LQGDesign`).
        f: the feedback row on the estimate (:attr:`LQGDesign.feedback`).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    l: np.ndarray  # noqa: E741 (the estimation literature's name)
    f: np.ndarray

    @classmethod
    def of(cls, design: LQGDesign) -> Kernel:
        """The kernel of a design."""
        return cls(design.a, design.b, design.c, design.l, design.feedback)

    @staticmethod
    def _dot(row: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``x @ row`` for x of shape (size, n), summed in index order (zeros skipped:
        adding an exact zero changes no sum).
        """
        acc = np.zeros(x.shape[1])
        for j in np.flatnonzero(row):
            acc = acc + row[j] * x[j]
        return acc

    def step(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measurement update with ``y`` (n,), the clipped dV, and the time update:
        returns ``(dV, x_next)`` for the prediction ``x`` of shape (size, n).
        """
        innovation = y - self._dot(self.c, x)
        x = x + self.l[:, None] * innovation[None, :]
        u = self._dot(self.f, x)
        u = np.where(-paper.DV_MAX > u, -paper.DV_MAX, u)
        u = np.where(paper.DV_MAX < u, paper.DV_MAX, u)
        x_next = np.stack([self._dot(self.a[i], x) + self.b[i] * u for i in range(x.shape[0])])
        return u, x_next

    def initial_state(self, y: np.ndarray, order: int, c0: float) -> np.ndarray:
        """At rest on a straight, ``y`` (n,) off the reference: the offset in the model's
        first state and in the delay line (as :class:`~amr_gym.baselines.lqg.LQGController`).
        """
        x = np.zeros((self.a.shape[0], y.shape[0]))
        x[0] = y / c0
        x[order + 1 :] = y[None, :]
        return x


def _check_observations(centroids: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(centroids)):
        bad = centroids[~np.isfinite(centroids)][:3].tolist()
        raise ValueError(f"observation must be finite, got {bad}")
    return centroids


class LQGDelayController:
    """The delay-aware LQG (module doc): per step a measurement update with the observed
    centroid, ``dV = -k x_hat + d_hat`` clipped to ``+-DV_MAX``, and a time update with
    the clipped dV, on a model whose latency is ``design_latency`` frames.

    Args:
        design_latency: frames of latency the predictor assumes (the nominal robot's
            kinematic linearisation otherwise).
        weights: the design weights (None: :data:`DELAY_WEIGHTS`).
        reference: desired centroid, pixels.
        model: a plant model to design on instead (its own latency is used; then
            ``design_latency`` must be None).
    """

    name = "LQG-delay"

    def __init__(
        self,
        design_latency: int | None = DESIGN_LATENCY_FRAMES,
        weights: LQGWeights | None = None,
        reference: float = paper.REFERENCE_PX,
        model: LinearModel | None = None,
    ) -> None:
        if model is None:
            model = delay_model(DESIGN_LATENCY_FRAMES if design_latency is None else design_latency)
        elif design_latency is not None:
            raise ValueError("give either design_latency or model, not both")
        if weights is not None and not isinstance(weights, LQGWeights):
            raise TypeError(f"weights must be an LQGWeights, got {type(weights).__name__}")
        if not math.isfinite(reference):
            raise ValueError(f"reference must be finite, got {reference!r}")
        self.design = design_lqg(model, weights or DELAY_WEIGHTS)
        self.kernel = Kernel.of(self.design)
        self.reference = float(reference)
        self.reset()

    def reset(self) -> None:
        """Forget the estimate; the first observation initialises it."""
        self._x = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid."""
        centroid = np.asarray(obs, dtype=np.float64).reshape(-1)[:1]
        y = _check_observations(centroid) - self.reference
        m = self.design.model
        if self._x is None:
            self._x = self.kernel.initial_state(y, m.order, float(m.c[0]))
        u, self._x = self.kernel.step(self._x, y)
        return u.astype(np.float32)


class BatchLQGDelay:
    """:class:`LQGDelayController` for a batch (:mod:`amr_gym.baselines.batched`): the
    same :class:`Kernel` on state columns, one per episode.
    """

    def __init__(self, scalar: LQGDelayController) -> None:
        self.design, self.kernel = scalar.design, scalar.kernel
        self.reference, self.name = scalar.reference, scalar.name
        self.reset(0)

    def reset(self, n: int) -> None:
        """Forget the estimates of ``n`` episodes."""
        self._x = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each observed centroid, shape (n, 1)."""
        centroids = np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)[:, 0]
        y = _check_observations(centroids) - self.reference
        m = self.design.model
        if self._x is None:
            self._x = self.kernel.initial_state(y, m.order, float(m.c[0]))
        u, self._x = self.kernel.step(self._x, y)
        return u.astype(np.float32)[:, None]
