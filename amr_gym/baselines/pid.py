"""A stronger classical entry: a discrete PID with integral action, designed by pole
placement on the paper's identified model.

Why integral action. On a curve of curvature kappa the robot needs the differential
voltage ``dV_kappa = kappa b V_nominal / 2`` just to stay on the line (see
:mod:`amr_gym.plants.identified`): to the loop it is a step input disturbance each time the
curvature changes. The paper's lead compensator has finite DC gain (``0.0015`` V/px), so it holds a
curve only with a steady error ``|G_ol(0)| dV_kappa / (1 + K |G_ol(0)|)``, tens of
pixels on the tight curves. An integrator in the controller removes that error.

Design (a control engineer's improvement on Sec. IV):

1. Plant: ``G_ol(s)`` sampled by zero-order hold at ``Ts = 0.05`` s,
   ``G(z) = (b1 z + b0) / (z^2 + a1 z + a0)``
   (:func:`amr_gym.plants.identified.identified_state_space`).
2. Controller structure: ``C(z) = (n2 z^2 + n1 z + n0) / ((z - 1)(z - p))`` acting on the
   error ``e = reference - centroid``: an integrator (the pole at 1), a real pole ``p``
   that filters the derivative action, and a second-order numerator (the P, I and D
   gains). It is the discrete form of ``Kp + Ki/s + Kd s/(Tf s + 1)``.
3. Pole placement: the closed-loop characteristic polynomial
   ``(z - 1)(z - p) A(z) + B(z) N(z)`` is of degree 4 and linear in the four unknowns
   ``(p, n2, n1, n0)``; equating it to ``prod (z - exp(s_i Ts))`` is a 4x4 linear system
   (a Diophantine equation), solved exactly. The desired continuous poles ``s_i`` are a
   dominant pair of natural frequency ``omega`` and damping ``zeta`` and a double real
   pole at ``-alpha omega``. The defaults ``omega = 2.5 rad/s``, ``zeta = 0.9``,
   ``alpha = 2.5`` (``zeta omega = 2.25``, about the paper's lead specification of a
   0.5 s time constant, ``zeta omega = 2``) were picked from a grid (omega 1.5..4,
   zeta 0.7/0.9, alpha 1..2.5) on the *training* tracks ``generated-0..3`` and ``oval``
   with the protocol's noise, on the env's default (kinematic) plant, as the fastest
   design whose control effort stays within 1.5x the lead's and whose phase margin is at
   least 40 degrees. Faster designs track better still but amplify the 1 px measurement
   noise into dV (the proportional gain ``n2`` grows as omega^2). The sampled loop with
   the identified model has a phase margin of 41.8 degrees and stays stable for loop
   gains between 0.21x and 6.6x nominal (-13.5 / +16.4 dB); the paper's lead loop,
   sampled the same way, has 41 degrees and 0.11x..8.1x (:func:`phase_margin`,
   :func:`stable_gain_range`; checked in the tests). Integral action costs a little
   gain margin; it buys zero steady error on every curve.
4. Anti-windup: the stored past outputs are the dV actually applicable (clipped to the
   env's ``+-3.5`` V), so a saturated step cannot wind the integrator up.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from amr_gym import paper
from amr_gym.plants.identified import identified_state_space

#: Largest |dV| the env applies (``V_max - V_nominal``); the controller clips to it.


@dataclass(frozen=True)
class PIDDesign:
    """Coefficients of ``C(z) = (n2 z^2 + n1 z + n0) / ((z - 1)(z - p))`` and the
    closed-loop poles (z-plane) they were placed at.
    """

    n2: float
    n1: float
    n0: float
    p: float
    poles: tuple[complex, ...]

    @property
    def num(self) -> tuple[float, float, float]:
        """Numerator coefficients, descending powers of z."""
        return (self.n2, self.n1, self.n0)

    @property
    def den(self) -> tuple[float, float, float]:
        """Denominator coefficients ``(z - 1)(z - p)``, descending powers of z."""
        return (1.0, -(1.0 + self.p), self.p)


def plant_polynomials(ts: float = paper.TS) -> tuple[np.ndarray, np.ndarray]:
    """``G_ol`` sampled by ZOH as (numerator, monic denominator), descending powers of z."""
    a, b, c = identified_state_space(ts)
    den = np.poly(a)
    # For x[k+1] = A x + B u, y = C x: num(z) = det(zI - A + B C) - det(zI - A).
    num = np.poly(a - np.outer(b, c)) - den
    return num[1:], den


def desired_poles(
    omega: float, zeta: float, alpha: float, ts: float = paper.TS
) -> tuple[complex, ...]:
    """z-plane poles: the pair ``s^2 + 2 zeta omega s + omega^2`` and a double real pole
    at ``-alpha omega``, mapped by ``z = exp(s ts)``.
    """
    if not (omega > 0 and 0 < zeta < 1 and alpha > 0):
        raise ValueError(
            f"need omega > 0, 0 < zeta < 1, alpha > 0; got omega={omega!r}, "
            f"zeta={zeta!r}, alpha={alpha!r}"
        )
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    s_pair = complex(-zeta * omega, wd)
    s = (s_pair, s_pair.conjugate(), -alpha * omega, -alpha * omega)
    return tuple(complex(np.exp(si * ts)) for si in s)


def place_pid(poles: Sequence[complex], ts: float = paper.TS) -> PIDDesign:
    """Solve the Diophantine equation ``(z-1)(z-p) A + B N = prod (z - poles)``.

    Args:
        poles: four closed-loop poles in the z-plane (complex ones in conjugate pairs).
        ts: sampling time of the plant model, seconds.
    """
    if len(poles) != 4:
        raise ValueError(f"need exactly 4 closed-loop poles, got {len(poles)}")
    target = np.real_if_close(np.poly(poles))
    if np.iscomplexobj(target):
        raise ValueError(f"poles must come in conjugate pairs, got {tuple(poles)}")
    b, a = plant_polynomials(ts)
    base = np.polymul([1.0, -1.0, 0.0], a)  # (z^2 - z) A(z)
    columns = [
        np.polymul([-1.0, 1.0], a),  # coefficient of p: (1 - z) A(z)
        np.polymul(b, [1.0, 0.0, 0.0]),  # n2: B(z) z^2
        np.polymul(b, [1.0, 0.0]),  # n1: B(z) z
        np.polymul(b, [1.0]),  # n0: B(z)
    ]
    m = np.stack([_pad(col, 5)[1:] for col in columns], axis=1)
    rhs = np.asarray(target[1:], dtype=np.float64) - _pad(base, 5)[1:]
    p, n2, n1, n0 = np.linalg.solve(m, rhs)
    return PIDDesign(float(n2), float(n1), float(n0), float(p), tuple(poles))


def _pad(poly: np.ndarray, length: int) -> np.ndarray:
    """Left-pad a coefficient array (descending powers) with zeros to ``length``."""
    poly = np.atleast_1d(np.asarray(poly, dtype=np.float64))
    return np.concatenate([np.zeros(length - poly.size), poly])


def stable_gain_range(
    num: Sequence[float], den: Sequence[float], ts: float = paper.TS
) -> tuple[float, float]:
    """Range ``(k_low, k_high)`` of extra loop gains ``k`` around 1 for which the
    sampled loop ``k C(z) G(z)`` stays stable (the plant is open-loop unstable, so there
    is a lower as well as an upper gain margin). Found on a log grid of 0.01 to 100,
    resolution 0.5 %; an end of the grid is returned where no limit was found.
    """
    b, a = plant_polynomials(ts)
    den_loop = np.polymul(den, a)
    num_loop = np.polymul(num, b)

    def stable(k: float) -> bool:
        char = np.polyadd(den_loop, k * num_loop)
        return bool(np.max(np.abs(np.roots(char))) < 1.0)

    return gain_interval(stable, np.logspace(-2.0, 2.0, 1841))


def gain_interval(stable: Callable[[float], bool], gains: np.ndarray) -> tuple[float, float]:
    """The interval of ``gains`` (ascending) around 1 on which ``stable(k)`` holds,
    scanned outwards from the grid point nearest 1; an end of the grid where no limit is
    found.

    Raises:
        ValueError: the nominal loop (the point nearest 1) is unstable.
    """
    i = int(np.argmin(np.abs(gains - 1.0)))
    if not stable(gains[i]):
        raise ValueError("the nominal loop (k = 1) is unstable")
    lo = i
    while lo > 0 and stable(gains[lo - 1]):
        lo -= 1
    hi = i
    while hi < gains.size - 1 and stable(gains[hi + 1]):
        hi += 1
    return float(gains[lo]), float(gains[hi])


def phase_margin(num: Sequence[float], den: Sequence[float], ts: float = paper.TS) -> float:
    """Phase margin of the sampled loop ``C(z) G(z)``, degrees (python-control)."""
    import control

    b, a = plant_polynomials(ts)
    loop = control.tf(list(num), list(den), ts) * control.tf(list(b), list(a), ts)
    _, pm, _, _ = control.margin(loop)
    return float(pm)


class PIDController:
    """The pole-placement PID of the module docstring as a difference equation:
    ``u[k] = (1 + p) u[k-1] - p u[k-2] + n2 e[k] + n1 e[k-1] + n0 e[k-2]``.

    Args:
        omega: natural frequency of the dominant closed-loop pair, rad/s.
        zeta: its damping.
        alpha: the double real pole sits at ``-alpha omega``.
        reference: desired centroid, pixels.
    """

    name = "PID"

    def __init__(
        self,
        omega: float = 2.5,
        zeta: float = 0.9,
        alpha: float = 2.5,
        reference: float = paper.REFERENCE_PX,
    ) -> None:
        self.design = place_pid(desired_poles(omega, zeta, alpha, paper.TS), paper.TS)
        self.reference = float(reference)
        self.reset()

    def reset(self) -> None:
        """Zero the stored errors and outputs (and with them the integrator)."""
        self._e = [0.0, 0.0]  # e[k-1], e[k-2]
        self._u = [0.0, 0.0]  # u[k-1], u[k-2]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid."""
        centroid = float(np.asarray(obs, dtype=np.float64).reshape(-1)[0])
        if not math.isfinite(centroid):
            raise ValueError(f"observation must be finite, got {centroid!r}")
        d = self.design
        e = self.reference - centroid
        u = (
            (1.0 + d.p) * self._u[0]
            - d.p * self._u[1]
            + d.n2 * e
            + d.n1 * self._e[0]
            + d.n0 * self._e[1]
        )
        u = min(max(u, -paper.DV_MAX), paper.DV_MAX)
        self._e = [e, self._e[0]]
        self._u = [u, self._u[0]]
        return np.array([u], dtype=np.float32)
