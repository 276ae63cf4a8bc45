"""Controllers for AMRTrack-v0 behind one protocol: ``reset()`` and ``act(obs) -> action``.

Classical (the paper's P and lead) and learned policies alike take the env's raw
observation (the centroid in pixels) and return dV in volts as a float32 array of shape
(1,), so the leaderboard runs every entry through one evaluation loop.

- :mod:`~amr_gym.baselines.classical`: the paper's P and lead;
- :mod:`~amr_gym.baselines.pid`: a PID by pole placement on ``G_ol``;
- :mod:`~amr_gym.baselines.lqg`: an LQG with a disturbance observer and a predictor
  through the latency, on the kinematic plant's linearisation;
- :mod:`~amr_gym.baselines.lqg_delay`: ``LQG-delay``, the LQG designed for a longer latency
  than the nominal robot's, robust to the latency, motor lag and speed shifts PID survives;
- :mod:`~amr_gym.baselines.feedforward`: the feed-forward floor (never reads the
  observation);
- :mod:`~amr_gym.baselines.ppo`: the shipped PPO policy (weights in ``weights/``);
- :mod:`~amr_gym.baselines.loader`: entries from names, files and model zips;
- :mod:`~amr_gym.baselines.sb3_zip`: SB3 zips read as data (nothing unpickled).

May import: :mod:`amr_gym.paper`, :mod:`amr_gym.world`, :mod:`amr_gym.plants`,
:mod:`amr_gym.utils`.
"""

from amr_gym.baselines.base import Controller
from amr_gym.baselines.classical import LeadCompensator, PController, pole_zero_match
from amr_gym.baselines.feedforward import FeedforwardController
from amr_gym.baselines.lqg import LQGController
from amr_gym.baselines.lqg_delay import LQGDelayController
from amr_gym.baselines.pid import PIDController
from amr_gym.baselines.ppo import PPOPolicy

__all__ = ["Controller", "LeadCompensator", "PController", "pole_zero_match"]
__all__ += ["FeedforwardController", "LQGController", "PIDController", "PPOPolicy"]
__all__ += ["LQGDelayController"]
