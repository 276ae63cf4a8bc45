"""The drawn floor's compiled composition and threshold (``_raster_floor._compose``, which
decides most pixels by their base gray alone) against the per-pixel reference
(``floor._threshold_moments``, every pixel through the full expression), on crops built
to put many pixels near the threshold: random paint and flaws, shadows, graded and
clamped light, noise, a segmentation mask."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amr_gym.world import _raster_floor as rf
from amr_gym.world.disturbances import MIN_ILLUMINATION
from amr_gym.world.floor import _EMPTY_F64, _EMPTY_U8, _PASS, _light_bounds, _threshold_moments
from amr_gym.world.painted import FLOOR_GRAY

H, W = 40, 64


def _case(rng: np.random.Generator, clamp_light: bool, segment: bool, flaws: bool):
    """A crop's inputs: the 2x paint and flaw canvases, gains, mask, noise, light."""
    paint = rng.choice(np.array([40, 40, 220, 220, 130, 100, 160], np.uint8), (2 * H, 2 * W))
    flaw = np.zeros((2 * H, 2 * W), np.uint8)
    if flaws:
        flaw = np.where(rng.random((2 * H, 2 * W)) < 0.2, rng.integers(0, 200, (2 * H, 2 * W)), 0)
        flaw = flaw.astype(np.uint8)
    gains = np.ones((H, W))
    grmin, grmax = np.full(H, 1 << 30, np.int64), np.full(H, -1, np.int64)
    for i in range(H):
        if rng.random() < 0.6:  # a shadow over some columns of the row
            a, b = sorted(rng.integers(0, W, 2))
            gains[i, a : b + 1] = rng.uniform(0.3, 1.0, b + 1 - a)
            grmin[i], grmax[i] = a, b
    mask = (rng.random((H, W)) < 0.8).astype(np.uint8)
    field = (rng.standard_normal((H + 16, W + 16)) * 3.0).astype(np.float32)
    if clamp_light:  # light falling through MIN_ILLUMINATION across the crop
        light = (0.02, 0.0, -0.3, 0.0, 0.0, 1.0)
    else:  # graded, depth-dependent light around 1
        light = (0.003, 0.002, 0.9, 0.0, 0.001, 1.0)
    return paint, flaw, gains, grmin, grmax, mask, field, light


def _base(paint: np.ndarray, flaw: np.ndarray) -> np.ndarray:
    """The 1x base gray: 2x2 INTER_AREA of the paint plus the flaws', saturating."""

    def area(a):
        a = a.astype(np.int32)
        return (a[0::2, 0::2] + a[0::2, 1::2] + a[1::2, 0::2] + a[1::2, 1::2] + 2) >> 2

    return np.minimum(area(paint) + area(flaw), 255).astype(np.uint8)


def _compose(case, segment: bool, flaws: bool, certain: float):
    paint, flaw, gains, grmin, grmax, mask, field, light = case
    dimmest, brightest = _light_bounds(light, H, W)
    noise_max = float(np.abs(field).max())
    darkest = (_PASS - noise_max) / brightest
    touched = np.full(2 * H, 0, np.int64), np.full(2 * H, 2 * W - 1, np.int64)
    return rf._compose(
        paint, *touched, flaw, *touched, gains, grmin, grmax, mask, field, *light,
        dimmest < MIN_ILLUMINATION, noise_max, int(math.floor(darkest)),
        FLOOR_GRAY > darkest, flaws, segment, True, H, W, 0, 0, 5, 7, certain,
    )  # fmt: skip


def _reference(case, segment: bool):
    paint, flaw, gains, _, _, mask, field, light = case
    base = _base(paint, flaw)
    dimmest, brightest = _light_bounds(light, H, W)
    noise_max = float(np.abs(field).max())
    return _threshold_moments(
        base, gains, light, dimmest, brightest, field, 5, 7,
        mask if segment else _EMPTY_U8, _PASS, noise_max,
    )  # fmt: skip


@pytest.mark.parametrize("clamp_light", [False, True])
@pytest.mark.parametrize("segment", [False, True])
@pytest.mark.parametrize("flaws", [False, True])
def test_compose_is_the_per_pixel_threshold(clamp_light: bool, segment: bool, flaws: bool):
    rng = np.random.default_rng([clamp_light, segment, flaws])
    for _ in range(20):
        case = _case(rng, clamp_light, segment, flaws)
        got = _compose(case, segment, flaws, rf.CERTAIN)
        assert got == _reference(case, segment)
        assert got[0] > 0


def test_compose_without_gains_is_the_reference_without():
    """No shadow drawn (gains all 1, no column marked): the certain classes decide."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        paint, flaw, _, grmin, grmax, mask, field, light = _case(rng, False, False, True)
        grmin[:], grmax[:] = 1 << 30, -1
        case = (paint, flaw, np.ones((H, W)), grmin, grmax, mask, field, light)
        got = _compose(case, False, True, rf.CERTAIN)
        base = _base(paint, flaw)
        dimmest, brightest = _light_bounds(light, H, W)
        want = _threshold_moments(
            base, _EMPTY_F64, light, dimmest, brightest, field, 5, 7, _EMPTY_U8, _PASS,
            float(np.abs(field).max()),
        )  # fmt: skip
        assert got == want


def test_a_wrong_margin_changes_the_moments():
    """The test can fail: certain bounds drawn too tight (a negative margin: pixels near
    the threshold taken as decided) give other moments on these crops.
    """
    rng = np.random.default_rng(11)
    differ = 0
    for _ in range(20):
        case = _case(rng, False, False, False)
        differ += _compose(case, False, False, -0.1) != _reference(case, False)
    assert differ > 10
