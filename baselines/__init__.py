"""The checkout's shortcut to :mod:`amr_gym.baselines` (not installed by the wheel):
``from baselines import LeadCompensator`` works in the repository as before; installed
code imports ``amr_gym.baselines``.
"""

from amr_gym.baselines import *  # noqa: F403
from amr_gym.baselines import __all__  # noqa: F401
