"""The paper's results (Sec. IV, V, Fig. 12) on the identified plant."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.baselines import LeadCompensator, PController
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.identified import IdentifiedPlant, identified_state_space
from amr_gym.workflow.design import paper_plant, settling_time
from amr_gym.workflow.experiments import (
    competition_lap,
    p_loop_poles,
    reference_step,
)


def test_p_loop_settles_in_about_15_s():
    """Sec. IV: 'the fastest achievable settling time is 15 seconds' (95 %)."""
    ts = settling_time(p_loop_poles())
    assert_allclose(ts, paper.P_SETTLING_TIME_S, rtol=0.05)


def test_settling_time_agrees_with_a_simulated_step():
    """Independent check of the pole formula: python-control's step_info."""
    import control

    loop = control.feedback(paper.K_P * paper_plant(), 1)
    t = np.linspace(0, 60, 60001)
    info = control.step_info(loop, T=t, SettlingTimeThreshold=0.05)
    assert_allclose(info["SettlingTime"], settling_time(p_loop_poles()), rtol=0.1)


def test_zoh_plant_matches_python_control():
    """The sampled plant's transfer function is control.c2d(G_ol, Ts, 'zoh')."""
    import control

    a, b, c = identified_state_space()
    ss = control.ss(a, b[:, None], c[None, :], 0, paper.TS)
    expected = control.c2d(paper_plant(), paper.TS, "zoh")
    w = np.logspace(-1, 1.5, 20)
    assert_allclose(
        ss.frequency_response(w).complex.ravel(),
        expected.frequency_response(w).complex.ravel(),
        rtol=1e-8,
    )


def test_curvature_voltage_holds_the_robot_on_a_curve():
    """With dV = dV_kappa the plant sees no input: the centroid stays put."""
    robot = RobotParameters()
    plant = IdentifiedPlant(robot)
    kappa = 0.4
    dv = robot.curvature_voltage(kappa)
    assert_allclose(dv, kappa * robot.wheel_base * (paper.V_NOMINAL - robot.dead_zone) / 2)
    for _ in range(100):
        y = plant.step(dv, kappa)
    assert y == 0.0


def test_p_loses_the_line_and_lead_completes_the_competition_lap():
    """Sec. V: P 'was unable to complete a turn'; the lead compensator completes it."""
    p = competition_lap(PController(), name="P").row
    lead = competition_lap(LeadCompensator(), name="lead").row
    assert p["end"] == "line_lost" and p["completion"] < 1.0
    assert lead["end"] == "lap" and lead["completed"] == 1.0
    assert lead["max_error_px"] < paper.IMAGE_WIDTH_PX / 2


@pytest.fixture(scope="module")
def steps():
    return {"P": reference_step(PController())[3], "lead": reference_step(LeadCompensator())[3]}


def test_lead_step_is_faster(steps):
    """Fig. 12: the lead response is 'much faster'."""
    assert steps["lead"].settling_time_s < 0.25 * steps["P"].settling_time_s


def test_lead_step_is_less_oscillatory(steps):
    """Fig. 12: 'far less oscillatory'."""
    assert steps["lead"].overshoot_pct < 0.5 * steps["P"].overshoot_pct
    assert steps["lead"].oscillations < steps["P"].oscillations


def test_lead_step_has_less_steady_error(steps):
    """Fig. 12: 'much less stationary error' at the end of the record."""
    assert steps["lead"].steady_error_px < steps["P"].steady_error_px


def test_both_loops_share_the_dc_gain_of_the_model(steps):
    """Independent computation: closed-loop DC gain K G(0) / (1 + K G(0))."""
    g0 = paper.G_OL_NUM[0] / paper.G_OL_DEN[-1]
    dc = paper.K_P * g0 / (1 + paper.K_P * g0)
    for m in steps.values():
        assert_allclose(m.final_value_px, dc * 20.0, rtol=0.01)
