"""Calibration of the kinematic plant to the paper's G_ol.

Reference values: the paper's G_ol(s) and lead compensator (Sec. III-B, IV), evaluated by
python-control; the stated fit band of :mod:`amr_gym.calibration`.
"""

import control
import numpy as np
from numpy.testing import assert_allclose

from amr_gym import calibration as cal
from amr_gym import experiments, paper
from amr_gym.camera import CameraParameters
from amr_gym.plant import RobotParameters
from baselines.classical import LeadCompensator, PController


def test_lead_crossover_is_where_the_loop_gain_is_one():
    wc = cal.lead_crossover()
    loop = cal.response(cal.lead_tf() * cal.identified_tf(), np.array([wc]))
    assert_allclose(np.abs(loop), 1.0, rtol=1e-6)
    assert 3.0 < wc < 5.0


def test_default_fit_is_within_the_stated_band():
    q = cal.quality()
    assert q.crossover_db <= cal.STATED_MAX_DB
    assert q.crossover_deg <= cal.STATED_MAX_DEG
    # Over the whole band the phase still matches; the magnitude parts below 1 rad/s
    # (G_ol's unstable pole), by less than 9 dB.
    assert q.band_deg <= 3.0
    assert q.band_db <= 9.0


def test_calibration_reproduces_the_defaults():
    result = cal.calibrate()
    robot, camera = RobotParameters(), CameraParameters()
    assert result.chosen.latency_frames == robot.latency_frames
    assert_allclose(result.robot.dead_zone, robot.dead_zone, atol=2e-3)
    assert_allclose(result.robot.motor_time_constant, robot.motor_time_constant, atol=2e-3)
    assert_allclose(result.camera.tilt, camera.tilt, atol=1e-3)
    assert_allclose(result.camera.focal_px, camera.focal_px, rtol=1e-3)
    # The chosen fit is the best one, and its look-ahead is what the camera sees.
    assert result.chosen.cost == min(f.cost for f in result.fits)
    c_e, c_psi = cal.camera_sensitivities(result.camera)
    assert_allclose(c_psi / c_e, result.chosen.lookahead_time * robot.nominal_speed, rtol=1e-4)


def test_linearisation_structure_matches_its_physics():
    """Gain K = turn_gain c_e v, zero at -c_e v / c_psi, motor pole at -1/tau, two
    integrators."""
    robot = RobotParameters()
    c_e, c_psi = cal.camera_sensitivities()
    sys = cal.kinematic_tf(robot)
    assert_allclose(sorted(np.real(sys.poles())), [-1 / robot.motor_time_constant, 0, 0], atol=1e-9)
    assert_allclose(sys.zeros(), [-c_e * robot.nominal_speed / c_psi])
    w = np.array([1e5])
    hf = cal.response(sys, w) * (1j * w) ** 2
    assert_allclose(hf, robot.turn_gain * c_psi / robot.motor_time_constant, rtol=1e-3)


def test_nonlinear_plant_follows_its_linearisation_in_the_step_experiment():
    """The env's reference-step response equals the discrete linear loop's prediction."""
    lead_z = paper.LEAD_GAIN * control.tf(list(paper.LEAD_Z_NUM), list(paper.LEAD_Z_DEN), paper.TS)
    t, centroid, reference, _ = experiments.reference_step(LeadCompensator(), plant="kinematic")
    linear = cal.linear_closed_loop(lead_z, t, reference)
    assert np.max(np.abs(centroid - linear)) < 0.5


def test_step_responses_keep_the_papers_ordering():
    """Fig. 12: the lead is faster, far less oscillatory, with less error late in the
    record than P."""
    *_, p = experiments.reference_step(PController(), plant="kinematic")
    *_, lead = experiments.reference_step(LeadCompensator(), plant="kinematic")
    assert lead.settling_time_s < 0.25 * p.settling_time_s
    assert lead.overshoot_pct < 0.5 * p.overshoot_pct
    assert lead.oscillations < p.oscillations
    assert lead.steady_error_px < p.steady_error_px


def test_report_writes_markdown_and_bode(tmp_path):
    path = cal.write_report(tmp_path, closed_loop=False)
    text = path.read_text()
    assert "worst magnitude error" in text and "(chosen)" in text
    assert (tmp_path / "calibration" / "bode.png").stat().st_size > 10_000
