"""Calibration of the kinematic plant to the paper's G_ol.

Reference values: the paper's G_ol(s) and lead compensator (Sec. III-B, IV), evaluated by
python-control; the stated fit band of :mod:`amr_gym.workflow.calibration`.
"""

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator, PController
from amr_gym.plants.base import RobotParameters
from amr_gym.workflow import calibration as cal
from amr_gym.workflow import experiments
from amr_gym.world.camera import CameraParameters


def test_lead_crossover_is_where_the_loop_gain_is_one():
    wc = cal.lead_crossover()
    loop = cal.response(cal.lead_tf() * cal.identified_tf(), np.array([wc]))
    assert_allclose(np.abs(loop), 1.0, rtol=1e-6)
    assert 3.0 < wc < 5.0


def test_default_fit_is_within_the_stated_band():
    q = cal.quality()
    assert q.crossover_db <= cal.STATED_MAX_DB
    assert q.crossover_deg <= cal.STATED_MAX_DEG
    # Over the whole band: the magnitudes part below 1 rad/s (G_ol's unstable pole), by
    # less than 10 dB, the phases by less than 15 degrees.
    assert q.band_db <= 10.0
    assert q.band_deg <= 15.0


def test_calibration_reproduces_the_defaults():
    result = cal.calibrate()
    robot, camera = RobotParameters(), CameraParameters()
    # The latency is the hardware's (fixed), and the fit used is the one for it.
    assert result.chosen.latency_frames == robot.latency_frames
    assert result.chosen in result.fits
    assert_allclose(result.robot.nominal_speed, robot.nominal_speed, rtol=1e-4)
    assert_allclose(result.robot.metres_per_pixel, robot.metres_per_pixel, rtol=1e-4)
    assert_allclose(result.robot.motor_time_constant, robot.motor_time_constant, atol=1e-4)
    assert_allclose(result.camera.tilt, camera.tilt, atol=1e-4)
    # The solved robot has the fit's look-ahead and gain (module doc).
    c_e, c_psi = cal.camera_sensitivities(result.camera)
    v = result.robot.nominal_speed
    assert_allclose(c_psi / c_e, result.chosen.lookahead_time * v, rtol=1e-6)
    assert_allclose(result.robot.turn_gain * c_e * v, result.chosen.gain, rtol=1e-6)
    assert_allclose(1.0 / c_e, result.robot.metres_per_pixel, rtol=1e-9)


def test_the_kinematic_plant_asks_the_identified_plants_dv_on_a_curve():
    """Steady state on a circle: turn rate v kappa = turn_gain dV, i.e. the identified
    plant's curvature disturbance."""
    robot = RobotParameters()
    kappa = 0.571
    assert_allclose(
        robot.nominal_speed * kappa / robot.turn_gain, robot.curvature_voltage(kappa), rtol=1e-12
    )


def test_calibration_rejects_what_it_cannot_fit():
    with pytest.raises(ValueError, match="latency_frames must be one of"):
        cal.calibrate(RobotParameters(latency_frames=5))
    # A fisheye's few pixels per metre would need a robot faster than 5 m/s.
    fisheye = CameraParameters(focal_px=120.0, tilt=1.3)
    with pytest.raises(ValueError, match="no nominal speed and tilt"):
        cal.calibrate(camera=fisheye)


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
    from amr_gym.workflow.calibration_report import write_report

    path = write_report(tmp_path, closed_loop=False)
    text = path.read_text()
    assert "worst magnitude error" in text and "(chosen)" in text
    assert (tmp_path / "calibration" / "bode.png").stat().st_size > 10_000
