"""Controllers for AMRTrack-v0 behind one protocol: ``reset()`` and ``act(obs) -> action``.

Classical (the paper's P and lead) and learned policies alike take the env's raw
observation (the centroid in pixels) and return dV in volts as a float32 array of shape
(1,), so the leaderboard runs every entry through one evaluation loop.
"""

from baselines.base import Controller
from baselines.classical import LeadCompensator, PController, pole_zero_match
from baselines.pid import PIDController
from baselines.ppo import PPOPolicy

__all__ = ["Controller", "LeadCompensator", "PController", "pole_zero_match"]
__all__ += ["PIDController", "PPOPolicy"]
