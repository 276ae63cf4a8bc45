"""The calibration ensemble: the committed file is what its generator makes, every member
is physically plausible and fits G_ol within the stated band, and the paper's data leave
the parameters the issue names undetermined."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym.plants.ensemble import ENSEMBLE_PATH, ensemble_metadata, load_ensemble
from amr_gym.workflow import calibration as cal
from amr_gym.workflow import ensemble as gen


@pytest.fixture(scope="module")
def data():
    return json.loads(ENSEMBLE_PATH.read_text())


def test_file_states_how_it_was_made(data):
    meta = ensemble_metadata()
    assert meta["command"] == "python -m amr_gym.workflow.ensemble"
    assert "amr-gym" in meta["code_version"]
    assert meta["sobol"] == {"seed": gen.SEED, "m_log2": gen.M_LOG2, "draws": 2**gen.M_LOG2}
    for name, bound in gen.BOUNDS.items():
        assert meta["bounds"][name] == [bound.low, bound.high, bound.reason]
    assert 100 <= len(data["members"]) <= 1000


@pytest.mark.parametrize("position", [0, 1, -1])
def test_regenerating_a_member_reproduces_the_file(data, position):
    stored = data["members"][position]
    points = gen.draws()
    assert_allclose(points[stored["draw"]], stored["values"], rtol=0, atol=0)
    again = gen.solve_member(points[stored["draw"]])
    assert again is not None
    for part in ("robot", "camera", "fit"):
        for key, value in stored[part].items():
            assert_allclose(again[part][key], value, rtol=1e-7, err_msg=f"{part}.{key}")


def test_rejected_draws_stay_rejected(data):
    accepted = {m["draw"] for m in data["members"]}
    rejected = [i for i in range(len(accepted) + 10) if i not in accepted][:2]
    points = gen.draws()
    for index in rejected:
        assert gen.solve_member(points[index]) is None


def test_every_member_fits_g_ol_within_the_stated_band():
    # Recomputed from the camera model by the calibration's own code, not read back.
    for member in load_ensemble():
        q = cal.quality(member.robot, member.camera)
        assert q.crossover_db <= cal.STATED_MAX_DB + 1e-9, member.index
        assert q.crossover_deg <= cal.STATED_MAX_DEG + 1e-9, member.index
        assert_allclose(
            [q.crossover_db, q.crossover_deg], [member.crossover_db, member.crossover_deg]
        )


def test_members_are_physically_plausible():
    for m in load_ensemble():
        r, c = m.robot, m.camera
        values = {
            "wheel_base": r.wheel_base,
            "dead_zone": r.dead_zone,
            "motor_time_constant": r.motor_time_constant,
            "latency_frames": r.latency_frames,
            "height": c.height,
            "mount_x": c.mount_x,
            "focal_px": c.focal_px,
        }
        for name, value in values.items():
            assert gen.BOUNDS[name].low <= value <= gen.BOUNDS[name].high, (m.index, name)
        assert gen.SPEED_RANGE[0] <= r.nominal_speed <= gen.SPEED_RANGE[1]
        assert c.axis_distance <= gen.MAX_AXIS_DISTANCE_M
        c_e, _ = cal.camera_sensitivities(c)
        assert_allclose(r.metres_per_pixel, 1.0 / c_e, rtol=1e-12)


def test_the_data_leave_curve_voltage_undetermined():
    # Issue 11: G_ol pins the loop near crossover, not the wheel base and dead-zone, so
    # the voltage that holds the robot on competition's tight loop spreads widely.
    members = load_ensemble()
    kappa = 1 / 1.75
    dv = np.array([m.robot.curvature_voltage(kappa) for m in members])
    assert dv.max() > 3 * dv.min()
    assert len({m.robot.latency_frames for m in members}) >= 2
    dead_zones = [m.robot.dead_zone for m in members]
    assert min(dead_zones) < 0.3 and max(dead_zones) > 1.0


@pytest.mark.slow
def test_full_regeneration_reproduces_the_file(data):
    again = gen.generate(progress=False)
    assert [m["draw"] for m in again["members"]] == [m["draw"] for m in data["members"]]
    for new, old in zip(again["members"], data["members"], strict=True):
        assert_allclose(new["robot"]["nominal_speed"], old["robot"]["nominal_speed"], rtol=1e-7)
        assert_allclose(new["camera"]["tilt"], old["camera"]["tilt"], rtol=1e-7)
