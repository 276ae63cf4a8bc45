"""amr-gym: the camera-guided differential-drive robot of "Identification and Control of an
Autonomous Mobile Robot" as a Gymnasium benchmark.

Importing the package registers ``AMRTrack-v0``; ``gym.make("amr_gym:AMRTrack-v0")`` works
without the import.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

#: Steps of the registered time limit: 300 s, about three nominal laps of `competition`.
MAX_EPISODE_STEPS = 6000

if "AMRTrack-v0" not in registry:
    register(
        id="AMRTrack-v0",
        entry_point="amr_gym.env:AMRTrackEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = ["MAX_EPISODE_STEPS", "__version__"]
