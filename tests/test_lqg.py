"""The LQG entry (baselines/lqg.py): the gains solve their Riccati equations, the loop's
poles are where the design put them, integral action, anti-windup, robustness of the
design to the ensemble's robots and latencies, and a regression run."""

from dataclasses import replace

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import solve_discrete_are

from amr_gym import paper
from amr_gym.baselines.lqg import (
    LQGController,
    LQGWeights,
    augment,
    design_lqg,
    identified_model,
    loop_margins,
)
from amr_gym.baselines.pid import PIDController
from amr_gym.bench.evaluation import evaluate
from amr_gym.bench.protocol import CONDITIONS, TRAIN_TRACKS
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.ensemble import load_ensemble
from amr_gym.plants.identified import IdentifiedPlant
from amr_gym.plants.linearisation import kinematic_model
from amr_gym.workflow import calibration


@pytest.fixture(scope="module")
def design():
    return design_lqg()


def _plant_ss(model):
    plant = control.ss(model.a, model.b[:, None], model.c[None, :], 0.0, model.ts)
    if model.latency_frames:
        plant = plant * control.tf([1.0], [1.0] + [0.0] * model.latency_frames, model.ts)
    return plant


def _closed_loop(design, model):
    ac, bc, cc, dc = design.controller()
    ctrl = control.ss(ac, bc[:, None], cc[None, :], dc, model.ts)
    return control.feedback(_plant_ss(model), ctrl, sign=+1)  # dV = +C y


def test_the_model_is_the_calibrations_linearisation():
    # Independent reference: calibration.discrete_plant (python-control's ZOH of
    # kinematic_tf, times z^-2 for the latency).
    model = kinematic_model()
    ref = calibration.discrete_plant()
    w = np.logspace(-1, 1.5, 30)
    z = np.exp(1j * w * paper.TS)
    got = np.asarray(_plant_ss(model)(z)).reshape(-1)
    assert model.latency_frames == RobotParameters().latency_frames == 2
    assert_allclose(got, np.asarray(ref(z)).reshape(-1), rtol=1e-8)


def test_kalman_covariance_solves_the_dare(design):
    w = design.weights
    n = design.model.order
    q = np.zeros_like(design.a)
    q[:n, :n] = w.q_u * np.outer(design.model.b, design.model.b)
    q[n, n] = w.q_d
    q += 1e-12 * np.eye(q.shape[0])
    p_ref = solve_discrete_are(design.a.T, design.c[:, None], q, np.array([[w.sigma_y**2]]))
    assert_allclose(design.p, p_ref, rtol=1e-8, atol=1e-12)
    # and the Riccati equation itself, written out
    a, c, p = design.a, design.c, design.p
    gain = a @ p @ c / (c @ p @ c + w.sigma_y**2)
    residual = a @ p @ a.T - np.outer(gain, c @ p @ a.T) + q - p
    assert np.max(np.abs(residual)) < 1e-9 * np.max(np.abs(p))
    assert_allclose(design.l, p @ c / (c @ p @ c + w.sigma_y**2), rtol=1e-12)


def test_lqr_gain_matches_python_control(design):
    m, w = design.model, design.weights
    q = np.outer(m.c, m.c) / w.y_max**2 + 1e-9 * np.eye(m.order)
    k_ref, _, _ = control.dlqr(m.a, m.b[:, None], q, np.array([[1.0 / w.u_max**2]]))
    assert_allclose(design.k, np.asarray(k_ref).reshape(-1), rtol=1e-7)


def test_augmented_model_delays_the_output_and_adds_the_disturbance():
    m = kinematic_model()
    a, b, c = augment(m)
    x = np.zeros(a.shape[0])
    x[0] = 1.0  # one metre left: y = c_e
    x[m.order] = 0.2  # a curve voltage
    ys = []
    for _ in range(3):
        ys.append(c @ x)
        x = a @ x + b * 0.2  # dV = d: the model's states do not move
    assert_allclose(ys, [0.0, 0.0, m.c[0]], atol=1e-12)  # two frames late


def test_closed_loop_poles_are_where_the_design_put_them(design):
    got = np.asarray(control.poles(_closed_loop(design, design.model)), dtype=complex)
    want = design.closed_loop_poles()
    assert got.size == want.size
    # match each designed pole to the nearest computed one (double roots split as
    # sqrt(eps), hence 1e-4)
    for pole in want:
        i = int(np.argmin(np.abs(got - pole)))
        assert abs(got[i] - pole) < 1e-4
        got = np.delete(got, i)
    assert np.all(np.abs(want) < 1.0)


def test_margins_of_the_design(design):
    m = loop_margins(design)
    assert m["phase_margin_deg"] > 35.0
    assert m["gain_low"] < 0.1 and m["gain_high"] > 2.0  # at least +6 dB
    assert 3.0 < m["crossover_rad_s"] < 8.0


@pytest.mark.parametrize("latency", [0, 1, 2, 3, 4])
def test_predictor_for_two_frames_is_stable_for_zero_to_four(design, latency):
    # The predictor assumes 2 frames; the ensemble's robots have 0-2 and the jitter adds 1.
    model = kinematic_model(replace(RobotParameters(), latency_frames=latency))
    assert np.max(np.abs(control.poles(_closed_loop(design, model)))) < 1.0


def test_stable_on_every_robot_of_the_calibration_ensemble(design):
    radii = [
        np.max(np.abs(control.poles(_closed_loop(design, kinematic_model(m.robot, m.camera)))))
        for m in load_ensemble()
    ]
    assert max(radii) < 1.0


def _constant_curve_error(controller, curvature, steps=2400):
    """The design's own linear model, ``latency_frames`` late, with the curve voltage as
    a constant input disturbance (closed form: the plant sees ``dV - dV_kappa``).
    """
    m = kinematic_model()
    d = RobotParameters().curvature_voltage(curvature)
    x, ys = np.zeros(m.order), [0.0] * (m.latency_frames + 1)
    for _ in range(steps):
        u = float(controller.act(np.array([paper.REFERENCE_PX + ys[0]]))[0])
        x = m.a @ x + m.b * (u - d)
        ys = ys[1:] + [float(m.c @ x)]
    return ys[-1], d


def test_zero_steady_error_on_a_constant_curve():
    controller = LQGController()
    error, d = _constant_curve_error(controller, 1.0 / 1.75)
    assert abs(error) < 1e-3
    assert controller._x[controller.design.model.order] == pytest.approx(d, rel=1e-3)


def test_zero_steady_error_on_the_identified_plant():
    # The same structure designed on G_ol (no latency), on the identified plant.
    plant, controller = IdentifiedPlant(), LQGController(model=identified_model())
    plant.reset(0.0)
    for _ in range(2400):
        u = float(controller.act(np.array([paper.REFERENCE_PX + plant.output]))[0])
        plant.step(u, 1.0 / 1.75)
    assert abs(plant.output) < 1e-3


def test_output_is_clipped_and_the_estimate_does_not_wind_up():
    # The line stuck at the image's edge: dV saturates. The filter is told the clipped
    # dV, so its curve estimate explains the stuck line with at most what was applied
    # and settles; an integrator fed the unclipped dV would grow for as long as it lasts.
    controller = LQGController()
    d_index = controller.design.model.order
    states = []
    for k in range(4000):
        u = controller.act(np.array([0.0], dtype=np.float32))
        assert u.dtype == np.float32 and u.shape == (1,)
        assert abs(float(u[0])) <= paper.DV_MAX
        assert controller._x[d_index] <= paper.DV_MAX + 1e-9
        if k in (1999, 3999):
            states.append(controller._x.copy())
    assert float(u[0]) == pytest.approx(paper.DV_MAX)
    assert_allclose(states[0], states[1], rtol=1e-6, atol=1e-6)
    assert_allclose(states[1][d_index], paper.DV_MAX, rtol=1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"y_max": 0.0}, "y_max must be a positive"),
        ({"sigma_y": float("nan")}, "sigma_y must be a positive"),
        ({"q_d": -1.0}, "q_d must be a positive"),
    ],
)
def test_bad_weights_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LQGWeights(**kwargs)


def test_non_finite_observation_is_rejected():
    with pytest.raises(ValueError, match="observation must be finite"):
        LQGController().act(np.array([np.nan]))


def test_lqg_beats_pid_on_training_tracks():
    # Regression (LunarLander-heuristic style): fixed seed, protocol noise, the tracks it
    # was tuned on. Measured: 23.5 / 20.7 px against the PID's 25.6 / 23.7 px.
    kwargs = dict(CONDITIONS)
    tracks = TRAIN_TRACKS[:2]
    lqg = evaluate(LQGController(), tracks=tracks, seeds=[0], env_kwargs=kwargs)
    pid = evaluate(PIDController(), tracks=tracks, seeds=[0], env_kwargs=kwargs)
    for a, b in zip(lqg, pid, strict=True):
        assert a["completed"] == 1.0
        assert a["rms_error_px"] < b["rms_error_px"]
        assert a["rms_dv"] < 1.5 * b["rms_dv"]


@pytest.mark.slow
@pytest.mark.parametrize("conditions", ["randomized", "shifted"])
def test_lqg_completes_randomised_and_shifted_robots_on_training_tracks(conditions):
    kwargs = {**CONDITIONS, "conditions": conditions}
    rows = evaluate(LQGController(), tracks=TRAIN_TRACKS[:4], seeds=[0, 1], env_kwargs=kwargs)
    assert sum(r["completed"] for r in rows) >= len(rows) - 1
