"""Gymnasium pieces of the training pipeline: a track-sampling env over the training
split and the wrapper that turns AMRTrack-v0 into the policy's view.

Reward shaping (all weights 0 means the env's reward as is), added per step:

- ``-error_weight |e| / 160`` (``e`` the true tracking error in pixels, from ``info``):
  a linear error term that keeps a gradient near the reference, where the env's squared
  term ``-(e/160)^2`` vanishes;
- ``-effort_weight a^2`` (``a`` the policy's action in [-1, 1]): the env's effort term
  weighs ``(dV/3.5)^2`` by 0.1, too little to matter at the tenths of a volt the task
  needs, and PPO otherwise learns a chattering bang-bang policy;
- ``-smoothness_weight (a[k] - a[k-1])^2``: against chattering.

The env's reward terms are untouched and stay in ``info["reward_terms"]``; the added
total is ``info["shaping"]``.

Keep a step of a lost-looking but surviving robot worth more than losing the line: on
the tight curves of the training tracks even a good controller runs 30-60 px off for a
couple of seconds (the curve asks for up to 0.25 V, held with an error), and if the
shaped reward of such a step is negative, ending the episode (``-10`` once) is the better
return and PPO learns to give up on every tight curve. The default config's weights
(``amr_gym/train/configs/ppo.json``) keep a step at 100 px and 0.3 V positive.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from amr_gym import paper
from amr_gym.baselines.ppo import FeatureConfig, PolicyFeatures
from amr_gym.envs.amr_track import AMRTrackEnv

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2


class TrackSamplingEnv(gym.Env):
    """AMRTrack-v0 on a track drawn from ``tracks`` at every reset.

    One :class:`AMRTrackEnv` per track is built on first use and kept (an env's track is
    fixed at construction). The draw uses this env's ``np_random``, and the inner env is
    reset with a seed drawn from it, so a seeded reset fixes the whole episode.

    Args:
        tracks: track names to draw from.
        env_kwargs: keyword arguments of every :class:`AMRTrackEnv` (plant, noise, laps).
    """

    metadata = {"render_modes": []}

    def __init__(self, tracks: Sequence[str], env_kwargs: dict[str, Any] | None = None):
        if not tracks:
            raise ValueError("need at least one training track")
        self.tracks = tuple(tracks)
        self.env_kwargs = dict(env_kwargs or {})
        self._envs: dict[str, AMRTrackEnv] = {}
        self.current = self._env(self.tracks[0])
        self.observation_space = self.current.observation_space
        self.action_space = self.current.action_space

    def _env(self, name: str) -> AMRTrackEnv:
        if name not in self._envs:
            self._envs[name] = AMRTrackEnv(track=name, **self.env_kwargs)
        return self._envs[name]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Draw a track, then reset its env with a seed drawn from this env's generator."""
        super().reset(seed=seed)
        name = self.tracks[int(self.np_random.integers(len(self.tracks)))]
        self.current = self._env(name)
        inner_seed = int(self.np_random.integers(2**31 - 1))
        return self.current.reset(seed=inner_seed, options=options)

    def step(self, action):
        """Step the current track's env."""
        return self.current.step(action)


class PolicyObservation(gym.Wrapper):
    """The policy's view of AMRTrack-v0: features of :class:`amr_gym.baselines.ppo.PolicyFeatures`
    as observation, actions in ``[-1, 1]`` scaled to volts, optional shaping.

    Args:
        env: an AMRTrack-v0 env (or :class:`TrackSamplingEnv`).
        features: the pre-processing.
        error_weight: weight of the linear error term (see the module docstring).
        effort_weight: weight of the squared action.
        smoothness_weight: weight of the squared action change.
    """

    def __init__(
        self,
        env: gym.Env,
        features: FeatureConfig | None = None,
        error_weight: float = 0.0,
        effort_weight: float = 0.0,
        smoothness_weight: float = 0.0,
    ) -> None:
        super().__init__(env)
        self.features = PolicyFeatures(features)
        size = self.features.config.size
        # Every feature lies in [-1, 1]: centroids are clipped to the image, actions to
        # [-1, 1], and the leaky integral is an average of values in [-1, 1].
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.error_weight = float(error_weight)
        self.effort_weight = float(effort_weight)
        self.smoothness_weight = float(smoothness_weight)
        self._last_action = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env and the history."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.features.reset()
        self._last_action = 0.0
        return self.features.observe(obs), info

    def step(self, action):
        """Scale the action to volts, step, and observe."""
        dv = self.features.record(action)
        a = dv / self.features.config.action_limit_v
        obs, reward, terminated, truncated, info = self.env.step(np.array([dv], dtype=np.float32))
        shaping = (
            -self.error_weight * abs(info["tracking_error_px"]) / _HALF_WIDTH
            - self.effort_weight * a * a
            - self.smoothness_weight * (a - self._last_action) ** 2
        )
        self._last_action = a
        info["shaping"] = shaping
        return (self.features.observe(obs), float(reward + shaping), terminated, truncated, info)


def make_training_env(
    tracks: Sequence[str],
    env_kwargs: dict[str, Any],
    features: FeatureConfig,
    max_episode_steps: int,
    shaping: dict[str, float] | None = None,
) -> gym.Env:
    """Track sampling, the time limit and the policy's view; ``shaping`` holds the
    weights of :class:`PolicyObservation`.
    """
    env: gym.Env = TrackSamplingEnv(tracks, env_kwargs)
    env = gym.wrappers.TimeLimit(env, max_episode_steps=max_episode_steps)
    return PolicyObservation(env, features, **(shaping or {}))
