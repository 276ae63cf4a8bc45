"""The pole-placement PID (baselines/pid.py): design invariants and a regression run."""

import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.baselines import LeadCompensator
from amr_gym.baselines.pid import (
    PIDController,
    desired_poles,
    phase_margin,
    place_pid,
    plant_polynomials,
    stable_gain_range,
)
from amr_gym.bench.evaluation import evaluate
from amr_gym.bench.protocol import CONDITIONS
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.identified import IdentifiedPlant


def test_plant_polynomials_match_python_control_zoh():
    # Independent reference: python-control's ZOH discretisation of the paper's G_ol(s).
    ref = control.c2d(control.tf(paper.G_OL_NUM, paper.G_OL_DEN), paper.TS, method="zoh")
    num, den = plant_polynomials()
    ref_den = np.asarray(ref.den[0][0], dtype=float)
    ref_num = np.asarray(ref.num[0][0], dtype=float) / ref_den[0]
    assert_allclose(den, ref_den / ref_den[0], rtol=1e-9)
    assert_allclose(num, ref_num, rtol=1e-7)


def test_closed_loop_poles_are_where_the_design_put_them():
    pid = PIDController()
    design = pid.design
    plant = control.c2d(control.tf(paper.G_OL_NUM, paper.G_OL_DEN), paper.TS, method="zoh")
    loop = control.feedback(control.tf(design.num, design.den, paper.TS) * plant)
    got = np.sort_complex(np.asarray(control.poles(loop), dtype=complex))
    want = np.sort_complex(np.asarray(design.poles, dtype=complex))
    # The double real pole is sensitive (a double root splits as sqrt(eps)): 1e-5.
    assert_allclose(got, want, atol=1e-5)
    assert np.all(np.abs(got) < 1.0)


def test_desired_poles_map_continuous_poles_by_exp():
    poles = desired_poles(2.5, 0.9, 2.5)
    s = np.log(np.asarray(poles)) / paper.TS
    assert_allclose(sorted(s.real), sorted([-2.25, -2.25, -6.25, -6.25]), atol=1e-9)
    assert_allclose(
        sorted(np.abs(s.imag)), sorted([2.5 * math.sqrt(1 - 0.81)] * 2 + [0, 0]), atol=1e-9
    )


def test_integrator_pole_and_margins():
    design = PIDController().design
    assert_allclose(np.polyval(design.den, 1.0), 0.0, atol=1e-12)  # a pole at z = 1
    assert 0.0 < design.p < 1.0  # stable derivative filter
    lo, hi = stable_gain_range(design.num, design.den)
    assert lo < 0.25 and hi > 6.0  # at least -12 dB / +15.5 dB of gain margin
    assert phase_margin(design.num, design.den) > 40.0


def test_zero_steady_error_on_a_constant_curve():
    # Closed form: with an integrator, a constant input disturbance leaves no error.
    robot = RobotParameters()
    plant, pid, lead = IdentifiedPlant(robot), PIDController(), LeadCompensator()
    curvature = 1.0 / 1.75
    for controller in (pid, lead):
        plant.reset(0.0)
        controller.reset()
        for _ in range(1200):
            u = float(controller.act(np.array([paper.REFERENCE_PX + plant.output]))[0])
            plant.step(u, curvature)
        if controller is pid:
            assert abs(plant.output) < 1e-6
        else:  # the lead keeps the steady error its finite DC gain implies
            assert abs(plant.output) > 10.0


def test_output_is_clipped_and_does_not_wind_up():
    # Saturated for 400 or for 800 steps: the recovery after the error flips is the same,
    # since the stored outputs are the clipped ones.
    recoveries = []
    for saturated_steps in (400, 800):
        pid = PIDController()
        for _ in range(saturated_steps):
            u = pid.act(np.array([0.0], dtype=np.float32))
        assert u.dtype == np.float32 and u.shape == (1,)
        assert float(u[0]) == pytest.approx(paper.V_MAX - paper.V_NOMINAL)
        recoveries.append([float(pid.act(np.array([320.0]))[0]) for _ in range(20)])
    assert_allclose(recoveries[0], recoveries[1], rtol=0, atol=1e-6)
    assert min(recoveries[0]) < 0.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"omega": -1.0}, "omega > 0"),
        ({"zeta": 1.0}, "0 < zeta < 1"),
        ({"alpha": 0.0}, "alpha > 0"),
    ],
)
def test_bad_design_parameters_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PIDController(**kwargs)


def test_place_pid_needs_four_poles():
    with pytest.raises(ValueError, match="exactly 4"):
        place_pid([0.5, 0.5, 0.5])


@pytest.mark.parametrize("plant", ["identified", "kinematic"])
def test_pid_beats_lead_on_the_competition_track(plant):
    # Regression (LunarLander-heuristic style): fixed seed, protocol noise.
    kwargs = {"plant": plant, **CONDITIONS}
    pid = evaluate(PIDController(), tracks=["competition"], seeds=[0], env_kwargs=kwargs)[0]
    lead = evaluate(LeadCompensator(), tracks=["competition"], seeds=[0], env_kwargs=kwargs)[0]
    assert pid["completed"] == 1.0 and lead["completed"] == 1.0
    assert pid["rms_error_px"] < 0.5 * lead["rms_error_px"]
    assert pid["rms_dv"] < 2.0 * lead["rms_dv"]
