"""A stable-baselines3 ``VecEnv`` over the native vector env: the batched form of
:func:`amr_gym.train.wrappers.make_training_env` (track sampling, time limit, the policy's
features and the reward shaping), for many envs on one core.

:class:`BatchFeatures` is :class:`amr_gym.baselines.ppo.PolicyFeatures` for N histories
at once (same features; ``tests/test_vector_env.py`` compares them). SB3's conventions:
a finished sub-env is reset within the step, its last observation is
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` says whether
the time limit ended it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from amr_gym import paper
from amr_gym.baselines.ppo import FeatureConfig
from amr_gym.envs.amr_track_vector import AMRTrackVectorEnv
from amr_gym.envs.amr_track_vector_v1 import AMRTrackV1VectorEnv

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2
#: The reward shaping weights the env takes (``shaping``; each defaults to 0).
SHAPING_WEIGHTS: tuple[str, ...] = (
    "error_weight",
    "effort_weight",
    "smoothness_weight",
    "failure_weight",
)

#: Attributes that differ between sub-envs: :meth:`AMRTrackVecEnv.get_attr` gives each
#: sub-env's own value.
PER_ENV_ATTRIBUTES = ("track", "np_random", "np_random_seed")
#: The native vector env of each env id.
_VECTOR_ENVS = {"AMRTrack-v0": AMRTrackVectorEnv, "AMRTrack-v1": AMRTrackV1VectorEnv}


class BatchFeatures:
    """:class:`~amr_gym.baselines.ppo.PolicyFeatures` of ``n`` episodes at once."""

    def __init__(self, n: int, config: FeatureConfig | None = None) -> None:
        self.config = config or FeatureConfig()
        h = self.config.history
        self.errors = np.zeros((n, h))
        self.actions = np.zeros((n, h))
        self.integral = np.zeros(n)
        self.fresh = np.ones(n, dtype=np.bool_)

    def reset(self, mask: np.ndarray) -> None:
        """Forget the episodes of ``mask``."""
        self.errors[mask] = 0.0
        self.actions[mask] = 0.0
        self.integral[mask] = 0.0
        self.fresh[mask] = True

    def observe(self, centroid: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Push the raw observations (centroid, pixels) of ``mask`` (all by default);
        returns every episode's feature vector (N, size).
        """
        mask = np.ones(len(centroid), dtype=np.bool_) if mask is None else mask
        error = (np.asarray(centroid, dtype=np.float64).reshape(-1) - paper.REFERENCE_PX) / (
            _HALF_WIDTH
        )
        fresh = mask & self.fresh
        old = mask & ~self.fresh
        self.errors[fresh] = error[fresh, None]
        self.errors[old, 1:] = self.errors[old, :-1]
        self.errors[old, 0] = error[old]
        self.fresh[mask] = False
        parts = [self.errors, self.actions]
        decay = self.config.integral_decay
        if decay is not None:
            self.integral[mask] = decay * self.integral[mask] + (1.0 - decay) * error[mask]
            parts.append(self.integral[:, None])
        return np.concatenate(parts, axis=1).astype(np.float32)

    def record(self, actions: np.ndarray) -> np.ndarray:
        """Store every episode's action (clipped to [-1, 1]); returns the dV, volts."""
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(len(self.errors)), -1.0, 1.0)
        self.actions[:, 1:] = self.actions[:, :-1]
        self.actions[:, 0] = a
        return a * self.config.action_limit_v


class AMRTrackVecEnv(VecEnv):
    """``num_envs`` training episodes of AMRTrack-v0 on the native vector env.

    Args:
        num_envs: sub-envs.
        tracks: training track names; each episode's track is drawn from them with the
            sub-env's generator (``track_sampling="random"``), as
            :class:`~amr_gym.train.wrappers.TrackSamplingEnv` does.
        env_kwargs: keyword arguments of the env (plant, noise, laps, ``conditions``: each
            sub-env then draws its own world at each reset).
        features: the policy's pre-processing.
        max_episode_steps: the time limit.
        shaping: weights of :class:`~amr_gym.train.wrappers.PolicyObservation`
            (``error_weight``, ``effort_weight``, ``smoothness_weight``), and
            ``failure_weight``: a penalty on the step an episode ends with the line lost,
            on top of the env's own (an ablation of the recurrent entry's reward,
            ``results/learned/recurrent/``).
        num_threads: threads of the env's compiled kernel (None: numba's setting).
        env_id: ``"AMRTrack-v0"`` (default) or ``"AMRTrack-v1"`` (ground-truth
            termination and scores, :class:`~amr_gym.envs.amr_track_vector_v1.AMRTrackV1VectorEnv`).
        batch_features: the pre-processing of the N histories, if not
            :class:`BatchFeatures` of ``features`` (e.g. the residual entry's
            :class:`~amr_gym.baselines.residual.ResidualFeatures`: the same methods
            ``reset(mask)``, ``observe(centroid, mask)``, ``record(actions)`` and a
            ``config`` with ``size`` and ``action_limit_v``).
    """

    def __init__(
        self,
        num_envs: int,
        tracks: Sequence[str],
        env_kwargs: dict[str, Any] | None = None,
        features: FeatureConfig | None = None,
        max_episode_steps: int = 1000,
        shaping: dict[str, float] | None = None,
        num_threads: int | None = 1,
        env_id: str = "AMRTrack-v0",
        batch_features: Any = None,
    ) -> None:
        if env_id not in _VECTOR_ENVS:
            known = ", ".join(_VECTOR_ENVS)
            raise ValueError(f"unknown env_id {env_id!r}: expected one of {known}")
        self.env_id = env_id
        self.vector_env = _VECTOR_ENVS[env_id](
            num_envs,
            track=list(tracks),
            max_episode_steps=max_episode_steps,
            autoreset_mode="same_step",
            track_sampling="random",
            num_threads=num_threads,
            **(env_kwargs or {}),
        )
        self.features = (
            BatchFeatures(num_envs, features) if batch_features is None else batch_features
        )
        shaping = dict(shaping or {})
        unknown = set(shaping) - set(SHAPING_WEIGHTS)
        if unknown:
            raise ValueError(
                f"unknown shaping weights: {', '.join(sorted(unknown))} (known: "
                f"{', '.join(SHAPING_WEIGHTS)})"
            )
        self.error_weight = float(shaping.get("error_weight", 0.0))
        self.effort_weight = float(shaping.get("effort_weight", 0.0))
        self.smoothness_weight = float(shaping.get("smoothness_weight", 0.0))
        self.failure_weight = float(shaping.get("failure_weight", 0.0))
        size = self.features.config.size
        super().__init__(
            num_envs,
            spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32),
            spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32),
        )
        self._last_action = np.zeros(num_envs)
        self._actions: np.ndarray | None = None

    # ---------------------------------------------------------------- VecEnv
    def reset(self):
        """Reset every sub-env (with the seeds of :meth:`seed`, once)."""
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.vector_env.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        everyone = np.ones(self.num_envs, dtype=np.bool_)
        self.features.reset(everyone)
        self._last_action[:] = 0.0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self.features.observe(obs[:, 0])

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions (policy units, [-1, 1])."""
        self._actions = np.asarray(actions)

    def step_wait(self):
        """Step every sub-env; finished ones restart (SB3's autoreset)."""
        dv = self.features.record(self._actions)
        a = dv / self.features.config.action_limit_v
        obs, reward, terminated, truncated, info = self.vector_env.step(dv[:, None])
        done = terminated | truncated
        error = info["tracking_error_px"]
        if done.any():
            final = info["final_info"]["tracking_error_px"]
            error = np.where(done, final, error)
        shaping = (
            -self.error_weight * np.abs(error) / _HALF_WIDTH
            - self.effort_weight * a * a
            - self.smoothness_weight * (a - self._last_action) ** 2
        )
        if self.failure_weight and terminated.any():
            lost = terminated & ~np.asarray(info["final_info"]["line_visible"], dtype=np.bool_)
            shaping = shaping - self.failure_weight * lost
        self._last_action = np.where(done, 0.0, a)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            final_obs = np.stack(
                [
                    o if d else np.zeros(1, np.float32)
                    for o, d in zip(info["final_obs"], done, strict=True)
                ]
            )
            terminal = self.features.observe(final_obs[:, 0], done)
            self.features.reset(done)
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = terminal[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        for mask in (~done, done):  # rows of one call are independent
            if mask.any():
                feats = self.features.observe(obs[:, 0], mask)
        return feats, (reward + shaping).astype(np.float32), done, infos

    def close(self) -> None:
        """Close the vector env."""
        self.vector_env.close()

    def seed(self, seed: int | None = None):
        """Seed the next reset: sub-env i with ``seed + i`` (SB3's convention)."""
        return super().seed(seed)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """Per sub-env: its track, generator and seed (:data:`PER_ENV_ATTRIBUTES`);
        anything else is an attribute of the vector env, the same for all.
        """
        idx = list(self._get_indices(indices))
        venv = self.vector_env
        if attr_name == "track":
            return [venv.track_of(i) for i in idx]
        if attr_name == "np_random":
            return [venv.sub_env_np_random[i] for i in idx]
        if attr_name == "np_random_seed":
            return [venv.np_random_seed[i] for i in idx]
        value = getattr(venv, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Sub-envs share their settings: only all of them at once, and only settings
        the vector env reads at every step.
        """
        if attr_name not in SHAPING_WEIGHTS:
            raise AttributeError(
                f"cannot set {attr_name!r} on the native vector env's sub-envs (they are "
                "rows of arrays; build a new AMRTrackVecEnv, or use DummyVecEnv)"
            )
        if list(self._get_indices(indices)) != list(range(self.num_envs)):
            raise AttributeError(f"{attr_name!r} is shared by every sub-env: set it for all")
        setattr(self, attr_name, float(value))

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        """Sub-envs are rows of arrays, not env objects: no per-env methods."""
        raise AttributeError(
            f"the native vector env has no per-sub-env method {method_name!r}; use "
            "get_attr for attributes, or a DummyVecEnv of gym.make envs for env methods"
        )

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """No gymnasium wrappers around the sub-envs."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        """Nothing to render."""
        return [None for _ in range(self.num_envs)]
