"""The paper's controller design (Sec. IV, V) with python-control.

- :func:`p_loop_settling`: the root locus of ``K G_ol(s)`` (Fig. 5) and the fastest 5 %
  settling time a proportional gain can reach.
- :func:`design_lead`: a lead compensator from the specifications (time constant 0.5 s,
  damping 0.7) by the root-locus procedure documented there.
- :func:`margins`: phase and gain margins of an open loop, with every crossing, for the
  continuous loop and the sampled loop (Fig. 7).
- :func:`matched_lead`: the discretisation by pole-zero matching (Sec. V).

Margins of this open-loop-unstable loop. ``G_ol`` has one pole in the right half plane
(P = 1), so the closed loop is stable iff the Nyquist plot of ``L = G_c G_ol`` encircles
-1 once counter-clockwise (:func:`nyquist_encirclements` returns -1). The loop is then
*conditionally* stable: the gain can be lowered only down to ``1 / |L(0)|`` (``L(0) < 0``,
a phase crossover at omega = 0) and raised up to the next phase crossover, if any. The
gain margin is this interval: a *lower* margin (negative dB) and an *upper* margin; the
paper's "16.7 dB" can only be the upper one. The phase margin keeps its usual meaning
(distance of the phase from -180 deg at the gain crossover) because the encirclement
count is the required one.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import control as ct
import numpy as np

from amr_gym import paper

#: 5 % settling: the envelope ``exp(-sigma t)`` falls to 0.05 at ``t = ln(20) / sigma``.
SETTLING_FACTOR = math.log(1.0 / 0.05)


def paper_plant() -> ct.TransferFunction:
    """The paper's ``G_ol(s)`` (Sec. III-B), dV (V) to centroid (px)."""
    return ct.tf(list(paper.G_OL_NUM), list(paper.G_OL_DEN))


def paper_lead() -> ct.TransferFunction:
    """The paper's ``G_c(s) = 0.0015 (5 s + 10) / (s + 10)`` (Sec. IV)."""
    return paper.LEAD_GAIN * ct.tf(list(paper.LEAD_S_NUM), list(paper.LEAD_S_DEN))


def paper_lead_z() -> ct.TransferFunction:
    """The paper's ``G_c(z) = 0.0015 (4.135 z - 3.741) / (z - 0.6065)`` (Sec. V)."""
    return paper.LEAD_GAIN * ct.tf(list(paper.LEAD_Z_NUM), list(paper.LEAD_Z_DEN), paper.TS)


def sampled_plant(plant: ct.TransferFunction | None = None, ts: float = paper.TS):
    """``HG_ol(z)``: the plant behind a zero-order hold, sampled at ``ts``."""
    return ct.c2d(paper_plant() if plant is None else plant, ts, "zoh")


def settling_time(poles: np.ndarray, ts: float | None = None) -> float:
    """5 % settling time ``ln(20) / sigma`` of the slowest pole (``sigma = -Re s``, or
    ``-ln|z| / ts`` for discrete poles); ``inf`` if a pole is not stable.
    """
    poles = np.asarray(poles, dtype=complex)
    sigma = -poles.real if ts is None else -np.log(np.abs(poles)) / ts
    slowest = float(np.min(sigma))
    return SETTLING_FACTOR / slowest if slowest > 0.0 else math.inf


@dataclass(frozen=True)
class PLoopSettling:
    """The fastest settling over proportional gains, and the open-loop poles."""

    open_loop_poles: np.ndarray
    best_gain: float
    best_poles: np.ndarray
    settling_time_s: float
    stabilising_gain: float


def p_loop_settling(
    plant: ct.TransferFunction | None = None, gains: np.ndarray | None = None
) -> PLoopSettling:
    """Sweep the root locus of ``K plant`` and return the gain whose slowest closed-loop
    pole is fastest (5 % settling, :func:`settling_time`); of equally fast gains, the
    smallest.

    For ``b / (s^2 + a1 s + a0)`` the answer is closed form: once the poles are complex
    their real part is ``-a1 / 2`` whatever K, so ``t_s = 2 ln(20) / a1`` (14.7 s for the
    paper's plant; the paper rounds to 15 s, Sec. IV). The sweep finds it for any plant.
    ``stabilising_gain`` is the smallest gain of the sweep that stabilises (``-a0 / b``
    for that plant).
    """
    plant = paper_plant() if plant is None else plant
    num, den = np.asarray(plant.num[0][0]), np.asarray(plant.den[0][0])
    gains = np.geomspace(1e-6, 1.0, 4001) if gains is None else np.asarray(gains)
    padded = np.concatenate([np.zeros(den.size - num.size), num])
    times = np.array([settling_time(np.roots(den + k * padded)) for k in gains])
    best = int(np.flatnonzero(times <= np.min(times) * (1.0 + 1e-9))[0])
    stable = np.flatnonzero(np.isfinite(times))
    return PLoopSettling(
        plant.poles(),
        float(gains[best]),
        np.roots(den + gains[best] * padded),
        float(times[best]),
        float(gains[stable[0]]) if stable.size else math.nan,
    )


def desired_poles(
    time_constant: float = paper.LEAD_SPEC_TIME_CONSTANT_S,
    damping: float = paper.LEAD_SPEC_DAMPING,
) -> complex:
    """The upper dominant pole ``-sigma + j omega_d`` of the specification:
    ``sigma = 1 / tau``, ``omega_n = sigma / zeta``, ``omega_d = omega_n sqrt(1 - zeta^2)``.

    >>> s = desired_poles(0.5, 0.7)
    >>> round(s.real, 6), round(s.imag, 6)
    (-2.0, 2.040408)
    """
    if not (time_constant > 0.0 and 0.0 < damping < 1.0):
        raise ValueError(
            f"need time_constant > 0 and 0 < damping < 1, got {time_constant!r}, {damping!r}"
        )
    sigma = 1.0 / time_constant
    return complex(-sigma, sigma / damping * math.sqrt(1.0 - damping * damping))


@dataclass(frozen=True)
class LeadDesign:
    """``G_c(s) = k (s + zero) / (s + pole)``, placed to put a closed-loop pole at
    ``target``.
    """

    k: float
    zero: float
    pole: float
    target: complex

    def transfer_function(self) -> ct.TransferFunction:
        """The compensator as a python-control transfer function."""
        return self.k * ct.tf([1.0, self.zero], [1.0, self.pole])

    def paper_form(self, gain: float = paper.K_P) -> tuple[float, tuple[float, float]]:
        """``(gain, (b1, b0))`` with ``G_c(s) = gain (b1 s + b0) / (s + pole)``, the
        paper's way of writing it (``0.0015 (5 s + 10) / (s + 10)``).
        """
        b1 = self.k / gain
        return gain, (b1, b1 * self.zero)


def design_lead(
    plant: ct.TransferFunction | None = None,
    *,
    time_constant: float = paper.LEAD_SPEC_TIME_CONSTANT_S,
    damping: float = paper.LEAD_SPEC_DAMPING,
    zero: float | None = None,
) -> LeadDesign:
    """Root-locus design of a lead compensator (Ogata, "Modern Control Engineering",
    Sec. 6-8, the "zero below the desired pole" variant):

    1. the desired dominant pole ``s_d`` from the specification (:func:`desired_poles`);
    2. the angle deficiency ``phi = -180 deg - arg G_ol(s_d)`` (mod 360) the compensator
       must supply;
    3. the zero at ``-zero``; by default directly below ``s_d``, at ``-sigma`` (it then
       supplies 90 deg);
    4. the pole where the angle condition is met: ``arg(s_d + zero) - arg(s_d + pole) =
       phi``;
    5. the gain from the magnitude condition ``|G_c(s_d) G_ol(s_d)| = 1``.
    """
    plant = paper_plant() if plant is None else plant
    s_d = desired_poles(time_constant, damping)
    g = complex(np.asarray(plant(s_d)).reshape(()))
    deficiency = math.remainder(-math.pi - np.angle(g), 2.0 * math.pi)
    zero = -s_d.real if zero is None else float(zero)
    pole_angle = np.angle(s_d + zero) - deficiency
    if not 0.0 < pole_angle < np.angle(s_d + zero):
        raise ValueError(
            f"no lead pole meets the angle condition (deficiency "
            f"{math.degrees(deficiency):.1f} deg with the zero at {-zero})"
        )
    pole = -s_d.real + s_d.imag / math.tan(pole_angle)
    k = abs((s_d + pole) / (s_d + zero)) / abs(g)
    return LeadDesign(float(k), float(zero), float(pole), s_d)


@dataclass(frozen=True)
class Margins:
    """All crossings of an open loop: gain margins in dB at the phase crossovers, phase
    margins in degrees at the gain crossovers.
    """

    gain_margins_db: np.ndarray
    phase_crossovers: np.ndarray
    phase_margins_deg: np.ndarray
    gain_crossovers: np.ndarray

    @property
    def lower_gm_db(self) -> float:
        """Gain reduction margin (negative dB; -inf if none)."""
        low = self.gain_margins_db[self.gain_margins_db < 0.0]
        return float(np.max(low)) if low.size else -math.inf

    @property
    def upper_gm_db(self) -> float:
        """Gain increase margin (positive dB; inf if none)."""
        up = self.gain_margins_db[self.gain_margins_db > 0.0]
        return float(np.min(up)) if up.size else math.inf

    @property
    def pm_deg(self) -> float:
        """The smallest phase margin, degrees."""
        return float(np.min(self.phase_margins_deg))


def margins(loop: ct.TransferFunction) -> Margins:
    """Every gain and phase margin of ``loop`` (``control.stability_margins``).

    python-control says when it computes them from the frequency response instead of the
    polynomial (a badly conditioned model, e.g. one identified on the dynamic plant);
    that is its method, not a problem of the result, so the note is not passed on.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "stability_margins: Falling back", UserWarning)
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(loop, returnall=True)
    gm = np.atleast_1d(np.asarray(gm, dtype=float))
    with np.errstate(divide="ignore"):
        gm_db = 20.0 * np.log10(gm)
    return Margins(
        gm_db, np.atleast_1d(wpc), np.atleast_1d(np.asarray(pm, dtype=float)), np.atleast_1d(wgc)
    )


def nyquist_encirclements(loop: ct.TransferFunction) -> int:
    """Clockwise encirclements of -1 by the Nyquist plot (``N = Z - P``: -1 for the
    stable lead loop around the plant's one unstable pole).
    """
    return int(ct.nyquist_response(loop).count)


def matched_lead(
    gain: float = paper.LEAD_GAIN,
    num: tuple[float, ...] = paper.LEAD_S_NUM,
    den: tuple[float, ...] = paper.LEAD_S_DEN,
    ts: float = paper.TS,
) -> ct.TransferFunction:
    """``G_c(z)`` by pole-zero matching (``z = exp(s Ts)`` for the pole and the zero, DC
    gain kept), via :func:`amr_gym.baselines.classical.pole_zero_match`, the function the lead
    controller of the benchmark uses.
    """
    from amr_gym.baselines.classical import pole_zero_match

    c1, c0, p = pole_zero_match(num, den, ts)
    return gain * ct.tf([c1, -c0], [1.0, -p], ts)


def closed_loop_poles(controller: ct.TransferFunction, plant: ct.TransferFunction | None = None):
    """Poles of the unity-feedback loop ``controller x plant`` (a sampled plant is used
    when the controller is discrete).
    """
    plant = paper_plant() if plant is None else plant
    if controller.isdtime(strict=True) and plant.isctime():
        plant = ct.c2d(plant, controller.dt, "zoh")
    return ct.feedback(controller * plant, 1).poles()
