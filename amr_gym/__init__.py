"""amr-gym: the camera-guided differential-drive robot of "Identification and Control of an
Autonomous Mobile Robot" as a Gymnasium benchmark.

Importing the package registers ``AMRTrack-v0`` and ``AMRTrack-v1`` (v0 ended and scored on
ground truth, :mod:`amr_gym.envs.amr_track_v1`); ``gym.make("amr_gym:AMRTrack-v0")`` works
without the import.

The layers, from the bottom up (each may import only those below it; ``tests/test_layering.py``
checks it):

- :mod:`amr_gym.paper`: every number of the paper, and nothing else;
- :mod:`amr_gym.world`: tracks, camera, renderer;
- :mod:`amr_gym.plants`: the robot on a track, behind one interface, and its registry;
- :mod:`amr_gym.envs`: the Gymnasium envs (registered here);
- :mod:`amr_gym.baselines`: the controllers (P, lead, PID, LQG, PPO; the feed-forward
  floor) behind one protocol;
- :mod:`amr_gym.bench`: scoring, evaluation, protocol, leaderboard;
- :mod:`amr_gym.workflow`: the paper's identification, design, calibration and reports;
- :mod:`amr_gym.train`: training of learned entries;
- :mod:`amr_gym.classroom`: assignments' autograder;
- :mod:`amr_gym.cli`: the ``amr-gym`` command.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from amr_gym import _compat

__version__ = "0.2.0"

#: Steps of the registered time limit: 300 s, nine nominal laps of `competition`.
MAX_EPISODE_STEPS = 6000

_compat.install()

for _version, _scalar, _vector in (
    ("v0", "amr_track:AMRTrackEnv", "amr_track_vector:AMRTrackVectorEnv"),
    ("v1", "amr_track_v1:AMRTrackV1Env", "amr_track_vector_v1:AMRTrackV1VectorEnv"),
):
    if f"AMRTrack-{_version}" not in registry:
        register(
            id=f"AMRTrack-{_version}",
            entry_point=f"amr_gym.envs.{_scalar}",
            vector_entry_point=f"amr_gym.envs.{_vector}",
            max_episode_steps=MAX_EPISODE_STEPS,
        )

__all__ = ["MAX_EPISODE_STEPS", "__version__"]
