"""A strong classical entry: a discrete LQG with a disturbance observer (integral action)
and a predictor through the camera's latency (a Smith predictor in state-space form).

The model it assumes. The kinematic plant's linearisation about straight-line following
(:func:`amr_gym.plants.linearisation.kinematic_model`, the model the calibration fits to
``G_ol``): states ``[e, psi, w]`` (lateral offset, heading error, turn rate), input dV
through the motors' lag, centroid ``y = c_e e + c_psi psi``, measured
``latency_frames = 2`` frames (100 ms) late, for the default
:class:`~amr_gym.plants.base.RobotParameters` and camera. Any other
:class:`~amr_gym.plants.linearisation.LinearModel` may be passed in (e.g. an ensemble
robot's, or the identified ``G_ol`` with no latency: :func:`identified_model`).

Augmented model (what the Kalman filter runs on):

- the curve's voltage ``dV_kappa`` (:meth:`RobotParameters.curvature_voltage`) as an
  input disturbance ``d``, a random walk: the plant sees ``dV - d``. Its estimate is fed
  forward (``dV = -K x + d``), which is the integral action: a constant ``d`` on a
  constant curve leaves no steady error, and the observer's bandwidth (set by ``q_d``)
  is how fast a new curve is learned;
- the latency as ``n`` delay states ``y[k-1] .. y[k-n]`` with the measurement
  ``y[k-n]``: the filter predicts through the known delay, and the LQR acts on the
  estimate of the present state, as a Smith predictor does with a model in parallel.

Weights, with their reasons (:class:`LQGWeights`):

- LQR, ``J = sum (y / y_max)^2 + (u / u_max)^2`` (Bryson's rule) with ``y_max = 9`` px, the
  centroid error we accept, and ``u_max = 1`` V, the dV we are willing to spend on it
  beyond the curve's own voltage. Their ratio sets the state feedback's bandwidth.
- Kalman: measurement noise ``sigma_y = 3`` px (the protocol's noise is 1 px, the
  randomised conditions' up to 3 px; the excess covers the linearisation's error on
  curves); process noise on the input ``q_u = 6e-4`` V^2 per step (0.024 V: dead-zone,
  asymmetry, battery and the fast part of each curve's onset, which the filter then
  carries in the heading and turn-rate states); random walk of ``d``, ``q_d = 1e-7`` V^2
  per step: a slow integral (time constant about 4 s) for the persistent bias only. A
  fast ``d`` (``q_d >= 1e-5``) tracks the training tracks better still (15 px instead of
  19 px) but adds low-frequency phase lag: it loses every shifted robot whose motors
  are 2-3 times slower.

Selection (training tracks only): seeded random searches over the weights (log-uniform,
about 500 designs in three rounds), on ``generated-0 .. generated-7`` with the protocol's
noise, seeds 0 and 1 (shifted: seed 0). Kept: designs that (i) stabilise the
linearisation of every third robot of the calibration ensemble (the randomised
conditions' robots) and (ii) of the nominal robot with 0 to 4 frames of latency (the
predictor assumes 2; the ensemble has 0-2, the jitter adds 1), and that (iii) complete
every training episode under the nominal, randomised and shifted conditions. Chosen:
the lowest mean RMS error over the nominal and randomised runs, then rounded. The
shifted conditions were run on training tracks during this selection, so for this entry
tier (d) is held out in its tracks, not in its conditions. The search was run by a
throw-away script, not committed; ``results/lqg.md`` has the chosen design's numbers.

The design's loop (:func:`loop_margins`, checked in the tests) on the model: phase
margin 37 degrees at 5.8 rad/s, stable for loop gains 0.055x to 2.1x (-25 / +6.5 dB);
the PID's, on the same model, 45 degrees and 0.27x to 1.7x.

Anti-windup: the output is clipped to ``+-DV_MAX`` and the clipped dV is what the filter
is told was applied, so the estimate stays that of the real plant under saturation.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from amr_gym import paper
from amr_gym.baselines.pid import gain_interval
from amr_gym.plants.identified import identified_state_space
from amr_gym.plants.linearisation import LinearModel, kinematic_model


def identified_model(ts: float = paper.TS) -> LinearModel:
    """The paper's ``G_ol`` (states ``[y, dy/dt]``) under ZOH, with no extra latency."""
    a, b, c = identified_state_space(ts)
    return LinearModel(a, b, c, 0, ts, "identified G_ol")


def augment(model: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The filter's model: ``[x, d, y[k-1], .., y[k-n]]`` (module doc). Returns
    ``(A, B, C)`` with ``C`` the row that picks the delayed measurement.
    """
    n, lat = model.order, model.latency_frames
    size = n + 1 + lat
    a = np.zeros((size, size))
    a[:n, :n] = model.a
    a[:n, n] = -model.b  # the plant sees dV - d
    a[n, n] = 1.0  # d: a random walk
    b = np.zeros(size)
    b[:n] = model.b
    c = np.zeros(size)
    if lat == 0:
        c[:n] = model.c
    else:
        a[n + 1, :n] = model.c  # y[k] shifts into the delay line
        for i in range(1, lat):
            a[n + 1 + i, n + i] = 1.0
        c[-1] = 1.0
    return a, b, c


@dataclass(frozen=True)
class LQGWeights:
    """The design's weights (module doc).

    Attributes:
        y_max: acceptable centroid error, px (LQR).
        u_max: acceptable dV beyond the curve's, V (LQR).
        sigma_y: measurement noise std, px (Kalman).
        q_u: input process noise, V^2 per step (Kalman).
        q_d: random-walk variance of the curve voltage, V^2 per step (Kalman).
    """

    y_max: float = 9.0
    u_max: float = 1.0
    sigma_y: float = 3.0
    q_u: float = 6e-4
    q_d: float = 1e-7

    def __post_init__(self) -> None:
        for name in ("y_max", "u_max", "sigma_y", "q_u", "q_d"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class LQGDesign:
    """The gains of :func:`design_lqg` and the matrices they were computed from.

    Attributes:
        model: the plant model.
        weights: the weights.
        a, b, c: the augmented model (:func:`augment`).
        k: LQR gain on the model's states (``dV = -k x + d``).
        p: the Kalman filter's steady prediction covariance (the DARE's solution).
        l: its measurement-update gain, ``P C' / (C P C' + r_y)``.
    """

    model: LinearModel
    weights: LQGWeights
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    k: np.ndarray
    p: np.ndarray
    l: np.ndarray  # noqa: E741 (the estimation literature's name)

    @property
    def feedback(self) -> np.ndarray:
        """The row ``dV = feedback @ x_hat`` on the augmented estimate: ``[-k, 1, 0..]``."""
        row = np.zeros(self.a.shape[0])
        row[: self.model.order] = -self.k
        row[self.model.order] = 1.0
        return row

    def regulator_poles(self) -> np.ndarray:
        """Eigenvalues of ``A - B k`` (the state feedback on the model)."""
        m = self.model
        return np.linalg.eigvals(m.a - np.outer(m.b, self.k))

    def estimator_poles(self) -> np.ndarray:
        """Eigenvalues of the filter's error dynamics ``A (I - l C)``."""
        size = self.a.shape[0]
        return np.linalg.eigvals(self.a @ (np.eye(size) - np.outer(self.l, self.c)))

    def closed_loop_poles(self) -> np.ndarray:
        """The loop's poles with the model as the plant, by the separation principle:
        the regulator's, the estimator's, and the plant's delay line (``n`` at 0).
        """
        delay = np.zeros(self.model.latency_frames)
        return np.concatenate([self.regulator_poles(), self.estimator_poles(), delay])

    def controller(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The linear controller from the measured ``y`` (px) to dV (V), unsaturated, as
        ``(A, B, C, D)``: ``x[k+1] = A x + B y``, ``dV = C x + D y`` (positive feedback:
        the loop is closed by ``y = G dV``).
        """
        size = self.a.shape[0]
        f = self.feedback
        m = np.eye(size) - np.outer(self.l, self.c)
        acl = self.a + np.outer(self.b, f)
        return acl @ m, acl @ self.l, f @ m, float(f @ self.l)


def loop_margins(design: LQGDesign, model: LinearModel | None = None) -> dict[str, float]:
    """Margins of the loop broken at the plant's input, with ``model`` as the plant
    (None: the design's own): the phase margin (degrees) at the gain crossover (rad/s),
    and the range of extra loop gains for which the loop stays stable (a log grid of
    0.01 to 100, 1 % resolution; the plant is a double integrator, so there is a lower
    as well as an upper limit). Uses python-control.
    """
    import control

    model = model or design.model
    ac, bc, cc, dc = design.controller()
    ctrl = control.ss(ac, bc[:, None], cc[None, :], dc, model.ts)
    plant = control.ss(model.a, model.b[:, None], model.c[None, :], 0.0, model.ts)
    if model.latency_frames:
        plant = plant * control.tf([1.0], [1.0] + [0.0] * model.latency_frames, model.ts)
    loop = -ctrl * plant  # negative feedback: the controller's dV = +C y
    # The crossover on a fine grid up to Nyquist (the lowest one, where |L| falls to 1).
    w = np.logspace(-2.0, math.log10(math.pi / model.ts), 20000)
    resp = np.asarray(loop(np.exp(1j * w * model.ts))).reshape(-1)
    crossings = np.flatnonzero((np.abs(resp[:-1]) >= 1.0) & (np.abs(resp[1:]) < 1.0))
    if crossings.size == 0:
        raise ValueError("the loop gain never crosses 1 below the Nyquist frequency")
    wc = float(w[crossings[0]])
    pm = 180.0 + math.degrees(float(np.angle(resp[crossings[0]])))

    def stable(k: float) -> bool:
        return bool(np.max(np.abs(control.poles(control.feedback(k * loop)))) < 1.0)

    low, high = gain_interval(stable, np.logspace(-2.0, 2.0, 921))
    return {
        "phase_margin_deg": float(pm),
        "crossover_rad_s": float(wc),
        "gain_low": low,
        "gain_high": high,
    }


def design_lqg(model: LinearModel | None = None, weights: LQGWeights | None = None) -> LQGDesign:
    """LQR on the model and a steady Kalman filter on its augmentation (module doc).

    Args:
        model: the plant model; None is the default robot's kinematic linearisation.
        weights: the weights; None is :class:`LQGWeights`'s defaults.
    """
    model = model or kinematic_model()
    weights = weights or LQGWeights()
    n = model.order
    q = np.outer(model.c, model.c) / weights.y_max**2 + 1e-9 * np.eye(n)
    r = np.array([[1.0 / weights.u_max**2]])
    b = model.b[:, None]
    s = solve_discrete_are(model.a, b, q, r)
    k = np.linalg.solve(r + b.T @ s @ b, b.T @ s @ model.a)[0]

    a_aug, b_aug, c_aug = augment(model)
    w = np.zeros((a_aug.shape[0], a_aug.shape[0]))
    w[:n, :n] = weights.q_u * np.outer(model.b, model.b)
    w[n, n] = weights.q_d
    w += 1e-12 * np.eye(a_aug.shape[0])  # keeps the DARE well posed on the delay line
    r_y = np.array([[weights.sigma_y**2]])
    p = solve_discrete_are(a_aug.T, c_aug[:, None], w, r_y)
    l_gain = p @ c_aug / (c_aug @ p @ c_aug + weights.sigma_y**2)
    return LQGDesign(model, weights, a_aug, b_aug, c_aug, k, p, l_gain)


class LQGController:
    """The LQG of the module docstring: per step a measurement update with the
    observed centroid, ``dV = -k x_hat + d_hat`` clipped to ``+-DV_MAX``, and a time
    update with the clipped dV.

    Args:
        model: the plant model (None: the default robot's kinematic linearisation).
        weights: the design weights (None: the defaults).
        reference: desired centroid, pixels.
    """

    name = "LQG"

    def __init__(
        self,
        model: LinearModel | None = None,
        weights: LQGWeights | None = None,
        reference: float = paper.REFERENCE_PX,
    ) -> None:
        self.design = design_lqg(model, weights)
        self.reference = float(reference)
        self._f = self.design.feedback
        self.reset()

    def reset(self) -> None:
        """Forget the estimate; the first observation initialises it."""
        self._x: np.ndarray | None = None

    def _initial_state(self, y: float) -> np.ndarray:
        """At rest on a straight, ``y`` off the reference: the offset is put in the
        model's first state (lateral offset or ``y`` itself) and in the delay line.
        """
        m = self.design.model
        x = np.zeros(self.design.a.shape[0])
        x[0] = y / m.c[0]
        x[m.order + 1 :] = y
        return x

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid."""
        centroid = float(np.asarray(obs, dtype=np.float64).reshape(-1)[0])
        if not math.isfinite(centroid):
            raise ValueError(f"observation must be finite, got {centroid!r}")
        y = centroid - self.reference
        d = self.design
        if self._x is None:
            self._x = self._initial_state(y)
        x = self._x + d.l * (y - d.c @ self._x)
        u = min(max(float(self._f @ x), -paper.DV_MAX), paper.DV_MAX)
        self._x = d.a @ x + d.b * u
        return np.array([u], dtype=np.float32)
