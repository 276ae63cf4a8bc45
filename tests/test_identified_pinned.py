"""The identified plant's ZOH matrices at Ts are pinned (``plants/identified.py``): they
are scipy's to rounding, and AMRTrack-v0's identified rollouts are the same under every
OpenBLAS kernel (the matrix exponential's last bits are not: Haswell, Zen and Sandybridge
kernels give other bits than SkylakeX's, and before the pin the rollout digest followed
the CPU)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amr_gym import paper
from amr_gym.plants.identified import IdentifiedPlant, identified_state_space, zoh_state_space

TESTS = Path(__file__).resolve().parent


def test_the_pinned_matrices_are_scipys_to_rounding():
    pinned, fresh = identified_state_space(), zoh_state_space(paper.TS)
    for p, f in zip(pinned, fresh, strict=True):
        assert p.shape == f.shape and p.dtype == f.dtype == np.float64
        np.testing.assert_allclose(p, f, rtol=1e-14, atol=0.0)
    assert pinned[2].tolist() == [1.0, 0.0]


def test_the_pinned_matrices_are_the_paper_poles_and_gain():
    """Independent of scipy: the eigenvalues of A are exp(p Ts) for the roots p of G_ol's
    denominator, and the DC path C (I - A)^-1 B equals G_ol(0) = b0 / a0."""
    a, b, c = identified_state_space()
    poles = np.sort(np.roots(paper.G_OL_DEN).real)
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(a).real), np.exp(poles * paper.TS), rtol=1e-13
    )
    (b0,) = paper.G_OL_NUM
    dc = c @ np.linalg.solve(np.eye(2) - a, b)
    assert dc == pytest.approx(b0 / paper.G_OL_DEN[2], rel=1e-12)


def test_another_sampling_time_is_computed_afresh():
    a, b, _ = identified_state_space(paper.TS / 2)
    a2, b2, _ = zoh_state_space(paper.TS / 2)
    assert np.array_equal(a, a2) and np.array_equal(b, b2)
    assert IdentifiedPlant(ts=paper.TS / 2).a.tolist() == a.tolist()


@pytest.mark.parametrize("ts", [0.0, -0.05, float("nan"), float("inf"), "0.05", True])
def test_a_bad_sampling_time_is_refused(ts):
    with pytest.raises(ValueError, match="sampling time must be a finite number > 0 s"):
        zoh_state_space(ts)


def _avx2() -> bool:
    if platform.machine() != "x86_64" or not Path("/proc/cpuinfo").is_file():
        return False
    return " avx2" in Path("/proc/cpuinfo").read_text(encoding="utf-8")


@pytest.mark.skipif(not _avx2(), reason="OpenBLAS's x86-64 kernels need an AVX2 CPU")
def test_identified_rollouts_do_not_depend_on_the_blas_kernel():
    """The v0 identified rollout of ``test_reproducible`` under two OpenBLAS kernels every
    AVX2 CPU runs (Haswell, Sandybridge), each in its own process: both digests are the
    recorded one."""
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "from test_reproducible import ROLLOUTS, rollout_digest;"
        "print(rollout_digest(ROLLOUTS['identified-oval']))"
    )
    recorded = json.loads((TESTS / "data" / "v0_digests.json").read_text())["digests"]
    for kernel in ("Haswell", "Sandybridge"):
        env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
        out = subprocess.run(
            [sys.executable, "-c", code, str(TESTS)],
            env=env, capture_output=True, text=True, timeout=300, check=True,
        )  # fmt: skip
        assert out.stdout.strip() == recorded["identified-oval"], kernel
