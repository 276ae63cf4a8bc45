"""The learned entry: a PPO policy behind the controller protocol, and the observation
pre-processing it shares with training.

Pre-processing (one place, :class:`PolicyFeatures`, used by the training wrapper
:class:`amr_gym.train.wrappers.PolicyObservation` and by :class:`PPOPolicy`, so training and
deployment cannot drift). The policy sees, most recent first:

| index            | feature                                          | scale         |
|------------------|--------------------------------------------------|---------------|
| 0 .. H-1         | ``(centroid - 160) / 160`` of the last H frames  | [-1, 1]       |
| H .. 2H-1        | the policy's last H actions (before this step)   | [-1, 1]       |
| 2H (if enabled)  | leaky integral of the normalised error           | [-1, 1]       |

``H = history`` (default 8, 0.4 s). Before the first frame of an episode the history is
filled with that frame and with zero actions. The policy's action ``a`` in ``[-1, 1]``
is the dV ``a * action_limit_v`` volts; the limit (default 1 V) is a documented
restriction of the env's ``+-3.5`` V box: the lead compensator and the PID never need
more than a few tenths of a volt, and a narrower range makes PPO's initial exploration
noise sane.

The leaky integral ``I[k] = decay I[k-1] + (1 - decay) e[k]`` (``integral_decay``;
None disables it) is the one hint of classical control the features may carry; the
shipped config says whether it is on.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym import paper

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2

#: Name of the attribute of a saved SB3 model that carries its :class:`FeatureConfig`.
FEATURES_ATTRIBUTE = "amr_features"


@dataclass(frozen=True)
class FeatureConfig:
    """Parameters of the observation pre-processing and the action scale.

    Args:
        history: number of past frames and past actions in the observation.
        action_limit_v: dV in volts of the policy action 1.0; at most 3.5.
        integral_decay: decay of the leaky error integral per step, in [0, 1); None for
            no integral feature.
    """

    history: int = 8
    action_limit_v: float = 1.0
    integral_decay: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.history, bool) or not isinstance(self.history, int) or self.history < 1:
            raise ValueError(f"history must be an integer >= 1, got {self.history!r}")
        if not (math.isfinite(self.action_limit_v) and 0 < self.action_limit_v <= paper.DV_MAX):
            raise ValueError(
                f"action_limit_v must be in (0, {paper.DV_MAX}], got {self.action_limit_v!r}"
            )
        if self.integral_decay is not None and not 0.0 <= self.integral_decay < 1.0:
            raise ValueError(
                f"integral_decay must be None or in [0, 1), got {self.integral_decay!r}"
            )

    @property
    def size(self) -> int:
        """Length of the feature vector."""
        return 2 * self.history + (self.integral_decay is not None)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FeatureConfig:
        """From a config file's ``features`` section (unknown keys are an error)."""
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown feature settings: {', '.join(sorted(unknown))}")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain data, for JSON and for the saved model."""
        return asdict(self)


class PolicyFeatures:
    """The history the policy needs: call :meth:`reset`, then per step :meth:`observe` the
    env's raw observation, act, and :meth:`record` the policy's action.
    """

    def __init__(self, config: FeatureConfig | None = None) -> None:
        self.config = config or FeatureConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the episode."""
        h = self.config.history
        self._errors = np.zeros(h, dtype=np.float64)
        self._actions = np.zeros(h, dtype=np.float64)
        self._integral = 0.0
        self._fresh = True

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """Push a raw observation (centroid, pixels); return the feature vector."""
        centroid = float(np.asarray(obs, dtype=np.float64).reshape(-1)[0])
        if not math.isfinite(centroid):
            raise ValueError(f"observation must be finite, got {centroid!r}")
        error = (centroid - paper.REFERENCE_PX) / _HALF_WIDTH
        if self._fresh:
            self._errors[:] = error
            self._fresh = False
        else:
            self._errors = np.roll(self._errors, 1)
            self._errors[0] = error
        parts = [self._errors, self._actions]
        decay = self.config.integral_decay
        if decay is not None:
            self._integral = decay * self._integral + (1.0 - decay) * error
            parts.append(np.array([self._integral]))
        return np.concatenate(parts).astype(np.float32)

    def record(self, action: np.ndarray | float) -> float:
        """Store the policy's action (clipped to [-1, 1]); return the dV in volts."""
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        self._actions = np.roll(self._actions, 1)
        self._actions[0] = a
        return a * self.config.action_limit_v


class PPOPolicy:
    """A trained SB3 PPO model as a controller: raw observation in, dV out.

    The model zip carries its :class:`FeatureConfig` (attribute ``amr_features``, written
    by ``amr_gym.train.ppo``); deterministic actions. Loading needs stable-baselines3.

    Args:
        model: a path to a model zip (loaded without unpickling, :func:`load_model`), or a
            loaded SB3 model.
        features: overrides the config stored in the model.
        name: the entry's name in result rows.
    """

    def __init__(
        self, model: Any, features: FeatureConfig | None = None, name: str = "PPO"
    ) -> None:
        if isinstance(model, (str, Path)):
            model = load_model(model)
        if features is None:
            stored = getattr(model, FEATURES_ATTRIBUTE, None)
            if stored is None:
                raise ValueError(
                    "the model carries no feature config (attribute "
                    f"{FEATURES_ATTRIBUTE!r}): pass features="
                )
            features = FeatureConfig.from_dict(stored)
        expected = (features.size,)
        if tuple(model.observation_space.shape) != expected:
            raise ValueError(
                f"model observes shape {model.observation_space.shape}, the "
                f"features have shape {expected}"
            )
        self.model = model
        self.features = PolicyFeatures(features)
        self.name = name
        #: What the model was trained on (plant, seed), if the zip records it.
        self.training: dict[str, Any] = dict(getattr(model, "amr_training", None) or {})

    def reset(self) -> None:
        """Forget the history."""
        self.features.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid (deterministic)."""
        feats = self.features.observe(obs)
        action, _ = self.model.predict(feats, deterministic=True)
        return np.array([self.features.record(action)], dtype=np.float32)


@contextlib.contextmanager
def torch_threads(n: int = 1) -> Iterator[None]:
    """Run a block with torch's intra-op threads set to ``n``, restoring the caller's count
    after; a no-op when torch has not been imported (nothing of it to configure).

    Scoring a 64 x 64 policy is fastest on one thread: with more, and another process on
    the other core, torch's threads wait for each other (a ``tanh`` of one batch took 9 ms
    instead of a few microseconds here).
    """
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def load_model(path: str | Path, *, unsafe: bool = False):
    """Load an SB3 PPO zip on the CPU.

    By default nothing in the file is unpickled (:func:`amr_gym.baselines.sb3_zip.load_safe`:
    JSON fields and ``torch.load(weights_only=True)``). ``unsafe=True`` runs SB3's full
    ``PPO.load``, which executes any code the zip's pickles carry: only for files you
    trust. Torch's thread count is the caller's before and after (loading uses one thread).

    Raises:
        FileNotFoundError: no such file.
        amr_gym.baselines.sb3_zip.UnsafeModelError: the zip needs the unsafe load.
        amr_gym.baselines.sb3_zip.ZipLimitError: a member (or the members' count or
            total) beyond the limits of :func:`~amr_gym.baselines.sb3_zip.check_zip_limits`.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    from amr_gym.baselines.sb3_zip import check_zip_limits

    check_zip_limits(path)  # before SB3 decompresses anything, unsafe or not
    with torch_threads(1):
        if unsafe:
            from stable_baselines3 import PPO

            return PPO.load(str(path), device="cpu")
        from amr_gym.baselines.sb3_zip import load_safe

        return load_safe(path)


#: The shipped model (trained by ``python -m amr_gym.train.ppo``; see ``results/ppo/README.md``).
#: The shipped weights (package data, so an installed wheel has them too).
SHIPPED_MODEL = Path(__file__).resolve().parent / "weights" / "ppo.zip"


def shipped_policy(name: str = "PPO") -> PPOPolicy:
    """The shipped PPO model under ``results/ppo/``."""
    return PPOPolicy(SHIPPED_MODEL, name=name)
