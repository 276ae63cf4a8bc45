"""The paper's closed-loop identification (Sec. III), in the simulator.

The pipeline, step by step, as the paper describes it:

1. :func:`run_experiment`: the P loop ``dV = K (reference - centroid)`` with
   ``K = K_P = 0.0015`` drives the robot at ``V_nominal`` along straight and softly curved
   track (:func:`identification_track`) while the reference is excited by :func:`prbs`;
   reference and measured centroid are logged at ``Ts``.
2. :func:`fit_armax`: an ARMAX model ``A(q) y = B(q) r(t - nk) + C(q) e`` of the closed
   loop from reference to centroid, by the prediction-error method (Gaussian maximum
   likelihood of the one-step prediction errors, computed by statsmodels' Kalman filter);
   :func:`identify` first prefilters both signals by ``1 - q^-1`` (see there why).
3. :func:`open_loop_from_closed_loop`: ``HG_ol(z) = G_cl(z) / (K (1 - G_cl(z)))``.
4. :func:`zoh_inverse`: the continuous ``G_ol(s)`` whose zero-order-hold sampling is
   ``HG_ol(z)`` (the inverse of ``control.c2d(..., "zoh")``, by a matrix logarithm).

A camera latency of ``n`` frames (the kinematic plant's ``latency_frames``) makes the
loop ``K z^-n H(z)``: :func:`identify` with ``delay=n`` fits the closed loop with ``n``
more poles and ``n`` more samples of input delay, and splits ``HG_ol = z^-n H(z)``
(:func:`split_delay`); ``G_ol(s)`` is then the delay-free ``H``'s continuous equivalent,
with ``exp(-s n Ts)`` beside it (``Identification.delay_s``).

Why statsmodels' ``SARIMAX`` with a twist: with ``exog`` it estimates a *regression with
ARMA errors*, ``y = X beta + u``, ``phi(L) u = theta(L) e``, which is not ARMAX (its input
transfer function would be forced to share the noise's poles). An ARMAX model is
``y_t = -a_1 y_{t-1} - ... + b_0 r_{t-nk} + ... + e_t + c_1 e_{t-1} + ...``: a regression
on lagged outputs and inputs with MA errors. So :func:`fit_armax` passes the lagged outputs
and inputs as ``exog`` with ``order=(0, 0, nc)``; the exact Gaussian likelihood that
statsmodels maximises is then the prediction-error criterion of the ARMAX model
(conditional on the first ``max(na, nb + nk - 1)`` samples). No PEM is written by hand.
The closed loop's output noise has exactly the ARMAX structure: with camera noise ``v``,
``y = G_cl r + (1 - G_cl) v``, i.e. ``A y = B r + (A - B) v`` (so ``C = A - B``), which
is why a least-squares ARX fit is biased on noisy closed-loop data and ARMAX is not.

Sign conventions: polynomials in descending powers (python-control's); deviation
variables ``y = centroid - REFERENCE_PX``, ``r = reference - REFERENCE_PX``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
import scipy.linalg

from amr_gym import paper

#: Default excitation: hold time of the random binary reference, samples (0.5 s).
PRBS_DWELL_SAMPLES = 10
#: Default excitation: amplitude of the random binary reference around 160, pixels. The
#: sampled P loop is lightly damped (|z| = 0.995 at 2.7 rad/s), so +-5 px of reference
#: already swings the centroid by about +-45 px on the identified plant; +-10 px reaches
#: +-90 px and +-20 px loses the line. Small enough to stay in the camera's linear range,
#: large enough to dominate 1-2 px of camera noise.
PRBS_AMPLITUDE_PX = 5.0


# --------------------------------------------------------------------------- experiment


def prbs(n: int, *, dwell: int, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """A random binary signal ``+-amplitude`` that may switch every ``dwell`` samples.

    Its spectrum is that of a PRBS of clock period ``dwell * Ts``: flat to within 3 dB up
    to about ``0.44 / (dwell Ts)`` Hz (for the default 0.5 s: 0.89 Hz = 5.6 rad/s), which
    covers the P loop's resonance (2.7 rad/s) and the lead loop's crossover (3-4 rad/s),
    the band where the model must be right.

    >>> prbs(6, dwell=2, amplitude=1.0, rng=np.random.default_rng(0)).tolist()
    [1.0, 1.0, -1.0, -1.0, -1.0, -1.0]
    """
    if n < 1 or dwell < 1:
        raise ValueError(f"need n >= 1 and dwell >= 1, got n={n!r}, dwell={dwell!r}")
    blocks = -(-n // dwell)
    signs = np.where(rng.random(blocks) < 0.5, -1.0, 1.0)
    return amplitude * np.repeat(signs, dwell)[:n]


def identification_track():
    """An open road of straights and soft curves (radius 20 m), like the paper's test
    portions "linear and soft-curved" (Sec. III-A): 60 m straight, 36 m of left curve,
    45 m straight, 36 m of right curve, 45 m straight (222 m, 193 s at nominal speed).
    """
    from amr_gym.world.geometry import Polyline, Pose, integrate_segments
    from amr_gym.world.track import SAMPLE_SPACING_M, Track

    radius = 20.0
    pieces = [(60.0, 0.0), (36.0, 1 / radius), (45.0, 0.0), (36.0, -1 / radius), (45.0, 0.0)]
    xy, heading, kappa = integrate_segments(
        pieces, start=Pose(0.0, 0.0, 0.0), spacing=SAMPLE_SPACING_M
    )
    centre = Polyline(xy, closed=False, heading=heading, curvature=kappa)
    return Track("identification", centre, start_s=1.0)


@dataclass(frozen=True)
class ExperimentData:
    """Samples of a closed-loop identification run; index k is time ``k Ts``.

    ``centroid_px[k]`` is the measured centroid the controller saw at step k,
    ``reference_px[k]`` the reference it used then, ``dv[k]`` the action it applied.
    """

    reference_px: np.ndarray = field(repr=False)
    centroid_px: np.ndarray = field(repr=False)
    dv: np.ndarray = field(repr=False)
    plant: str
    track: str
    gain: float
    ts: float = paper.TS
    completed: bool = True

    @property
    def t(self) -> np.ndarray:
        """Sample times, seconds."""
        return np.arange(self.reference_px.size) * self.ts

    @property
    def r(self) -> np.ndarray:
        """Reference in deviation variables, pixels."""
        return self.reference_px - paper.REFERENCE_PX

    @property
    def y(self) -> np.ndarray:
        """Measured centroid in deviation variables, pixels."""
        return self.centroid_px - paper.REFERENCE_PX


def run_experiment(
    *,
    plant: str = "identified",
    track=None,
    excitation: np.ndarray | None = None,
    gain: float = paper.K_P,
    seed: int = 0,
    measurement_noise_px: float = 0.0,
    max_steps: int | None = None,
) -> ExperimentData:
    """Drive the P loop in ``AMRTrack-v0`` with ``reference = 160 + excitation[k]``.

    Args:
        plant: the env's ``plant`` (``amr_gym.envs.amr_track.PLANTS``).
        track: a track name or ``Track``; default :func:`identification_track`.
        excitation: reference offsets, pixels, one per step; default a :func:`prbs` of
            ``PRBS_AMPLITUDE_PX`` and ``PRBS_DWELL_SAMPLES`` seeded by ``seed``, as long as
            the episode.
        gain: the proportional gain K, volts per pixel.
        seed: seed of the env's reset (noise) and of the default excitation.
        measurement_noise_px: std of the camera noise.
        max_steps: stop after this many steps (default: the episode's end).
    """
    import gymnasium as gym

    import amr_gym  # noqa: F401  (registers the env)
    from amr_gym.baselines.classical import PController

    track = identification_track() if track is None else track
    env = gym.make(
        "AMRTrack-v0",
        plant=plant,
        track=track,
        measurement_noise_px=measurement_noise_px,
        max_episode_steps=100_000,
    )
    base: Any = env.unwrapped  # the AMRTrackEnv under the wrappers
    horizon = max_steps or int(base.track.lap_length / (base.robot.nominal_speed * paper.TS))
    if excitation is None:
        excitation = prbs(
            horizon + 100,
            dwell=PRBS_DWELL_SAMPLES,
            amplitude=PRBS_AMPLITUDE_PX,
            rng=np.random.default_rng(seed),
        )
    excitation = np.asarray(excitation, dtype=np.float64)
    controller = PController(gain)
    obs, _ = env.reset(seed=seed)
    refs, ys, dvs = [], [], []
    completed = True
    try:
        for k in range(min(excitation.size, max_steps or excitation.size)):
            controller.reference = paper.REFERENCE_PX + excitation[k]
            action = controller.act(obs)
            refs.append(controller.reference)
            ys.append(float(obs[0]))
            obs, _, terminated, truncated, info = env.step(action)
            dvs.append(info["dv"])
            if terminated or truncated:
                # Terminated before the end of the road: the line left the image.
                completed = bool(truncated or info["laps_completed"] >= base.laps)
                break
    finally:
        env.close()
    return ExperimentData(
        np.asarray(refs),
        np.asarray(ys),
        np.asarray(dvs),
        plant,
        base.track.name,
        gain,
        paper.TS,
        completed,
    )


# --------------------------------------------------------------------------- estimation


@dataclass(frozen=True)
class ArmaxModel:
    """``A(q) y(t) = B(q) u(t - nk) + C(q) e(t)``, coefficients in powers of ``q^-1``.

    ``a = (1, a_1, ..., a_na)``, ``b = (b_0, ..., b_{nb-1})``, ``c = (1, c_1, ..., c_nc)``.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    nk: int
    ts: float
    sigma2: float

    def transfer_function(self) -> ct.TransferFunction:
        """``G(z) = z^-nk B(z^-1) / A(z^-1)`` in positive powers of z."""
        n = max(len(self.a) - 1, self.nk + len(self.b) - 1)
        den = np.concatenate([self.a, np.zeros(n - (len(self.a) - 1))])
        num = np.concatenate([np.zeros(self.nk), self.b, np.zeros(n + 1 - self.nk - len(self.b))])
        return ct.tf(np.trim_zeros(num, "f"), den, self.ts)


def _lagged(x: np.ndarray, lags: Sequence[int], start: int) -> np.ndarray:
    return np.column_stack([x[start - lag : x.size - lag] for lag in lags])


def fit_armax(
    y: np.ndarray,
    u: np.ndarray,
    *,
    na: int = 2,
    nb: int = 2,
    nc: int = 2,
    nk: int = 1,
    ts: float = paper.TS,
) -> ArmaxModel:
    """Fit an ARMAX model by the prediction-error method (see the module docstring).

    Args:
        y: output samples (deviation variables).
        u: input samples, same length; ``y[t]`` responds to ``u[t - nk]`` first.
        na: number of A coefficients besides its leading 1.
        nb: number of B coefficients.
        nc: number of C coefficients besides its leading 1.
        nk: input delay, samples (1 for a sampled strictly proper loop).
        ts: sampling time, seconds.
    """
    from statsmodels.tools.sm_exceptions import ConvergenceWarning, EstimationWarning
    from statsmodels.tsa.statespace.sarimax import SARIMAX

    y = np.asarray(y, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if y.shape != u.shape or y.ndim != 1:
        raise ValueError(f"y and u must be 1-D of equal length, got {y.shape} and {u.shape}")
    if na < 0 or nb < 1 or nc < 0 or nk < 0:
        raise ValueError(f"need na >= 0, nb >= 1, nc >= 0, nk >= 0; got {na}, {nb}, {nc}, {nk}")
    start = max(na, nk + nb - 1)
    if y.size - start < 10 * (na + nb + nc + 1):
        raise ValueError(f"{y.size} samples are too few for na={na}, nb={nb}, nc={nc}")
    columns = []
    if na:
        columns.append(-_lagged(y, range(1, na + 1), start))
    columns.append(_lagged(u, range(nk, nk + nb), start))
    exog = np.column_stack(columns)
    # Start from the least-squares ARX estimate (C = 1); the noise variance is
    # concentrated out of the likelihood. Both only speed the optimiser up.
    arx, *_ = np.linalg.lstsq(exog, y[start:], rcond=None)
    model = SARIMAX(y[start:], exog=exog, order=(0, 0, nc), trend="n", concentrate_scale=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        warnings.simplefilter("ignore", EstimationWarning)
        res = model.fit(
            start_params=np.concatenate([arx, np.zeros(nc)]),
            disp=False,
            maxiter=500,
            cov_type="none",
        )
    params = np.asarray(res.params)
    a = np.concatenate([[1.0], params[:na]])
    b = params[na : na + nb]
    c = np.concatenate([[1.0], params[na + nb : na + nb + nc]])
    return ArmaxModel(a, b, c, nk, ts, float(res.scale))


def simulate(g: ct.TransferFunction, u: np.ndarray, y0: float = 0.0) -> np.ndarray:
    """Response of the discrete ``g`` to ``u`` (same length), from rest at ``y0``.

    ``y0`` is added as a constant offset (the loop is at rest there).
    """
    t = np.arange(np.asarray(u).size) * g.dt
    return ct.forced_response(g, t, np.asarray(u, dtype=np.float64)).outputs + y0


def fit_percent(y: np.ndarray, y_model: np.ndarray) -> float:
    """The NRMSE fit of MATLAB's ``compare``: ``100 (1 - |y - y_m| / |y - mean(y)|)``."""
    y, y_model = np.asarray(y, dtype=np.float64), np.asarray(y_model, dtype=np.float64)
    return float(100.0 * (1.0 - np.linalg.norm(y - y_model) / np.linalg.norm(y - y.mean())))


# --------------------------------------------------------------------------- derivation


def open_loop_from_closed_loop(
    g_cl: ct.TransferFunction, gain: float = paper.K_P
) -> ct.TransferFunction:
    """``HG_ol(z) = G_cl(z) / (K (1 - G_cl(z)))`` (Sec. III-A), from ``G_cl = N / D``:
    ``HG_ol = N / (K (D - N))``, with no cancellation.

    >>> g = open_loop_from_closed_loop(ct.tf([0.5], [1.0, 0.0], 1.0), 0.25)
    >>> g.num[0][0].tolist(), g.den[0][0].tolist()
    ([2.0], [1.0, -0.5])
    """
    if not g_cl.isdtime(strict=True):
        raise ValueError("g_cl must be a discrete-time transfer function")
    if gain == 0.0 or not math.isfinite(gain):
        raise ValueError(f"gain must be finite and non-zero, got {gain!r}")
    num = np.asarray(g_cl.num[0][0], dtype=np.float64)
    den = np.asarray(g_cl.den[0][0], dtype=np.float64)
    if num.size > den.size:
        raise ValueError("g_cl must be proper")
    padded = np.concatenate([np.zeros(den.size - num.size), num])
    return ct.tf(num / gain, den - padded, g_cl.dt)


def zoh_inverse(hg: ct.TransferFunction, *, rtol: float = 1e-9) -> ct.TransferFunction:
    """The continuous ``G(s)`` with ``control.c2d(G, Ts, "zoh") == hg``.

    The ZOH maps ``(A, B)`` to ``expm([[A, B], [0, 0]] Ts) = [[Ad, Bd], [0, I]]``; so
    ``[[A, B], [0, 0]] = logm([[Ad, Bd], [0, I]]) / Ts``, which is real (the principal
    logarithm) when no pole of ``hg`` lies on the closed negative real axis. Numerator
    coefficients smaller than ``rtol`` times the largest are dropped.

    Raises:
        ValueError: if a pole of ``hg`` is at ``z <= 0`` (no real continuous equivalent).
    """
    if not hg.isdtime(strict=True):
        raise ValueError("hg must be a discrete-time transfer function")
    poles = hg.poles()
    bad = poles[(np.abs(poles.imag) < 1e-12) & (poles.real <= 0.0)]
    if bad.size:
        raise ValueError(
            f"poles {bad.real.tolist()} on the non-positive real axis have no "
            "continuous-time ZOH equivalent"
        )
    sys = ct.tf2ss(hg)
    n = sys.nstates
    m = np.eye(n + 1)
    m[:n, :n], m[:n, n:] = sys.A, sys.B
    log = scipy.linalg.logm(m) / hg.dt
    cont = ct.ss2tf(ct.ss(log[:n, :n].real, log[:n, n:].real, sys.C, sys.D))
    num = np.asarray(cont.num[0][0], dtype=np.float64)
    num = np.where(np.abs(num) < rtol * np.max(np.abs(num)), 0.0, num)
    return ct.tf(np.trim_zeros(num, "f"), cont.den[0][0])


def scaled(g: ct.TransferFunction, leading: float) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of ``g`` scaled so that the denominator's leading coefficient is
    ``leading`` (the paper writes ``G_ol(s)`` with ``0.001 s^2``).
    """
    num, den = np.asarray(g.num[0][0]), np.asarray(g.den[0][0])
    factor = leading / den[0]
    return num * factor, den * factor


def paper_derivation(num_cl: Sequence[float] = paper.G_CL_NUM) -> dict[str, ct.TransferFunction]:
    """Apply steps 3 and 4 to the paper's ``G_cl(z)`` with the given numerator.

    ``num_cl = G_CL_NUM`` is ``G_cl`` as printed (``0.01347 / (z^2 ...)``);
    ``(G_CL_NUM[0], 0.0)`` reads it as MATLAB's ``0.01347 z^-1 / (1 - 1.969 z^-1 + ...)``,
    i.e. ``0.01347 z / (z^2 ...)``, the ARMAX form with ``nk = 1``.
    """
    g_cl = ct.tf(list(num_cl), list(paper.G_CL_DEN), paper.TS)
    hg = open_loop_from_closed_loop(g_cl, paper.K_P)
    return {"G_cl": g_cl, "HG_ol": hg, "G_ol": zoh_inverse(hg)}


def split_delay(
    armax: ArmaxModel, gain: float, delay: int, na: int
) -> tuple[ct.TransferFunction, float]:
    """The delay-free open loop ``H(z)`` of a closed loop ``K z^-delay H / (1 + K z^-delay
    H)`` fitted as ``armax`` (``na + delay`` poles, input delay ``nk = nk_H + delay``).

    With ``H = q^-nk_H B_H / D_H``: ``A = D_H + K q^-nk B_H`` and ``B = K B_H``, so
    ``A - q^-nk B = D_H``, whose coefficients beyond ``q^-na`` are zero for the true loop;
    the fit's are dropped (their size is returned, relative to the largest kept one: a
    check that the delay was right).
    """
    if delay < 0 or armax.nk <= delay:
        raise ValueError(f"need 0 <= delay < nk = {armax.nk}, got delay={delay!r}")
    n = max(len(armax.a), armax.nk + len(armax.b))
    diff = np.zeros(n)
    diff[: len(armax.a)] = armax.a
    diff[armax.nk : armax.nk + len(armax.b)] -= armax.b
    kept, dropped = diff[: na + 1], diff[na + 1 :]
    residual = float(np.max(np.abs(dropped)) / np.max(np.abs(kept))) if dropped.size else 0.0
    free = ArmaxModel(kept, armax.b / gain, np.ones(1), armax.nk - delay, armax.ts, armax.sigma2)
    return free.transfer_function(), residual


# --------------------------------------------------------------------------- pipeline


@dataclass(frozen=True)
class Identification:
    """Everything the pipeline produced from one experiment.

    ``hg_ol`` is the whole sampled open loop (latency included, as ``z^-n``); ``g_ol`` the
    continuous model of its delay-free part, and ``delay_s`` the latency beside it:
    ``G_ol(s) exp(-s delay_s)``. ``delay_residual``: see :func:`split_delay` (0 without
    latency).
    """

    data: ExperimentData = field(repr=False)
    armax: ArmaxModel
    g_cl: ct.TransferFunction
    hg_ol: ct.TransferFunction
    g_ol: ct.TransferFunction
    fit_percent: float
    delay_s: float = 0.0
    delay_residual: float = 0.0

    def closed_loop_simulation(self) -> np.ndarray:
        """The identified ``G_cl`` driven by the experiment's reference (Fig. 4)."""
        return simulate(self.g_cl, self.data.r) + paper.REFERENCE_PX


def identify(
    data: ExperimentData,
    *,
    na: int = 2,
    nb: int = 2,
    nc: int = 3,
    nk: int = 1,
    delay: int = 0,
    difference: bool = True,
) -> Identification:
    """Steps 2-4 on one experiment: ARMAX ``G_cl``, then ``HG_ol``, then ``G_ol(s)``.

    ``na``, ``nb``, ``nk`` describe the delay-free open loop; ``delay`` is the camera's
    latency in samples (known from the hardware: the kinematic plant's
    ``latency_frames``), fitted as ``delay`` more closed-loop poles and samples of input
    delay (module doc).

    ``difference`` prefilters reference and centroid by ``L(q) = 1 - q^-1`` before the
    fit. The model from reference to centroid is unchanged by a common prefilter, while
    the curvature of the track, a piecewise-constant input disturbance that the ARMAX
    structure cannot represent, becomes a few isolated impulses: on the soft-curve track
    this removes most of the bias (the C polynomial, one order higher, absorbs the
    differenced noise). Set it False for the plain fit.
    """
    if not data.completed:
        raise ValueError(
            f"the experiment on {data.track!r} lost the line: refit on a "
            "completed run (smaller excitation or gain)"
        )
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ValueError(f"delay must be an integer >= 0 (samples), got {delay!r}")
    y, r = (np.diff(data.y), np.diff(data.r)) if difference else (data.y, data.r)
    armax = fit_armax(y, r, na=na + delay, nb=nb, nc=nc + delay, nk=nk + delay, ts=data.ts)
    g_cl = armax.transfer_function()
    hg = open_loop_from_closed_loop(g_cl, data.gain)
    free, residual = split_delay(armax, data.gain, delay, na) if delay else (hg, 0.0)
    g_ol = zoh_inverse(free)
    fit = fit_percent(data.y, simulate(g_cl, data.r))
    return Identification(data, armax, g_cl, hg, g_ol, fit, delay * data.ts, residual)


def frequency_mismatch(
    g: ct.TransferFunction, g_ref: ct.TransferFunction, omega: np.ndarray, delay: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude ratio (dB) and phase difference (degrees, wrapped to (-180, 180]) of
    ``g exp(-s delay)`` with respect to ``g_ref`` at the frequencies ``omega`` (rad/s).
    """
    ratio = _response(g, omega) * np.exp(-1j * omega * delay) / _response(g_ref, omega)
    return 20.0 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio))


def _response(g: ct.TransferFunction, omega: np.ndarray) -> np.ndarray:
    x = 1j * omega if g.isctime() else np.exp(1j * omega * g.dt)
    return np.asarray(g(x)).reshape(-1)
