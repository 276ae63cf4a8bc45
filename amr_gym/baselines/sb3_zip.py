"""Load a stable-baselines3 PPO zip without running any code from it.

An SB3 zip holds ``data`` (JSON; the values JSON cannot hold are pickles under
``:serialized:``), ``policy.pth`` (the weights, ``torch.save``) and optimiser state.
``PPO.load`` unpickles the ``:serialized:`` values, and a pickle can run any code: a zip
from someone else is a program, not data. :func:`load_safe` reads only

- the JSON fields ``observation_space`` and ``action_space`` (``dtype``, ``_shape``,
  ``low``, ``high``: the attributes SB3 writes as text beside the pickle), the plain-JSON
  ``policy_kwargs`` (``net_arch``, ``log_std_init``, ``ortho_init``, ``activation_fn``
  absent, i.e. the default tanh), and the plain-JSON ``amr_features`` / ``amr_training``
  written by :mod:`amr_gym.train.ppo`;
- ``policy.pth`` with ``torch.load(..., weights_only=True)``, which refuses anything but
  tensors and plain containers;

rebuilds SB3's ``ActorCriticPolicy`` (an MLP for a Box observation and a Box action)
from them and loads the weights strictly (every key and shape must match). A zip of any
other kind (another algorithm, a custom network or feature extractor, non-Box spaces) is
refused with :class:`UnsafeModelError`, which names the opt-in: ``load_model(...,
unsafe=True)`` (CLI ``--unsafe-load``) runs the full ``PPO.load``, executing whatever
the zip's pickles contain. The ``:serialized:`` strings are never decoded.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

#: Keys of ``policy_kwargs`` the safe loader understands.
SAFE_POLICY_KWARGS = frozenset({"net_arch", "log_std_init", "ortho_init"})


class UnsafeModelError(ValueError):
    """The zip cannot be loaded without unpickling (or is not an SB3 PPO zip)."""


_HINT = "; loading it fully executes code stored in the file: only with --unsafe-load"


def _space(data: dict[str, Any], key: str):
    import gymnasium as gym

    entry = data.get(key)
    if not isinstance(entry, dict) or "box.Box" not in str(entry.get(":type:", "")):
        raise UnsafeModelError(f"{key} is not a gymnasium Box{_HINT}")
    try:
        shape = tuple(int(n) for n in entry["_shape"])
        dtype = np.dtype(str(entry["dtype"]))
        bounds = []
        for side in ("low", "high"):
            text = str(entry[side])
            if "..." in text or not re.fullmatch(r"\[[-+0-9.eEinfa\s]*\]", text.strip()):
                raise ValueError(f"{side} = {text[:60]!r}")
            bounds.append(np.array([float(v) for v in text.strip()[1:-1].split()], dtype=dtype))
        low, high = (b.reshape(shape) for b in bounds)
    except (KeyError, TypeError, ValueError) as exc:
        raise UnsafeModelError(f"{key}: cannot read its JSON fields ({exc}){_HINT}") from exc
    return gym.spaces.Box(low=low, high=high, shape=shape, dtype=dtype)


def _policy_kwargs(data: dict[str, Any]) -> dict[str, Any]:
    kwargs = data.get("policy_kwargs", {})
    if not isinstance(kwargs, dict) or ":serialized:" in kwargs:
        raise UnsafeModelError(f"policy_kwargs hold Python objects (e.g. a custom net){_HINT}")
    unknown = set(kwargs) - SAFE_POLICY_KWARGS
    if unknown:
        raise UnsafeModelError(f"policy_kwargs {sorted(unknown)} are not understood{_HINT}")
    return dict(kwargs)


class SafeModel:
    """What the leaderboard needs of an SB3 model: spaces, ``predict`` and the amr-gym
    attributes, from :func:`load_safe`.
    """

    def __init__(self, policy, data: dict[str, Any]) -> None:
        self.policy = policy
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space
        for key in ("amr_features", "amr_training"):
            value = data.get(key)
            if isinstance(value, dict) and ":serialized:" not in value:
                setattr(self, key, value)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        """As ``BaseAlgorithm.predict`` (it delegates to the policy)."""
        return self.policy.predict(observation, state, episode_start, deterministic)


def load_safe(path: str | Path) -> SafeModel:
    """An SB3 PPO zip's policy, read as data only (see the module docstring).

    Raises:
        UnsafeModelError: the zip is not a plain MLP PPO zip readable without pickles.
    """
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if not {"data", "policy.pth"} <= names:
                raise UnsafeModelError(
                    f"{path}: not an SB3 zip (needs 'data' and 'policy.pth', has {sorted(names)})"
                )
            data = json.loads(archive.read("data"))
            weights = archive.read("policy.pth")
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        if isinstance(exc, UnsafeModelError):
            raise
        raise UnsafeModelError(f"{path}: not a readable zip: {exc}") from exc
    if not isinstance(data, dict):
        raise UnsafeModelError(f"{path}: 'data' is not a JSON object")
    obs_space = _space(data, "observation_space")
    action_space = _space(data, "action_space")
    kwargs = _policy_kwargs(data)
    if data.get("use_sde"):
        raise UnsafeModelError(f"{path}: gSDE policies are not supported{_HINT}")
    try:
        state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise UnsafeModelError(
            f"{path}: policy.pth holds more than tensors ({type(exc).__name__}){_HINT}"
        ) from exc
    policy = ActorCriticPolicy(obs_space, action_space, lambda _: 0.0, **kwargs)
    try:
        policy.load_state_dict(state, strict=True)
    except (RuntimeError, TypeError) as exc:
        raise UnsafeModelError(
            f"{path}: the weights do not fit an MLP PPO policy with "
            f"net_arch={kwargs.get('net_arch')}: {str(exc).splitlines()[0]}{_HINT}"
        ) from exc
    policy.set_training_mode(False)
    return SafeModel(policy, data)
