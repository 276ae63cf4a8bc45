"""The compiled kernel of the kinematic plant's physics sub-steps.

:func:`drive_substeps` is the sub-step loop of
:meth:`amr_gym.plants.kinematic.DifferentialDrive.step_voltages` in one ``numba.njit``
call. It does the same floating-point operations in the same order as the plain Python
it replaced (no fast-math), so its results are the same bit for bit;
``tests/test_kernels.py`` spells that Python out and checks it. Compiled on first call,
cached like :mod:`amr_gym.world._kernels` (with its fallback where numba can cache nowhere).

This module imports no gymnasium.
"""

from __future__ import annotations

import math

from amr_gym.world._kernels import njit


@njit
def drive_substeps(
    x: float,
    y: float,
    theta: float,
    v_right: float,
    v_left: float,
    target_right: float,
    target_left: float,
    wheel_base: float,
    dt: float,
    decay: float,
    mean_gap: float,
    substeps: int,
) -> tuple[float, float, float, float, float]:
    """``substeps`` sub-steps of :meth:`DifferentialDrive.step_voltages`: each wheel's
    lag integrated exactly towards its target speed, the pose along the exact arc of the
    sub-step's mean wheel speeds.

    Returns:
        ``(x, y, theta, v_right, v_left)`` at the end; ``theta`` is not wrapped.
    """
    vr, vl = v_right, v_left
    for _ in range(substeps):
        mean_r = target_right + (vr - target_right) * mean_gap
        mean_l = target_left + (vl - target_left) * mean_gap
        v, turn = 0.5 * (mean_r + mean_l) * dt, (mean_r - mean_l) / wheel_base * dt
        if abs(turn) < 1e-9:
            mid = theta + 0.5 * turn
            x, y = x + v * math.cos(mid), y + v * math.sin(mid)
        else:
            r = v / turn
            x, y = (
                x + r * (math.sin(theta + turn) - math.sin(theta)),
                y - r * (math.cos(theta + turn) - math.cos(theta)),
            )
        theta += turn
        vr = target_right + (vr - target_right) * decay
        vl = target_left + (vl - target_left) * decay
    return x, y, theta, vr, vl
