"""Assignment "beat_lead": your controller for AMRTrack-v0.

Task: return, from ``make_controller()``, a controller that beats the paper's lead
compensator. You develop on the public tracks; the grade comes from hidden ones: tracks,
seeds, camera noise (0.7-1.5 px) and a robot whose parameters differ a little from the
defaults, all drawn by the instructor's secret. Try it (practice mode, public tracks)::

    python -m amr_gym.classroom.grade assignments/beat_lead/student.py

Your code runs in a process of its own and receives only the observation: no env, no
track, no seed. PASS (on the same hidden episodes as the lead, which the grader runs):

- you never lose the line where the lead drives on;
- your mean RMS tracking error is below the lead's;
- your RMS dV is at most 2 x the lead's and your mean |dV[k] - dV[k-1]| at most 3 x;
- your median time per ``act`` is within the 50 ms real-time budget (a hang of 5 s fails).

A controller has ``reset()`` (called at the start of every episode) and ``act(obs)``
(``obs[0]`` is the line's centroid in pixels, reference 160; return ``np.array([dV])`` in
volts). This starting point is the paper's lead itself, so it ties and FAILS: change it.
Hints: on a curve the robot needs a constant dV to stay on the line; what does the lead's
finite DC gain do with a constant disturbance? (``amr_gym.plants.identified`` explains the
curve.) Tune on the training tracks (``amr_gym.bench.protocol.TRAIN_TRACKS``).
"""

from __future__ import annotations

from amr_gym.baselines.classical import LeadCompensator


def make_controller():
    """Your controller (an object with ``reset()`` and ``act(obs)``)."""
    return LeadCompensator()
