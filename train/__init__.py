"""The checkout's entry points to :mod:`amr_gym.train` (not installed by the wheel):
``python -m train.ppo`` and ``python -m train.seeds`` run ``amr_gym.train.ppo`` and
``amr_gym.train.seeds``.
"""

import amr_gym  # noqa: F401  (installs the finder of the old module paths)
