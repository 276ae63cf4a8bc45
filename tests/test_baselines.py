"""The paper's controllers (Sec. IV, V)."""

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.baselines import Controller, LeadCompensator, PController, pole_zero_match


def test_pole_zero_matching_gives_the_papers_digits():
    """Sec. V: G_c(z) = 0.0015 (4.135 z - 3.741) / (z - 0.6065)."""
    c1, c0, p = pole_zero_match(paper.LEAD_S_NUM, paper.LEAD_S_DEN, paper.TS)
    assert round(c1, 3) == paper.LEAD_Z_NUM[0]
    assert round(c0, 3) == -paper.LEAD_Z_NUM[1]
    assert round(p, 4) == -paper.LEAD_Z_DEN[1]


def test_pole_zero_matching_agrees_with_python_control():
    """Independent computation: control.c2d(method='matched')."""
    gc = control.tf(list(paper.LEAD_S_NUM), list(paper.LEAD_S_DEN))
    gz = control.c2d(gc, paper.TS, method="matched")
    num, den = np.ravel(gz.num[0][0]), np.ravel(gz.den[0][0])
    c1, c0, p = pole_zero_match(paper.LEAD_S_NUM, paper.LEAD_S_DEN, paper.TS)
    assert_allclose([c1, -c0], num / den[0], rtol=1e-9)
    assert_allclose([1.0, -p], den / den[0], rtol=1e-9)


def test_lead_difference_equation_matches_its_transfer_function():
    """The impulse response of u[k] = p u[k-1] + g (c1 e[k] - c0 e[k-1]) is that of
    g (c1 z - c0)/(z - p), computed by python-control."""
    lead = LeadCompensator.from_continuous()
    e = np.zeros(30)
    e[0] = 1.0
    out = []
    for ek in e:
        out.append(lead.act(np.array([lead.reference - ek]))[0])
    tf = control.tf([lead.gain * lead.c1, -lead.gain * lead.c0], [1.0, -lead.p], paper.TS)
    _, expected = control.forced_response(tf, T=np.arange(30) * paper.TS, U=e)
    assert_allclose(out, np.ravel(expected), rtol=1e-5, atol=1e-9)


def test_p_controller_is_negative_feedback_with_the_papers_gain():
    p = PController()
    assert p.K == paper.K_P
    assert_allclose(p.act(np.array([170.0], np.float32)), [-10 * paper.K_P], rtol=1e-6)
    assert p.act(np.array([150.0], np.float32))[0] > 0


def test_controllers_follow_the_protocol_and_reset():
    for ctrl in (PController(), LeadCompensator()):
        assert isinstance(ctrl, Controller)
        first = ctrl.act(np.array([100.0], np.float32))
        ctrl.act(np.array([200.0], np.float32))
        ctrl.reset()
        again = ctrl.act(np.array([100.0], np.float32))
        assert first.dtype == np.float32 and first.shape == (1,)
        assert_allclose(first, again)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"p": 1.5}, "pole p must lie inside the unit circle"),
        ({"gain": float("nan")}, "gain must be finite"),
    ],
)
def test_lead_rejects_bad_coefficients(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LeadCompensator(**kwargs)


def test_controllers_reject_non_finite_observations():
    with pytest.raises(ValueError, match="observation must be finite"):
        PController().act(np.array([np.nan]))
    with pytest.raises(ValueError, match="need a first-order lead/lag"):
        pole_zero_match((5.0, -10.0), (1.0, 10.0), 0.05)
