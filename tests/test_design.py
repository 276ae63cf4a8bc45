"""The controller design of Secs. IV-V with python-control.

Each reference states its source: the paper's section (with the tolerance its printed
digits allow) or an independent computation (closed form, numpy roots, a root finder on
the frequency response).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from amr_gym import paper
from amr_gym.workflow import design

A2, A1, A0 = paper.G_OL_DEN
(B0,) = paper.G_OL_NUM


def continuous_loop():
    return design.paper_lead() * design.paper_plant()


def sampled_loop():
    return design.paper_lead_z() * design.sampled_plant()


# --------------------------------------------------------------------------- P loop


def test_fastest_p_settling_time():
    # Closed form: with complex poles s^2 + (A1/A2) s + (A0 + K B0)/A2 has Re s = -A1/(2 A2)
    # for every K, so t_5% = ln(20) 2 A2 / A1 = 14.71 s. Paper (Sec. IV): 15 s, rounded
    # (tolerance 0.5 s).
    expected = math.log(20.0) * 2.0 * A2 / A1
    result = design.p_loop_settling()
    assert_allclose(result.settling_time_s, expected, rtol=1e-6)
    assert_allclose(result.settling_time_s, paper.P_SETTLING_TIME_S, atol=0.5)
    assert_allclose(np.sort(result.open_loop_poles.real), np.sort(np.roots(paper.G_OL_DEN).real))
    # Stabilising gain: the constant term A0 + K B0 must be positive (closed form).
    assert_allclose(result.stabilising_gain, -A0 / B0, rtol=0.01)


def test_p_loop_at_paper_gain_continuous_and_sampled():
    # Continuous: numpy roots of A2 s^2 + A1 s + A0 + K B0 (independent): -0.204 +- 2.68j.
    poles = np.roots([A2, A1, A0 + paper.K_P * B0])
    assert_allclose(design.settling_time(poles), 14.71, atol=0.01)
    assert_allclose(poles.real, -0.2037, atol=1e-4)
    # Sampled (ZOH of G_ol, python-control feedback): |z| = 0.9949, settling 29.6 s.
    zpoles = ct.feedback(paper.K_P * design.sampled_plant(), 1).poles()
    assert_allclose(np.abs(zpoles), 0.99495, atol=1e-5)
    assert_allclose(design.settling_time(zpoles, paper.TS), 29.56, atol=0.01)


# --------------------------------------------------------------------------- lead


def test_desired_poles_closed_form():
    # sigma = 1 / 0.5 = 2, omega_d = sigma sqrt(1 - 0.49) / 0.7 (Sec. IV specification).
    s = design.desired_poles()
    assert_allclose([s.real, s.imag], [-2.0, 2.0 * math.sqrt(0.51) / 0.7], rtol=1e-12)


def test_lead_design_places_the_target_pole_and_matches_paper_zero_and_pole():
    lead = design.design_lead()
    # Invariant: the closed loop has a pole exactly at the specification's target.
    poles = design.closed_loop_poles(lead.transfer_function())
    assert np.min(np.abs(poles - lead.target)) < 1e-8
    # Paper (Sec. IV): zero at -10/5 = -2 and pole at -10; ours within 2 %.
    assert_allclose(lead.zero, paper.LEAD_S_NUM[1] / paper.LEAD_S_NUM[0], rtol=1e-12)
    assert_allclose(lead.pole, paper.LEAD_S_DEN[1], rtol=0.02)
    # The magnitude condition gives 0.00555, 74 % of the paper's 0.0015 x 5 (the paper's
    # gain is larger; see results/paper/README.md).
    assert_allclose(lead.k, 0.00555, rtol=2e-3)
    assert_allclose(lead.k / (paper.LEAD_GAIN * paper.LEAD_S_NUM[0]), 0.74, atol=0.01)


def test_paper_lead_loop_poles():
    # Independent: numpy roots of the characteristic polynomial
    # (s + 10)(A2 s^2 + A1 s + A0) + 0.0015 B0 (5 s + 10).
    char = np.polyadd(
        np.polymul([1.0, 10.0], paper.G_OL_DEN), paper.LEAD_GAIN * B0 * np.array(paper.LEAD_S_NUM)
    )
    expected = np.sort_complex(np.roots(char))
    assert_allclose(
        np.sort_complex(design.closed_loop_poles(design.paper_lead())), expected, rtol=1e-9
    )
    assert_allclose(
        np.sort_complex(expected), [-3.8847, -3.2613 - 2.8325j, -3.2613 + 2.8325j], atol=1e-4
    )
    assert np.all(expected.real < 0)


# --------------------------------------------------------------------------- margins


def _phase_deg(loop, w):
    x = 1j * w if loop.isctime() else np.exp(1j * w * loop.dt)
    return math.degrees(np.angle(complex(np.asarray(loop(x)).reshape(()))))


def _mag(loop, w):
    x = 1j * w if loop.isctime() else np.exp(1j * w * loop.dt)
    return abs(complex(np.asarray(loop(x)).reshape(())))


def test_continuous_phase_margin():
    # Independent: brentq on |L(j w)| = 1, then 180 + arg L. Paper (Sec. IV): 46.9 deg;
    # tolerance 0.5 deg (ours 47.14: the paper's model coefficients are rounded).
    loop = continuous_loop()
    wgc = brentq(lambda w: _mag(loop, w) - 1.0, 1.0, 10.0)
    pm = 180.0 + _phase_deg(loop, wgc)
    m = design.margins(loop)
    assert_allclose(m.pm_deg, pm, atol=1e-3)
    assert_allclose(m.pm_deg, paper.LEAD_PHASE_MARGIN_DEG, atol=0.5)
    assert math.isinf(m.upper_gm_db)  # no phase crossover above omega = 0


def test_lower_gain_margin_is_the_dc_gain():
    # Closed form: L(0) = 0.0015 (10 / 10) B0 / A0 < 0, a phase crossover at omega = 0;
    # the gain may drop by 1 / |L(0)|: -18.96 dB, for both loops (ZOH keeps DC gain).
    dc = paper.LEAD_GAIN * B0 / A0
    assert dc < 0
    assert_allclose(design.margins(continuous_loop()).lower_gm_db, -20 * math.log10(-dc), atol=1e-6)
    assert_allclose(design.margins(sampled_loop()).lower_gm_db, -20 * math.log10(-dc), atol=0.02)


def test_sampled_margins():
    # Independent: brentq on the phase crossing -180 deg in (5, 30) rad/s and on |L| = 1.
    loop = sampled_loop()
    wpc = brentq(lambda w: _phase_deg(loop, w) % 360.0 - 180.0, 10.0, 25.0)
    gm = -20.0 * math.log10(_mag(loop, wpc))
    wgc = brentq(lambda w: _mag(loop, w) - 1.0, 1.0, 10.0)
    m = design.margins(loop)
    assert_allclose(m.upper_gm_db, gm, atol=1e-3)
    assert_allclose(m.pm_deg, 180.0 + _phase_deg(loop, wgc), atol=1e-3)
    # Values: GM 18.24 dB at 16.68 rad/s, PM 41.0 deg. The paper's 16.7 dB is matched only
    # within 1.6 dB (see results/paper/README.md); 16.68 is the crossover in rad/s.
    assert_allclose(
        [m.upper_gm_db, float(np.max(m.phase_crossovers)), m.pm_deg],
        [18.24, 16.68, 41.02],
        atol=0.01,
    )
    assert_allclose(m.upper_gm_db, paper.LEAD_GAIN_MARGIN_DB, atol=1.6)


@pytest.mark.parametrize("loop", [continuous_loop, sampled_loop], ids=["continuous", "sampled"])
def test_nyquist_encircles_once_counter_clockwise(loop):
    # Nyquist: P = 1 unstable open-loop pole, closed loop stable (Z = 0): N = Z - P = -1.
    assert design.nyquist_encirclements(loop()) == -1


# --------------------------------------------------------------------------- Sec. V


def test_pole_zero_matched_coefficients():
    # Paper (Sec. V): 4.135 z - 3.741 over z - 0.6065; tolerance 5e-4, half a unit in the
    # last printed digit. Independent: python-control's c2d(..., "matched").
    g = design.matched_lead()
    c1, c0 = g.num[0][0] / paper.LEAD_GAIN  # c0 < 0: G_c(z) = 0.0015 (c1 z + c0) / (z - p)
    p = -g.den[0][0][1]
    assert_allclose([c1, c0, p], [*paper.LEAD_Z_NUM, -paper.LEAD_Z_DEN[1]], atol=5e-4)
    ref = ct.c2d(ct.tf(list(paper.LEAD_S_NUM), list(paper.LEAD_S_DEN)), paper.TS, "matched")
    assert_allclose(g.num[0][0] / paper.LEAD_GAIN, ref.num[0][0], rtol=1e-9)
    assert_allclose(g.den[0][0], ref.den[0][0], rtol=1e-9)
    # Closed forms: pole exp(-10 Ts), zero exp(-2 Ts), DC gain 10/10 kept.
    assert_allclose(p, math.exp(-10 * paper.TS), rtol=1e-12)
    assert_allclose(-c0 / c1, math.exp(-2 * paper.TS), rtol=1e-12)
    assert_allclose((c1 + c0) / (1 - p), 1.0, rtol=1e-12)


def test_design_lead_rejects_an_impossible_zero():
    with pytest.raises(ValueError, match="angle condition"):
        design.design_lead(zero=10.0)


# --------------------------------------------------------------------------- report


def test_reproduction_table_covers_every_number_of_the_paper():
    # results/paper/README.md is generated from these numbers; every constant of
    # amr_gym.paper must appear in its "paper" column (identification skipped here).
    from amr_gym.workflow import paper_figures

    numbers = paper_figures.compute_numbers([])
    text = paper_figures.report_markdown(numbers, [])
    for value in (
        "0.05",
        "0.0015",
        "1.5",
        "320 / 160",
        "15",
        "0.5, 0.7",
        "46.9",
        "16.7",
        "4.135",
        "3.741",
        "0.6065",
        "5.446/[0.001, 0.0004073, -0.0009205]",
    ):
        assert f"| {value} |" in text, value
    assert "0.01347" in text and "1.969" in text and "0.9798" in text
    assert_allclose(numbers["margins"]["cont_pm"], 47.14, atol=0.01)
    assert_allclose(
        [numbers["matched"][k] for k in ("c1", "c0", "p")], [4.1347, 3.7412, 0.6065], atol=1e-4
    )


@pytest.mark.slow
def test_paper_figures_command_writes_every_figure(tmp_path):
    # The one command of issue 4: every figure, numbers.json and README.md, non-empty.
    from amr_gym.cli import main

    assert main(["paper-figures", "--out", str(tmp_path), "--plant", "identified"]) == 0
    for fig in ("03", "04", "05", "06", "07", "11", "12"):
        (png,) = tmp_path.glob(f"fig{fig}_*.png")
        assert png.stat().st_size > 10_000
    text = (tmp_path / "README.md").read_text()
    assert "| quantity | paper | ours | difference | explanation |" in text
    assert "| identified | straight |" in text
