"""The paper's controllers: the proportional gain and the lead compensator (Sec. IV, V)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from amr_gym import paper


def _centroid(obs: np.ndarray) -> float:
    value = float(np.asarray(obs, dtype=np.float64).reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"observation must be finite, got {value!r}")
    return value


class PController:
    """``dV = K (reference - centroid)`` (Sec. III-B, IV).

    Args:
        K: gain, volts per pixel.
        reference: desired centroid, pixels. May be changed between steps (the
            reference-step experiment of Fig. 12 does).
    """

    name = "P"

    def __init__(self, K: float = paper.K_P, reference: float = paper.REFERENCE_PX) -> None:
        if not math.isfinite(K):
            raise ValueError(f"K must be finite, got {K!r}")
        self.K = float(K)
        self.reference = float(reference)

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid."""
        return np.array([self.K * (self.reference - _centroid(obs))], dtype=np.float32)


def pole_zero_match(
    num: Sequence[float], den: Sequence[float], ts: float
) -> tuple[float, float, float]:
    """Discretise ``(b1 s + b0) / (s + a0)`` by pole-zero matching.

    Zero ``-b0/b1`` and pole ``-a0`` map by ``z = exp(s ts)``; the numerator's factor is
    chosen so that the DC gain is kept. Returns ``(c1, c0, p)`` of
    ``(c1 z - c0) / (z - p)``: for the paper's ``G_c(s)`` they are 4.135, 3.741 and
    0.6065 (Sec. V).
    """
    b1, b0 = num
    d1, a0 = den
    if d1 != 1.0:
        raise ValueError(f"denominator must be monic (s + a0), got {tuple(den)}")
    if b1 == 0.0 or a0 <= 0.0 or b0 <= 0.0:
        raise ValueError(
            f"need a first-order lead/lag with a stable pole and zero, got "
            f"num={tuple(num)}, den={tuple(den)}"
        )
    zero = math.exp(-b0 / b1 * ts)
    pole = math.exp(-a0 * ts)
    dc_continuous = b0 / a0
    c1 = dc_continuous * (1.0 - pole) / (1.0 - zero)
    return c1, c1 * zero, pole


class LeadCompensator:
    """The paper's discrete lead ``G_c(z) = g (c1 z - c0) / (z - p)`` as a difference
    equation on the error ``e = reference - centroid``:
    ``u[k] = p u[k-1] + g (c1 e[k] - c0 e[k-1])``.

    Args:
        gain, c1, c0, p: coefficients; the defaults are the paper's (Sec. V).
        reference: desired centroid, pixels.
    """

    name = "lead"

    def __init__(
        self,
        gain: float = paper.LEAD_GAIN,
        c1: float = paper.LEAD_Z_NUM[0],
        c0: float = -paper.LEAD_Z_NUM[1],
        p: float = -paper.LEAD_Z_DEN[1],
        reference: float = paper.REFERENCE_PX,
    ) -> None:
        for label, value in (("gain", gain), ("c1", c1), ("c0", c0), ("p", p)):
            if not math.isfinite(value):
                raise ValueError(f"{label} must be finite, got {value!r}")
        if abs(p) >= 1.0:
            raise ValueError(f"pole p must lie inside the unit circle, got {p!r}")
        self.gain, self.c1, self.c0, self.p = float(gain), float(c1), float(c0), float(p)
        self.reference = float(reference)
        self.reset()

    @classmethod
    def from_continuous(
        cls,
        gain: float = paper.LEAD_GAIN,
        num: Sequence[float] = paper.LEAD_S_NUM,
        den: Sequence[float] = paper.LEAD_S_DEN,
        ts: float = paper.TS,
        reference: float = paper.REFERENCE_PX,
    ) -> LeadCompensator:
        """Build from ``G_c(s) = gain num(s)/den(s)`` by :func:`pole_zero_match`."""
        c1, c0, p = pole_zero_match(num, den, ts)
        return cls(gain, c1, c0, p, reference)

    def reset(self) -> None:
        """Zero the stored error and output."""
        self._e_prev = 0.0
        self._u_prev = 0.0

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid."""
        e = self.reference - _centroid(obs)
        u = self.p * self._u_prev + self.gain * (self.c1 * e - self.c0 * self._e_prev)
        self._e_prev, self._u_prev = e, u
        return np.array([u], dtype=np.float32)
