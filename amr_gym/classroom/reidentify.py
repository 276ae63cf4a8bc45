"""The ``reidentify_noise`` assignment: a hidden robot, its logged experiment, its truth.

Which hidden robot, and why. The assignment is the paper's Sec. III with camera noise on:
the P loop ``K = K_P`` with a random binary reference, an ARMAX fit of the closed loop,
``G_ol`` from it. Its truth must be a model of the paper's structure, exactly known, and
not the paper's own ``G_ol`` (else handing back ``amr_gym.paper.G_OL`` passes). So the
hidden robot is the paper's ``G_ol(s) = b0 / (a2 (s - p1)(s - p2))`` with its gain scaled
by ``kg`` (the robot's turn gain times the camera's pixels per metre: wheel base, motor
gain, camera mount) and both poles by ``kw`` (the robot's speed and look-ahead), each drawn
from the secret within :data:`GAIN_RANGE` / :data:`POLE_RANGE`. Draws are rejected (the
next one is taken, deterministically) unless the gain is at least :data:`MIN_GAIN_DB` off
the paper's (so that the paper's model fails by a margin) and the sampled P loop is
stable with room (:data:`MAX_LOOP_POLE`). The experiment is this linear plant under ZOH
in the P loop (what ``plant="identified"`` does on a straight road), simulated here, in
the grader's process, with the camera's 1 px noise; the student gets only its log.

Not the kinematic plant with perturbed parameters (whose truth
:func:`amr_gym.workflow.calibration.kinematic_tf` gives): its two frames of latency make
the ARMAX fit of ``amr_gym.workflow.identification`` with ``delay=2`` take minutes and,
with 1 px of noise, put spurious poles on the negative real axis (measured while
building this grader); the assignment would grade the estimator's numerics, not the
student. :func:`hidden_plant` is where to switch once that pipeline is robust.

Criterion: the student's ``G_ol(jw)`` against the truth over :data:`BAND` (the lead
loop's crossover region): worst magnitude and phase errors within
:attr:`~amr_gym.classroom.criteria.Criteria.max_model_db` / ``max_model_deg``. The
project's reference pipeline (:func:`amr_gym.workflow.identification.identify`) runs on
the same log, here, and its errors are reported beside the student's.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import control as ct
import numpy as np

from amr_gym import paper
from amr_gym.classroom import secret as hidden
from amr_gym.workflow import identification as idn

#: Frequencies of the criterion, rad/s (around the lead loop's crossover, 3-4 rad/s).
BAND = np.linspace(1.0, 8.0, 50)
#: Range of the hidden gain factor ``kg`` and pole factor ``kw``.
GAIN_RANGE: tuple[float, float] = (0.6, 1.6)
POLE_RANGE: tuple[float, float] = (0.8, 1.25)
#: Smallest |gain change| of a hidden robot, dB (twice the default tolerance).
MIN_GAIN_DB = 3.0
#: Largest |pole| of the sampled P loop around an accepted hidden robot.
MAX_LOOP_POLE = 0.998
#: Samples of the logged experiment (60 s at Ts; the fit is within 0.1 dB on it).
EXPERIMENT_STEPS = 1200
#: The camera noise of the experiment, pixels (the protocol's).
NOISE_PX = 1.0
#: The practice robot's factors (no secret): a fixed, public one.
PRACTICE_FACTORS: tuple[float, float] = (1.3, 0.9)


@dataclass(frozen=True)
class HiddenPlant:
    """The hidden robot of the assignment: ``kg`` and ``kw`` and the log seed."""

    gain_factor: float
    pole_factor: float
    seed: int

    def transfer_function(self) -> ct.TransferFunction:
        """Its true ``G_ol(s)``."""
        (b0,) = paper.G_OL_NUM
        a2 = paper.G_OL_DEN[0]
        poles = np.roots(paper.G_OL_DEN) * self.pole_factor
        return ct.tf([b0 * self.gain_factor], list(a2 * np.real(np.poly(poles))))


def _loop_pole(g: ct.TransferFunction) -> float:
    loop = ct.feedback(paper.K_P * ct.c2d(g, paper.TS, "zoh"), 1)
    return float(np.max(np.abs(loop.poles())))


def hidden_plant(secret: hidden.Secret | None) -> HiddenPlant:
    """The hidden robot (see the module doc); without a secret, the practice one."""
    if secret is None:
        return HiddenPlant(*PRACTICE_FACTORS, seed=7)
    for attempt in range(1000):
        gen = hidden.rng(secret, f"reidentify_noise/robot/{attempt}")
        kg = float(gen.uniform(*GAIN_RANGE))
        kw = float(gen.uniform(*POLE_RANGE))
        plant = HiddenPlant(kg, kw, int(gen.integers(2**31)))
        if (
            abs(20 * math.log10(kg)) >= MIN_GAIN_DB
            and _loop_pole(plant.transfer_function()) < MAX_LOOP_POLE
        ):
            return plant
    raise RuntimeError("no acceptable hidden robot in 1000 draws (check the ranges)")


def run_experiment(plant: HiddenPlant) -> idn.ExperimentData:
    """The logged P-loop experiment on ``plant`` (module doc), with camera noise."""
    sys = ct.tf2ss(ct.c2d(plant.transfer_function(), paper.TS, "zoh"))
    a, b, c = np.asarray(sys.A), np.asarray(sys.B)[:, 0], np.asarray(sys.C)[0]
    gen = np.random.default_rng(plant.seed)
    r = idn.prbs(
        EXPERIMENT_STEPS, dwell=idn.PRBS_DWELL_SAMPLES, amplitude=idn.PRBS_AMPLITUDE_PX, rng=gen
    )
    noise = gen.normal(0.0, NOISE_PX, EXPERIMENT_STEPS)
    x = np.zeros(a.shape[0])
    refs, ys, dvs = [], [], []
    for k in range(EXPERIMENT_STEPS):
        y = float(c @ x) + noise[k]
        measured = min(max(paper.REFERENCE_PX + y, 0.0), float(paper.IMAGE_WIDTH_PX))
        dv = min(max(paper.K_P * r[k] - paper.K_P * (measured - paper.REFERENCE_PX), -3.5), 3.5)
        refs.append(paper.REFERENCE_PX + r[k])
        ys.append(measured)
        dvs.append(dv)
        x = a @ x + b * dv
    return idn.ExperimentData(
        np.asarray(refs), np.asarray(ys), np.asarray(dvs), "hidden", "straight", paper.K_P
    )


def model_errors(g: ct.TransferFunction, truth: ct.TransferFunction) -> tuple[float, float]:
    """Worst |dB| and |deg| errors of ``g`` against ``truth`` over :data:`BAND`."""
    mag, ph = idn.frequency_mismatch(g, truth, BAND)
    if not (np.all(np.isfinite(mag)) and np.all(np.isfinite(ph))):
        return math.inf, math.inf
    return float(np.max(np.abs(mag))), float(np.max(np.abs(ph)))


@functools.lru_cache(maxsize=4)
def reference(plant: HiddenPlant) -> tuple[idn.ExperimentData, float, float]:
    """The log, and the reference pipeline's errors on it (cached per hidden robot)."""
    data = run_experiment(plant)
    g = idn.identify(data).g_ol
    return (data, *model_errors(g, plant.transfer_function()))


def as_model(answer: dict) -> ct.TransferFunction:
    """The student's ``{"num", "den"}`` as a transfer function; ValueError if invalid."""
    num = np.asarray(answer.get("num"), dtype=np.float64).reshape(-1)
    den = np.asarray(answer.get("den"), dtype=np.float64).reshape(-1)
    if num.size == 0 or den.size == 0 or num.size > 20 or den.size > 20:
        raise ValueError(f"num/den of sizes {num.size}/{den.size}: need 1 to 20 coefficients")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError("the model's coefficients are not all finite")
    den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise ValueError("the model's denominator is zero")
    return ct.tf(list(num), list(den))


def data_message(data: idn.ExperimentData) -> dict:
    """The log as the student's process receives it (nothing else crosses the pipe)."""
    return {
        "reference_px": data.reference_px.tolist(),
        "centroid_px": data.centroid_px.tolist(),
        "dv": data.dv.tolist(),
        "plant": data.plant,
        "track": data.track,
        "gain": data.gain,
        "ts": data.ts,
    }
