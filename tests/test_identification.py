"""The identification pipeline of Sec. III: derivation, ZOH inverse, ARMAX by PEM.

References and their sources are stated with each test; tolerances are explicit.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.workflow import identification as idn


def paper_g_ol():
    return ct.tf(list(paper.G_OL_NUM), list(paper.G_OL_DEN))


def true_closed_loop():
    """Independent python-control computation: the P loop around ZOH(G_ol) (the env's
    identified plant), K = 0.0015."""
    return ct.feedback(paper.K_P * ct.c2d(paper_g_ol(), paper.TS, "zoh"), 1)


# --------------------------------------------------------------------------- derivation


def test_derivation_of_printed_g_cl_is_the_closed_form():
    # Source: Sec. III-A, HG_ol = G_cl / (K (1 - G_cl)); with G_cl = n / D this is
    # n / (K (D - n)) = (0.01347 / 0.0015) / (z^2 - 1.969 z + (0.9798 - 0.01347)).
    d = idn.paper_derivation(paper.G_CL_NUM)
    assert_allclose(d["HG_ol"].num[0][0], [0.01347 / 0.0015], rtol=1e-12)
    assert_allclose(d["HG_ol"].den[0][0], [1.0, -1.969, 0.9798 - 0.01347], rtol=1e-12)


def test_open_loop_from_closed_loop_inverts_feedback():
    # Invariant: closing K HG_ol again must give back G_cl (python-control feedback).
    g_cl = true_closed_loop()
    hg = idn.open_loop_from_closed_loop(g_cl, paper.K_P)
    back = ct.minreal(ct.feedback(paper.K_P * hg, 1), verbose=False)
    omega = np.linspace(0.1, 30.0, 40)
    assert_allclose(
        back(np.exp(1j * omega * paper.TS)), g_cl(np.exp(1j * omega * paper.TS)), rtol=1e-9
    )
    # ... and the open loop is the ZOH plant itself.
    zoh = ct.c2d(paper_g_ol(), paper.TS, "zoh")
    assert_allclose(hg.den[0][0], zoh.den[0][0], rtol=1e-9)
    assert_allclose(hg.num[0][0], zoh.num[0][0], rtol=1e-9)


def test_zoh_inverse_recovers_the_paper_plant():
    # Round trip against python-control's c2d: d2c(c2d(G)) = G, to 1e-8 relative.
    g = idn.zoh_inverse(ct.c2d(paper_g_ol(), paper.TS, "zoh"))
    num, den = idn.scaled(g, paper.G_OL_DEN[0])
    assert_allclose(den, paper.G_OL_DEN, rtol=1e-8)
    assert_allclose(num, paper.G_OL_NUM, rtol=1e-8)


def test_zoh_inverse_then_c2d_is_identity_on_a_delayed_model():
    # HG = 8.98 z / (...) is not a ZOH image of a strictly proper G(s) with no zero: the
    # inverse has a zero; c2d of the inverse must give HG back (to 1e-9).
    hg = idn.paper_derivation((paper.G_CL_NUM[0], 0.0))["HG_ol"]
    again = ct.c2d(idn.zoh_inverse(hg), paper.TS, "zoh")
    assert_allclose(again.den[0][0], hg.den[0][0], rtol=1e-9)
    assert_allclose(
        np.trim_zeros(np.round(again.num[0][0], 12), "b"),
        np.trim_zeros(hg.num[0][0], "b"),
        rtol=1e-9,
    )


def test_zoh_inverse_rejects_a_negative_real_pole():
    with pytest.raises(ValueError, match="non-positive real axis"):
        idn.zoh_inverse(ct.tf([1.0], [1.0, 0.5], paper.TS))


def test_paper_g_ol_comes_from_the_delayed_reading_of_g_cl():
    # Source: Sec. III-B. Reading G_cl as MATLAB's 0.01347 z^-1 / (1 - 1.969 z^-1 + 0.9798
    # z^-2) gives HG_ol's denominator z^2 - 1.98247 z + 0.9798; the paper's G_ol(s)
    # sampled by ZOH has z^2 - 1.98212 z + 0.97984. Tolerance 5e-4: half a unit in the
    # last printed digit of 1.969.
    d = idn.paper_derivation((paper.G_CL_NUM[0], 0.0))
    zoh = ct.c2d(paper_g_ol(), paper.TS, "zoh")
    assert_allclose(d["HG_ol"].den[0][0], zoh.den[0][0], atol=5e-4)
    num, den = idn.scaled(d["G_ol"], paper.G_OL_DEN[0])
    # The s^1 coefficient reproduces the paper's 0.0004073 to 0.5 %.
    assert_allclose(den[1], paper.G_OL_DEN[1], rtol=5e-3)
    # The numerator is the paper's 5.446 / 1.5 (as if divided by K = 0.001), to 0.5 %.
    assert_allclose(num[-1] * 1.5, paper.G_OL_NUM[0], rtol=5e-3)


def test_printed_g_cl_does_not_reproduce_the_paper_g_ol():
    # The result, whatever it is (issue 4): the printed G_cl gives poles 0.7545 and
    # -1.4395 (independent: ln of the roots of z^2 - 1.969 z + 0.96633, divided by Ts).
    roots = np.roots([1.0, -1.969, 0.9798 - 0.01347])
    expected = np.sort(np.log(roots).real / paper.TS)
    poles = np.sort(idn.paper_derivation()["G_ol"].poles().real)
    assert_allclose(poles, expected, rtol=1e-9)
    assert not np.allclose(poles, np.sort(paper_g_ol().poles().real), rtol=0.05)


# --------------------------------------------------------------------------- ARMAX


def simulate_armax(a, b, c, n, rng, sigma=0.5):
    """y[t] = -a1 y[t-1] - a2 y[t-2] + b0 u[t-1] + b1 u[t-2] + e[t] + c1 e[t-1] + ..."""
    u = idn.prbs(n, dwell=10, amplitude=5.0, rng=rng)
    e = rng.normal(0.0, sigma, n)
    y = np.zeros(n)
    for t in range(3, n):
        y[t] = (
            -a[1] * y[t - 1]
            - a[2] * y[t - 2]
            + b[0] * u[t - 1]
            + b[1] * u[t - 2]
            + e[t]
            + c[1] * e[t - 1]
        )
    return y, u


def test_fit_armax_recovers_a_known_discrete_model():
    # Known model: the true P loop's G_cl (true_closed_loop) with C = 1 - 0.5 q^-1, noise
    # std 0.2 px, 2000 samples. Tolerances, about 2 standard errors of this experiment
    # (statsmodels' bse, measured once: 1e-3 for A, 2e-2 for C): A within 2e-3, C within
    # 0.05. B's two coefficients trade off against each other (the binary input is mostly
    # constant between samples), so B is checked through its sum (the DC gain) within 3 %
    # and the magnitude response over 0.5-10 rad/s within 1 dB.
    g = true_closed_loop()
    a = g.den[0][0] / g.den[0][0][0]
    b = g.num[0][0] / g.den[0][0][0]
    c = np.array([1.0, -0.5])
    y, u = simulate_armax(a, b, c, 2000, np.random.default_rng(0), sigma=0.2)
    m = idn.fit_armax(y, u, na=2, nb=2, nc=1, nk=1)
    assert_allclose(m.a, a, atol=2e-3)
    assert_allclose(m.c, c, atol=0.05)
    assert_allclose(np.sum(m.b), np.sum(b), rtol=0.03)
    mag, _ = idn.frequency_mismatch(m.transfer_function(), g, np.linspace(0.5, 10.0, 40))
    assert np.max(np.abs(mag)) < 1.0
    assert m.transfer_function().dt == paper.TS


def test_fit_armax_validates_its_arguments():
    with pytest.raises(ValueError, match="equal length"):
        idn.fit_armax(np.zeros(100), np.zeros(99))
    with pytest.raises(ValueError, match="too few"):
        idn.fit_armax(np.zeros(20), np.zeros(20))


def test_prbs_is_binary_held_and_seeded():
    x = idn.prbs(1000, dwell=10, amplitude=5.0, rng=np.random.default_rng(3))
    assert set(np.unique(x)) == {-5.0, 5.0}
    blocks = x.reshape(100, 10)
    assert np.all(blocks == blocks[:, :1])
    assert_allclose(x, idn.prbs(1000, dwell=10, amplitude=5.0, rng=np.random.default_rng(3)))


def test_fit_percent_bounds():
    y = np.sin(np.linspace(0, 10, 200))
    assert idn.fit_percent(y, y) == 100.0
    assert_allclose(idn.fit_percent(y, np.full_like(y, y.mean())), 0.0, atol=1e-12)


# --------------------------------------------------------------------------- pipeline


def test_pipeline_recovers_the_identified_plant_from_the_env():
    # The env's identified plant is ZOH(paper G_ol): on straight track with no noise the
    # pipeline must return it (poles within 0.5 %, closed loop within 1 %).
    data = idn.run_experiment(plant="identified", track="straight", seed=0)
    assert data.completed
    res = idn.identify(data)
    truth = true_closed_loop()
    assert_allclose(res.g_cl.den[0][0], truth.den[0][0], atol=1e-4)
    assert_allclose(res.g_cl.num[0][0], truth.num[0][0], rtol=1e-2)
    assert_allclose(np.sort(res.g_ol.poles().real), np.sort(paper_g_ol().poles().real), rtol=5e-3)
    assert res.fit_percent > 99.0


@pytest.mark.slow
def test_pipeline_with_noise_stays_near_crossover():
    # 1 px camera noise (the protocol's), straight track: the identified G_ol must stay
    # within 1 dB / 5 deg of the truth over 1-8 rad/s (the crossover band).
    data = idn.run_experiment(
        plant="identified", track="straight", seed=1, measurement_noise_px=1.0
    )
    res = idn.identify(data)
    mag, ph = idn.frequency_mismatch(res.g_ol, paper_g_ol(), np.linspace(1.0, 8.0, 30))
    assert np.max(np.abs(mag)) < 1.0
    assert np.max(np.abs(ph)) < 5.0


@pytest.mark.slow
def test_pipeline_with_noise_and_curves_stays_near_crossover():
    # Soft curves (the paper's test portions) and 1 px noise: same band, same tolerance.
    data = idn.run_experiment(plant="identified", seed=1, measurement_noise_px=1.0)
    res = idn.identify(data)
    mag, ph = idn.frequency_mismatch(res.g_ol, paper_g_ol(), np.linspace(1.0, 8.0, 30))
    assert np.max(np.abs(mag)) < 1.0
    assert np.max(np.abs(ph)) < 5.0


def test_pipeline_on_curves_without_noise():
    # The soft-curve track's curvature is an unmodelled step disturbance: prefiltering by
    # 1 - q^-1 (identify's default) keeps the G_ol poles within 5 % of the truth.
    data = idn.run_experiment(plant="identified", seed=0)
    truth = np.sort(paper_g_ol().poles().real)
    assert_allclose(np.sort(idn.identify(data).g_ol.poles().real), truth, rtol=0.05)


@pytest.mark.slow
def test_unfiltered_fit_on_curves_is_biased():
    # Without the prefilter the plain ARMAX fit is off by more than 25 % (measured:
    # poles -1.50 / 1.07 against the truth's -1.18 / 0.78): why identify prefilters.
    data = idn.run_experiment(plant="identified", seed=0)
    truth = np.sort(paper_g_ol().poles().real)
    plain = np.sort(idn.identify(data, difference=False, nc=2).g_ol.poles().real)
    assert np.max(np.abs(plain / truth - 1.0)) > 0.25


def test_identify_refuses_an_experiment_that_lost_the_line():
    data = idn.run_experiment(
        plant="identified", track="straight", seed=0, excitation=np.full(400, 150.0)
    )
    assert not data.completed
    with pytest.raises(ValueError, match="lost the line"):
        idn.identify(data)


# --------------------------------------------------------------------------- latency


def test_split_delay_recovers_the_delay_free_loop_exactly():
    # Synthetic loop K z^-2 H with H = ZOH(G) (python-control), G a damped plant (the P
    # loop around the paper's G_ol with 2 frames of delay is unstable), its closed loop
    # simulated noise-free: the fit with delay=2 gives H back.
    g = ct.tf([5.446], [0.001, 0.004, 0.005])
    h = ct.c2d(g, paper.TS, "zoh")
    delayed = h * ct.tf([1.0], [1.0, 0.0, 0.0], paper.TS)
    g_cl = ct.feedback(paper.K_P * delayed, 1)
    rng = np.random.default_rng(3)
    r = idn.prbs(3000, dwell=10, amplitude=5.0, rng=rng)
    y = idn.simulate(g_cl, r)
    data = idn.ExperimentData(
        paper.REFERENCE_PX + r,
        paper.REFERENCE_PX + y,
        np.zeros_like(r),
        "synthetic",
        "-",
        paper.K_P,
    )
    res = idn.identify(data, delay=2)
    assert res.delay_s == pytest.approx(2 * paper.TS)
    assert res.delay_residual < 1e-6
    assert_allclose(np.sort_complex(res.g_ol.poles()), np.sort_complex(g.poles()), rtol=1e-4)
    with pytest.raises(ValueError, match="delay must be an integer >= 0"):
        idn.identify(data, delay=-1)


def test_kinematic_plant_identifies_as_its_linearisation():
    """The pipeline on the nonlinear simulator (motor pole, 2 frames of latency) against
    the calibration's linearisation, computed from the camera's sensitivities: two
    independent routes to the same frequency response."""
    from amr_gym.plants.base import RobotParameters
    from amr_gym.workflow import calibration as cal

    data = idn.run_experiment(plant="kinematic", track="straight", seed=0)
    res = idn.identify(data, na=3, nb=3, delay=RobotParameters().latency_frames)
    assert res.fit_percent > 99.0
    w = np.linspace(1.0, 8.0, 50)
    linear = cal.response(cal.kinematic_tf(), w, cal.kinematic_delay())
    ratio = np.asarray(res.g_ol(1j * w)).reshape(-1) * np.exp(-1j * w * res.delay_s) / linear
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 1.0
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 2.0
