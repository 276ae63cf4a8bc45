"""Assignment "beat_lead": your controller for AMRTrack-v0.

Task: return, from ``make_controller()``, a controller that beats the paper's lead
compensator on the benchmark's held-out tracks (``amr_gym.bench.protocol.TEST_TRACKS``, with the
protocol's camera noise and start offsets). Grade it with::

    python -m amr_gym.classroom.grade assignments/beat_lead/student.py

PASS: you complete at least as many episodes as the lead and your mean RMS tracking
error is lower. You may tune on the training tracks (``amr_gym.bench.protocol.TRAIN_TRACKS``),
never on the test tracks.

A controller has ``reset()`` (called at the start of every episode) and ``act(obs)``
(``obs[0]`` is the line's centroid in pixels, reference 160; return ``np.array([dV])`` in
volts). This starting point is the paper's lead itself, so it ties and FAILS: change it.
Hints: on a curve the robot needs a constant dV to stay on the line; what does the lead's
finite DC gain do with a constant disturbance? (``amr_gym.plants.identified`` explains the curve.)
"""

from __future__ import annotations

from amr_gym.baselines.classical import LeadCompensator


def make_controller():
    """Your controller (an object with ``reset()`` and ``act(obs)``)."""
    return LeadCompensator()
