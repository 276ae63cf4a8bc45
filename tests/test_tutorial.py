"""The classroom tutorial runs end to end, and what it prints is true."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose

from amr_gym import paper

TUTORIAL = Path(__file__).resolve().parents[1] / "tutorial" / "identify_design_test.py"


def test_tutorial_runs_identify_design_test(capsys):
    module = runpy.run_path(str(TUTORIAL), run_name="tutorial")
    out = module["main"]("identified")
    printed = capsys.readouterr().out
    for step in ("[1]", "[2]", "[3]", "[4]"):
        assert step in printed
    # Step 2 recovers the env's identified plant (the paper's G_ol): poles within 1 %.
    poles = np.sort(out["identification"].g_ol.poles().real)
    assert_allclose(poles, np.sort(np.roots(paper.G_OL_DEN).real), rtol=0.01)
    # Step 3 puts a closed-loop pole at the specification's -2 + 2.04j.
    assert_allclose(out["lead"].target, complex(-2.0, 2.0 * np.sqrt(0.51) / 0.7))
    assert out["margins"].pm_deg > 30.0
    # Step 4 evaluates three controllers with the standard metrics; the paper's lead
    # completes the tiny protocol's held-out tracks (as the paper's lap of Fig. 11).
    assert set(out["results"]) == {"P", "paper lead", "our lead"}
    assert out["results"]["paper lead"]["completed"] == 1.0
