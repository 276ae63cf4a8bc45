"""The honest calibration of results/paper/README.md: the continuous and the sampled P loop's
settling times, and the K at which the paper's G_ol and G_cl agree, recomputed with
scipy (not python-control, which the report uses)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import cont2discrete

from amr_gym import paper
from amr_gym.workflow.paper_report import experiment_gain_fit

PAPER = Path(__file__).resolve().parents[1] / "results" / "paper"


def _zoh():
    num, den, _ = cont2discrete((paper.G_OL_NUM, paper.G_OL_DEN), paper.TS, method="zoh")
    b = np.trim_zeros(np.ravel(num), "f")
    a = np.asarray(den, dtype=float)
    return np.concatenate([np.zeros(len(a) - len(b)), b]), a


def _settling(sigma: float) -> float:
    return math.log(20.0) / sigma


def test_continuous_p_loop_settles_in_14_7_s_and_the_sampled_one_in_29_6_s():
    k = paper.K_P
    den = np.polyadd(paper.G_OL_DEN, k * np.asarray(paper.G_OL_NUM))
    continuous = _settling(float(np.min(-np.roots(den).real)))
    b, a = _zoh()
    z = np.roots(a + k * b)
    sampled = _settling(float(np.min(-np.log(np.abs(z)) / paper.TS)))
    assert continuous == pytest.approx(14.71, abs=0.01)
    assert sampled == pytest.approx(29.56, abs=0.01)
    numbers = json.loads((PAPER / "numbers.json").read_text())["p_loop"]
    assert numbers["cont_settling_s"] == pytest.approx(continuous, rel=1e-6)
    assert numbers["sampled_settling_s"] == pytest.approx(sampled, rel=1e-6)
    readme = (PAPER / "README.md").read_text()
    assert f"The {continuous:.1f} s quoted in the project README" in readme
    assert f"settles (5 %) in {sampled:.1f} s" in readme


def test_the_paper_models_agree_at_k_0_001():
    """Closed loop of K G_ol (ZOH) against G_cl = 0.01347 z / (z^2 - 1.969 z + 0.9798):
    the least-squares K over the coefficients, and a brute-force scan of the frequency
    response."""
    b, a = _zoh()
    target = np.concatenate([[0.0, paper.G_CL_NUM[0], 0.0], np.asarray(paper.G_CL_DEN) - a])
    lhs = np.concatenate([b, b])
    k_coeff = float(lhs @ target / (lhs @ lhs))
    fit = experiment_gain_fit()
    assert k_coeff == pytest.approx(0.00099, abs=5e-6)
    assert fit["coefficients"] == pytest.approx(k_coeff, rel=1e-9)
    w = np.logspace(-1, math.log10(math.pi / paper.TS), 200)
    zz = np.exp(1j * w * paper.TS)
    ref = paper.G_CL_NUM[0] * zz / np.polyval(paper.G_CL_DEN, zz)
    gains = np.linspace(0.0005, 0.002, 1501)
    costs = [
        np.sum(np.abs(k * np.polyval(b, zz) / np.polyval(a + k * b, zz) - ref) ** 2) for k in gains
    ]
    k_scan = gains[int(np.argmin(costs))]
    assert fit["frequency"] == pytest.approx(k_scan, abs=2e-6)
    # every criterion puts the experiment at about 0.001, none near the stated 0.0015
    for key in ("coefficients", "frequency", "step"):
        assert abs(fit[key] - 0.001) < 0.05e-3 and abs(fit[key] - paper.K_P) > 0.4e-3
    readme = (PAPER / "README.md").read_text()
    assert f"best matches G_cl is {fit['coefficients']:.5f}" in readme
    assert "calibration targets, not test tracks" in readme
