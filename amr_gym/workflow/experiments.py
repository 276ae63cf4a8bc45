"""The paper's results as experiments: the P loop's settling time (Sec. IV), P against
lead on the competition track (Sec. V) and the reference step of Fig. 12.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import gymnasium as gym
import numpy as np

from amr_gym import paper
from amr_gym.bench.evaluation import Episode, run_episode
from amr_gym.workflow.design import paper_plant

#: Reference step of the Fig. 12 experiment, pixels, and when it happens, seconds.
STEP_PX = 20.0
STEP_TIME_S = 1.0
#: Length of the step-response record, seconds (long enough for P to settle).
STEP_RECORD_S = 60.0
#: Window after the step, seconds, at whose end the "steady" error is read (Fig. 12's
#: record is about this long).
STEADY_WINDOW_S = (15.0, 20.0)


def p_loop_poles(K: float = paper.K_P) -> np.ndarray:
    """Closed-loop poles of ``K G_ol(s)`` under unit negative feedback (Fig. 5)."""
    return control.feedback(K * paper_plant(), 1).poles()


@dataclass(frozen=True)
class StepMetrics:
    """How a closed loop answers a reference step of ``STEP_PX``.

    Attributes:
        overshoot_pct: peak beyond the final value, percent of the step.
        settling_time_s: last time the response leaves the 5 % band around its final value,
            seconds after the step.
        rise_time_s: time from 10 % to 90 % of the final value, seconds.
        oscillations: crossings of the final value, counted with a hysteresis of 2 % of
            the step (so numerical noise around a settled value does not count).
        steady_error_px: RMS of (reference - centroid) over STEADY_WINDOW_S after the step.
        final_value_px: the centroid's change at the end of the record, pixels.
    """

    overshoot_pct: float
    settling_time_s: float
    rise_time_s: float
    oscillations: int
    steady_error_px: float
    final_value_px: float


def step_metrics(t: np.ndarray, centroid: np.ndarray, reference: np.ndarray) -> StepMetrics:
    """Metrics of a step response sampled at ``t`` (step at ``STEP_TIME_S``)."""
    after = t >= STEP_TIME_S
    tt = t[after] - STEP_TIME_S
    y = centroid[after] - paper.REFERENCE_PX
    step = float(reference[after][0] - paper.REFERENCE_PX)
    final = float(np.mean(y[tt >= tt[-1] - 1.0]))
    dev = y - final
    outside = np.nonzero(np.abs(dev) > 0.05 * abs(step))[0]
    settling = float(tt[outside[-1] + 1]) if outside.size and outside[-1] + 1 < tt.size else 0.0
    overshoot = 100.0 * max(0.0, float(np.max(np.sign(step) * dev))) / abs(step)
    rise_lo = tt[np.argmax(np.sign(step) * y >= 0.1 * abs(final))]
    rise_hi = tt[np.argmax(np.sign(step) * y >= 0.9 * abs(final))]
    crossings, side = 0, -1.0
    for d in np.sign(step) * dev:
        if d * -side > 0.02 * abs(step):
            crossings, side = crossings + 1, -side
    window = (tt >= STEADY_WINDOW_S[0]) & (tt <= STEADY_WINDOW_S[1])
    err = (reference[after] - centroid[after])[window]
    return StepMetrics(
        overshoot_pct=overshoot,
        settling_time_s=settling,
        rise_time_s=float(rise_hi - rise_lo),
        oscillations=crossings,
        steady_error_px=float(np.sqrt(np.mean(err * err))),
        final_value_px=final,
    )


def reference_step(controller, *, plant: str = "identified", name: str = "policy"):
    """Drive the ``straight`` track and step the controller's reference by ``STEP_PX`` at
    ``STEP_TIME_S`` (Fig. 12). Returns (t, centroid, reference, StepMetrics).
    """
    steps = int(round(STEP_RECORD_S / paper.TS))
    env = gym.make("AMRTrack-v0", plant=plant, track="straight", max_episode_steps=steps)
    base_reference = controller.reference
    refs = [base_reference]

    def on_step(k: int, info: dict) -> None:
        if k * paper.TS >= STEP_TIME_S - 1e-9:
            controller.reference = base_reference + STEP_PX
        refs.append(controller.reference)

    try:
        episode = run_episode(controller, env, seed=0, name=name, on_step=on_step)
    finally:
        controller.reference = base_reference
        env.close()
    centroid = episode.centroid_px
    # refs[k] is the reference in force when the action after sample k was computed.
    reference = np.asarray(refs[: centroid.size])
    t = np.arange(centroid.size) * paper.TS
    return t, centroid, reference, step_metrics(t, centroid, reference)


def competition_lap(controller, *, plant: str = "identified", name: str = "policy") -> Episode:
    """One episode of ``controller`` on the ``competition`` track from its start line."""
    env = gym.make("AMRTrack-v0", plant=plant, track="competition")
    try:
        return run_episode(controller, env, seed=0, name=name)
    finally:
        env.close()
