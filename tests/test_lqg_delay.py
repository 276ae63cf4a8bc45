"""The delay-aware LQG entry (baselines/lqg_delay.py): its loop against python-control
(poles, margins, stability on the shifted robots where the LQG's is lost), laps on a
training track at total latency 5 where the LQG loses them, the batch twin bit for bit,
and the errors for bad design parameters."""

from dataclasses import asdict, replace

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.baselines import LQGDelayController
from amr_gym.baselines.batched import as_batch
from amr_gym.baselines.loader import load_entry
from amr_gym.baselines.lqg import LQGController, LQGWeights, design_lqg, loop_margins
from amr_gym.baselines.lqg_delay import (
    DESIGN_LATENCY_FRAMES,
    BatchLQGDelay,
    delay_model,
)
from amr_gym.bench.batched import evaluate_batched
from amr_gym.bench.evaluation import evaluate
from amr_gym.bench.protocol import CONDITIONS
from amr_gym.bench.protocol_v2 import V2_TRAIN_TRACKS, family_of
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.ensemble import load_ensemble
from amr_gym.plants.linearisation import kinematic_model

#: A fixed training track (v1 and v2 training split) for the closed-loop runs.
TRACK = "generated-3"
assert TRACK in V2_TRAIN_TRACKS


@pytest.fixture(scope="module")
def controller():
    return LQGDelayController()


def _plant_ss(model):
    plant = control.ss(model.a, model.b[:, None], model.c[None, :], 0.0, model.ts)
    if model.latency_frames:
        plant = plant * control.tf([1.0], [1.0] + [0.0] * model.latency_frames, model.ts)
    return plant


def _closed_loop(design, model):
    ac, bc, cc, dc = design.controller()
    ctrl = control.ss(ac, bc[:, None], cc[None, :], dc, model.ts)
    return control.feedback(_plant_ss(model), ctrl, sign=+1)  # dV = +C y


def _radius(design, model) -> float:
    return float(np.max(np.abs(control.poles(_closed_loop(design, model)))))


def _shifted(latency=2, lag=1.0, speed=1.0) -> RobotParameters:
    """A shifted robot as protocol v2's tier (d) makes it (``_shift_block``)."""
    r = RobotParameters()
    return replace(
        r,
        latency_frames=latency,
        motor_time_constant=r.motor_time_constant * lag,
        nominal_speed=r.nominal_speed * speed,
    )


def test_the_design_is_the_lqg_on_the_longer_delay_model(controller):
    d = controller.design
    assert d.model.latency_frames == DESIGN_LATENCY_FRAMES > RobotParameters().latency_frames
    nominal = kinematic_model()
    assert_allclose(d.model.a, nominal.a)
    assert_allclose(d.model.c, nominal.c)
    # the LQR gain, independently: python-control's dlqr on the rational part
    w = d.weights
    q = np.outer(nominal.c, nominal.c) / w.y_max**2 + 1e-9 * np.eye(nominal.order)
    k_ref, _, _ = control.dlqr(nominal.a, nominal.b[:, None], q, np.array([[1 / w.u_max**2]]))
    assert_allclose(d.k, np.asarray(k_ref).reshape(-1), rtol=1e-7)


def test_closed_loop_poles_match_python_control(controller):
    d = controller.design
    got = np.asarray(control.poles(_closed_loop(d, d.model)), dtype=complex)
    want = d.closed_loop_poles()
    assert got.size == want.size
    # the characteristic polynomials agree (the cluster of poles near 0, the delay line's
    # and the filter's deadbeat ones, splits as eps^(1/multiplicity): compare those there)
    assert_allclose(np.poly(got).real, np.poly(want).real, atol=1e-9)
    assert np.sum(np.abs(got) < 0.05) == np.sum(np.abs(want) < 0.05)
    got = got[np.abs(got) >= 0.05]
    for pole in want[np.abs(want) >= 0.05]:
        i = int(np.argmin(np.abs(got - pole)))
        assert abs(got[i] - pole) < 1e-6
        got = np.delete(got, i)
    assert np.all(np.abs(want) < 1.0)


def _loop_response(design, model, w):
    """The loop broken at the plant's input, ``-C(z) G(z) z^-n``, evaluated from the
    state-space matrices with numpy (not through python-control, which loop_margins uses).
    """
    ac, bc, cc, dc = design.controller()
    out = []
    for z in np.exp(1j * w * model.ts):
        ctrl = cc @ np.linalg.solve(z * np.eye(ac.shape[0]) - ac, bc) + dc
        plant = model.c @ np.linalg.solve(z * np.eye(model.order) - model.a, model.b)
        out.append(-ctrl * plant * z**-model.latency_frames)
    return np.array(out)


def test_margins_on_the_nominal_robot_match_an_independent_computation(controller):
    # The nominal robot (2 frames) is one frame shorter than the design's model.
    d, model = controller.design, kinematic_model()
    m = loop_margins(d, model)
    w = np.logspace(-1.0, np.log10(np.pi / model.ts), 6000)
    resp = _loop_response(d, model, w)
    first = int(np.flatnonzero((np.abs(resp[:-1]) >= 1.0) & (np.abs(resp[1:]) < 1.0))[0])
    assert m["crossover_rad_s"] == pytest.approx(w[first], rel=2e-3)
    pm = 180.0 + np.degrees(np.angle(resp[first]))
    assert m["phase_margin_deg"] == pytest.approx(pm, abs=0.2)
    # the gain interval: stable just inside it, unstable just outside (python-control)
    for k, stable in ((0.97 * m["gain_high"], True), (1.03 * m["gain_high"], False)):
        scaled = replace(model, b=k * model.b)
        assert (_radius(d, scaled) < 1.0) is stable
    # more phase margin than the LQG's at a lower crossover: more delay margin
    lqg = loop_margins(LQGController().design)
    assert m["phase_margin_deg"] > lqg["phase_margin_deg"] + 5.0
    assert m["crossover_rad_s"] < lqg["crossover_rad_s"]
    delay_margin = np.radians(m["phase_margin_deg"]) / m["crossover_rad_s"] / paper.TS
    assert 3.0 < delay_margin < 4.0  # frames the latency may grow by: to 5, not 6


def test_the_delay_margin_ends_between_5_and_6_frames(controller):
    radii = [_radius(controller.design, kinematic_model(_shifted(latency=n))) for n in range(8)]
    assert max(radii[:6]) < 1.0 and min(radii[6:]) > 1.0


@pytest.mark.parametrize(
    "robot",
    [
        _shifted(latency=2),
        _shifted(latency=3),
        _shifted(latency=4),
        _shifted(latency=5),
        _shifted(lag=2.0),
        _shifted(lag=3.0),
        _shifted(lag=4.0),
        _shifted(speed=1.15),
        _shifted(speed=1.3),
        _shifted(speed=1.45),
        _shifted(latency=4, lag=2.0),
    ],
    ids=lambda r: f"lat{r.latency_frames}-tau{r.motor_time_constant:.3f}-v{r.nominal_speed:.2f}",
)
def test_stable_on_the_shifted_robots(controller, robot):
    assert _radius(controller.design, kinematic_model(robot)) < 1.0


def test_stable_on_every_robot_of_the_calibration_ensemble(controller):
    # the randomised conditions' robots (latency 0-2 with the other parameters varied)
    radii = [
        _radius(controller.design, kinematic_model(m.robot, m.camera)) for m in load_ensemble()
    ]
    assert max(radii) < 1.0


def test_the_lqg_is_unstable_where_this_design_is_not():
    # why the entry exists: the LQG's predictor for 2 frames loses total latency 5
    lat5 = kinematic_model(_shifted(latency=5))
    assert _radius(LQGController().design, lat5) > 1.0
    assert _radius(LQGDelayController().design, lat5) < 1.0


def test_with_the_lqg_design_it_is_the_lqg():
    # the same filter and regulator as LQGController (to rounding: the kernel sums in
    # another order)
    ours = LQGDelayController(design_latency=2, weights=LQGWeights())
    lqg = LQGController()
    rng = np.random.default_rng(0)
    for _ in range(300):
        obs = np.array([paper.REFERENCE_PX + 30.0 * rng.standard_normal()])
        assert float(ours.act(obs)[0]) == pytest.approx(float(lqg.act(obs)[0]), abs=1e-5)


def test_laps_nominally_and_at_total_latency_5_where_the_lqg_fails():
    kwargs = dict(CONDITIONS)
    nominal = evaluate_batched(LQGDelayController(), tracks=[TRACK], seeds=(0,), env_kwargs=kwargs)
    assert nominal[0]["completed"]
    kwargs["robot"] = asdict(_shifted(latency=5))
    ours = evaluate_batched(LQGDelayController(), tracks=[TRACK], seeds=(0,), env_kwargs=kwargs)
    lqg = evaluate(LQGController(), tracks=[TRACK], seeds=(0,), env_kwargs=kwargs)
    assert ours[0]["completed"] and not lqg[0]["completed"]


def test_the_lqg_design_in_this_kernel_scores_as_the_lqg():
    # what results/lqg_delay.md runs as its batched LQG column
    twin = LQGDelayController(design_latency=None, model=kinematic_model(), weights=LQGWeights())
    kwargs = {**CONDITIONS, "robot": asdict(_shifted(latency=4))}
    got = evaluate_batched(twin, tracks=[TRACK], seeds=(0,), env_kwargs=kwargs)[0]
    want = evaluate(LQGController(), tracks=[TRACK], seeds=(0,), env_kwargs=kwargs)[0]
    assert got["completed"] == want["completed"] and got["steps"] == want["steps"]
    for key in ("rms_error_px", "rms_dv", "smoothness_dv"):
        assert got[key] == pytest.approx(want[key], rel=1e-5)


def test_batch_twin_is_the_scalar_controller_bit_for_bit():
    kwargs = {**CONDITIONS, "robot": asdict(_shifted(latency=4, lag=2.0)), "max_episode_steps": 400}
    tracks, seeds = [TRACK, "sbend-7"], (0, 1)
    scalar = evaluate(LQGDelayController(), tracks=tracks, seeds=seeds, env_kwargs=kwargs)
    batched = evaluate_batched(LQGDelayController(), tracks=tracks, seeds=seeds, env_kwargs=kwargs)
    assert batched == scalar
    # and action for action on a batch of random observation streams
    scalar, twin = LQGDelayController(), as_batch(LQGDelayController())
    assert isinstance(twin, BatchLQGDelay)
    rng = np.random.default_rng(1)
    obs = paper.REFERENCE_PX + 40.0 * rng.standard_normal((200, 5))
    twin.reset(5)
    got = np.stack([twin.act(o[:, None])[:, 0] for o in obs], axis=1)
    for i in range(5):
        scalar.reset()
        want = [scalar.act(np.array([o]))[0] for o in obs[:, i]]
        np.testing.assert_array_equal(got[i], np.array(want, dtype=np.float32))


def test_output_is_clipped():
    c = LQGDelayController()
    for _ in range(500):
        u = c.act(np.array([0.0], dtype=np.float32))
        assert u.dtype == np.float32 and u.shape == (1,) and abs(float(u[0])) <= paper.DV_MAX
    assert float(u[0]) == pytest.approx(paper.DV_MAX)


def test_registered_as_a_classical_builtin():
    entry = load_entry("LQG-delay")
    assert entry.name == "LQG-delay" and isinstance(entry.controller, LQGDelayController)
    assert family_of("LQG-delay") == "classical"


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"design_latency": -1}, ValueError, "design_latency must be an integer"),
        ({"design_latency": 2.5}, ValueError, "design_latency must be an integer"),
        ({"design_latency": True}, ValueError, "design_latency must be an integer"),
        ({"design_latency": 10**6}, ValueError, "design_latency must be an integer"),
        ({"weights": {"y_max": 2.0}}, TypeError, "weights must be an LQGWeights"),
        ({"reference": float("nan")}, ValueError, "reference must be finite"),
        ({"model": kinematic_model()}, ValueError, "either design_latency or model"),
    ],
)
def test_bad_design_parameters_are_rejected(kwargs, error, match):
    with pytest.raises(error, match=match):
        LQGDelayController(**kwargs)


def test_bad_weights_and_observations_are_rejected():
    with pytest.raises(ValueError, match="q_u must be a positive"):
        LQGDelayController(weights=LQGWeights(q_u=0.0))
    with pytest.raises(ValueError, match="observation must be finite"):
        LQGDelayController().act(np.array([np.inf]))
    twin = as_batch(LQGDelayController())
    twin.reset(2)
    with pytest.raises(ValueError, match="observation must be finite"):
        twin.act(np.array([[160.0], [np.nan]]))


def test_a_model_may_replace_the_delay_model():
    model = delay_model(5)
    c = LQGDelayController(design_latency=None, model=model)
    assert c.design.model is model
    assert_allclose(c.design.k, design_lqg(model, c.design.weights).k)
