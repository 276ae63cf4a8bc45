"""Assignment "reidentify_noise": re-identify a robot with camera noise on.

The grader runs the paper's identification experiment (Sec. III: the P loop with
K = 0.0015, a random binary reference around 160 px, a straight road, 1 px of camera
noise) on a robot you do not know: the paper's structure, ``G_ol(s) = b0 / (a2 s^2 + a1 s
+ a0)``, with its gain and poles drawn by the instructor's secret. It hands you the log as
``data`` (``amr_gym.workflow.identification.ExperimentData``: ``data.r`` reference and
``data.y`` measured centroid in deviation pixels, ``data.gain``, ``data.ts``) and calls
``identify(data)`` in a process of its own. Return that robot's open-loop ``G_ol(s)``
from dV (volts) to centroid (pixels): a python-control ``TransferFunction`` or
``(num, den)``. Try it (practice mode, a public robot)::

    python -m amr_gym.classroom.grade assignments/reidentify_noise/student.py

PASS: your model's frequency response is within 1.5 dB and 10 deg of the hidden robot's
true ``G_ol`` between 1 and 8 rad/s (the lead loop's crossover region). The paper's own
``G_ol`` is at least 3 dB off every hidden robot: handing it back fails.

This starting point fits an ARX model by least squares, then derives the open loop as
the paper does. Without noise it is exact; with noise it is biased (why? what does the
closed loop do to measurement noise, and which model structure describes that?), and it
FAILS. The steps you may reuse: ``amr_gym.workflow.identification.open_loop_from_closed_loop``
and ``zoh_inverse``.
"""

from __future__ import annotations

import control as ct
import numpy as np

from amr_gym.workflow.identification import open_loop_from_closed_loop, zoh_inverse


def identify(data):
    """``G_ol(s)`` from the closed-loop experiment ``data``."""
    y, r = data.y, data.r
    # ARX(2, 2, 1): y[t] = -a1 y[t-1] - a2 y[t-2] + b0 r[t-1] + b1 r[t-2] + e[t]
    regressors = np.column_stack([-y[1:-1], -y[:-2], r[1:-1], r[:-2]])
    theta, *_ = np.linalg.lstsq(regressors, y[2:], rcond=None)
    a1, a2, b0, b1 = theta
    g_cl = ct.tf([b0, b1], [1.0, a1, a2], data.ts)
    return zoh_inverse(open_loop_from_closed_loop(g_cl, data.gain))
