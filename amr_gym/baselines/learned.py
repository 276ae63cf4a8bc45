"""The learned entries of protocol v2 behind the controller protocol: PPO trained with
domain randomisation (``PPO-DR``), PPO from pixels (``PPO-CNN``) and a recurrent PPO
(``RPPO``), with their shipped weights under ``amr_gym/baselines/weights/``.

- ``PPO-DR`` (``weights/ppo_dr.zip``) is a :class:`~amr_gym.baselines.ppo.PPOPolicy`: the
  MLP and features of the shipped PPO, trained under ``conditions="randomized"``.
- ``PPO-CNN`` (``weights/ppo_cnn.zip``) is a :class:`CNNPolicy`: SB3's ``CnnPolicy`` with
  the small extractor of :mod:`amr_gym.baselines.learned_cnn` on the last ``frames``
  camera images (:class:`ImageFeatures`); it needs ``obs_mode="image"``, which it says in
  its ``obs_mode`` attribute.
- ``RPPO`` (``weights/rppo.zip``) is a :class:`RecurrentPolicy`: sb3-contrib's
  ``RecurrentPPO`` (an LSTM) on a short feature history; its hidden state is reset by
  :meth:`RecurrentPolicy.reset`.

Trained on (all three, seed 0, kinematic plant): episodes of one lap, at most 1000 steps,
on a track drawn at every reset from protocol v1's ``TRAIN_TRACKS[:200]``
(``generated-0`` .. ``generated-199``), with ``conditions="randomized"`` (robots of the
calibration ensemble, motor asymmetry, battery sag, latency jitter, dropped frames,
noise, the ``"paper"`` image disturbances), ``centroid_method="raster"``, measurement
noise 1 px and start offset 10 px; selected on protocol v1's ``VALIDATION_TRACKS``
(``generated-500`` .. ``generated-503``, seed 0, the same conditions). No test track or
test seed was used. Budgets (env-steps, wall-clock, the machine's load) are in
``results/learned/README.md``; the zip records its training (attribute ``amr_training``).
All zips load without unpickling (:mod:`amr_gym.baselines.sb3_zip`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym import paper
from amr_gym.baselines.ppo import FeatureConfig, PolicyFeatures, PPOPolicy, load_model

#: Name of the attribute of a saved pixel model that carries its :class:`ImageFeatureConfig`.
IMAGE_FEATURES_ATTRIBUTE = "amr_image_features"

#: Shape of the env's camera image observation (``obs_mode="image"``).
IMAGE_SHAPE = (60, 80, 1)

WEIGHTS = Path(__file__).resolve().parent / "weights"
#: Shipped weights of the learned entries.
SHIPPED = {
    "PPO-DR": WEIGHTS / "ppo_dr.zip",
    "PPO-CNN": WEIGHTS / "ppo_cnn.zip",
    "RPPO": WEIGHTS / "rppo.zip",
    "PPO-hist": WEIGHTS / "ppo_hist.zip",
    "PPO-residual": WEIGHTS / "ppo_residual.zip",
    "RPPO-hist": WEIGHTS / "rppo_hist.zip",
}


@dataclass(frozen=True)
class ImageFeatureConfig:
    """The pixel policy's pre-processing and action scale.

    Args:
        frames: number of camera frames stacked along the channel axis, newest first.
        action_limit_v: dV in volts of the policy action 1.0; at most 3.5.
    """

    frames: int = 3
    action_limit_v: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.frames, bool) or not isinstance(self.frames, int) or self.frames < 1:
            raise ValueError(f"frames must be an integer >= 1, got {self.frames!r}")
        if not (np.isfinite(self.action_limit_v) and 0 < self.action_limit_v <= paper.DV_MAX):
            raise ValueError(
                f"action_limit_v must be in (0, {paper.DV_MAX}], got {self.action_limit_v!r}"
            )

    @property
    def shape(self) -> tuple[int, int, int]:
        """Shape of the stacked observation (height, width, frames)."""
        return (IMAGE_SHAPE[0], IMAGE_SHAPE[1], self.frames)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ImageFeatureConfig:
        """From a config file's ``features`` section (unknown keys are an error)."""
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown image feature settings: {', '.join(sorted(unknown))}")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain data, for JSON and for the saved model."""
        return asdict(self)


class ImageFeatures:
    """The last ``frames`` camera images as one ``uint8`` array, newest in channel 0;
    before the first frame of an episode the stack is filled with that frame. Same
    interface as :class:`~amr_gym.baselines.ppo.PolicyFeatures` (``reset``, ``observe``,
    ``record``), shared by the training wrapper and :class:`CNNPolicy`.
    """

    def __init__(self, config: ImageFeatureConfig | None = None) -> None:
        self.config = config or ImageFeatureConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the episode."""
        self._stack = np.zeros(self.config.shape, dtype=np.uint8)
        self._fresh = True

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """Push a camera image of shape ``(60, 80, 1)``; return the stack."""
        image = np.asarray(obs)
        if image.shape != IMAGE_SHAPE or image.dtype != np.uint8:
            raise ValueError(
                f"expected a uint8 camera image of shape {IMAGE_SHAPE} (obs_mode='image'), "
                f"got {image.dtype} {image.shape}"
            )
        if self._fresh:
            self._stack[:] = image
            self._fresh = False
        else:
            self._stack = np.roll(self._stack, 1, axis=2)
            self._stack[..., :1] = image
        return self._stack.copy()

    def record(self, action: np.ndarray | float) -> float:
        """The dV in volts of the policy's action (clipped to [-1, 1])."""
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        return a * self.config.action_limit_v


class CNNPolicy:
    """A pixel PPO model (SB3 ``CnnPolicy``) as a controller: camera image in, dV out.

    Args:
        model: a path to a model zip (loaded without unpickling) or a loaded SB3 model
            carrying ``amr_image_features``.
        name: the entry's name in result rows.
    """

    #: The evaluator runs this entry on the camera image.
    obs_mode = "image"

    def __init__(self, model: Any, name: str = "PPO-CNN") -> None:
        if isinstance(model, (str, Path)):
            model = load_model(model)
        stored = getattr(model, IMAGE_FEATURES_ATTRIBUTE, None)
        if stored is None:
            raise ValueError(
                f"the model carries no image feature config (attribute "
                f"{IMAGE_FEATURES_ATTRIBUTE!r}): not a pixel model of amr_gym.train.learned"
            )
        config = ImageFeatureConfig.from_dict(stored)
        shape = tuple(model.observation_space.shape)
        channels_first = (config.frames, *config.shape[:2])
        if shape not in (config.shape, channels_first):
            raise ValueError(
                f"model observes shape {shape}, the image features have shape "
                f"{config.shape} (or {channels_first} channels first)"
            )
        #: SB3 trains image policies channels first (``VecTransposeImage``).
        self.channels_first = shape == channels_first and shape != config.shape
        self.model = model
        self.features = ImageFeatures(config)
        self.name = name
        self.training: dict[str, Any] = dict(getattr(model, "amr_training", None) or {})

    def reset(self) -> None:
        """Forget the frame stack."""
        self.features.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed camera image (deterministic)."""
        stack = self.features.observe(obs)
        if self.channels_first:
            stack = np.ascontiguousarray(np.moveaxis(stack, 2, 0))
        action, _ = self.model.predict(stack, deterministic=True)
        return np.array([self.features.record(action)], dtype=np.float32)


class RecurrentPolicy:
    """A recurrent PPO model (sb3-contrib ``RecurrentPPO``) as a controller: raw centroid
    in, dV out; the LSTM state lives in the controller and :meth:`reset` clears it.

    Args:
        model: a path to a model zip (loaded without unpickling) or a loaded model
            carrying ``amr_features``.
        name: the entry's name in result rows.
    """

    def __init__(self, model: Any, name: str = "RPPO") -> None:
        if isinstance(model, (str, Path)):
            model = load_model(model)
        stored = getattr(model, "amr_features", None)
        if stored is None:
            raise ValueError("the model carries no feature config (attribute 'amr_features')")
        config = FeatureConfig.from_dict(stored)
        if tuple(model.observation_space.shape) != (config.size,):
            raise ValueError(
                f"model observes shape {model.observation_space.shape}, the features "
                f"have shape {(config.size,)}"
            )
        self.model = model
        self.features = PolicyFeatures(config)
        self.name = name
        self.training: dict[str, Any] = dict(getattr(model, "amr_training", None) or {})
        self.reset()

    def reset(self) -> None:
        """Forget the history and the LSTM state (the next step starts an episode)."""
        self.features.reset()
        self.state: tuple[np.ndarray, ...] | None = None
        self._start = True

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid (deterministic); advances the LSTM state."""
        feats = self.features.observe(obs)
        action, self.state = self.model.predict(
            feats,
            state=self.state,
            episode_start=np.array([self._start]),
            deterministic=True,
        )
        self._start = False
        return np.array([self.features.record(action)], dtype=np.float32)


def _shipped(name: str) -> Path:
    path = SHIPPED[name]
    if not path.is_file():
        raise FileNotFoundError(f"no shipped weights for {name} at {path}")
    return path


def shipped_dr(name: str = "PPO-DR") -> PPOPolicy:
    """The shipped domain-randomised PPO."""
    return PPOPolicy(_shipped("PPO-DR"), name=name)


def shipped_cnn(name: str = "PPO-CNN") -> CNNPolicy:
    """The shipped pixel PPO."""
    return CNNPolicy(_shipped("PPO-CNN"), name=name)


def shipped_rppo(name: str = "RPPO") -> RecurrentPolicy:
    """The shipped recurrent PPO."""
    return RecurrentPolicy(_shipped("RPPO"), name=name)


def shipped_hist(name: str = "PPO-hist") -> PPOPolicy:
    """The shipped history PPO of issue 22: the :class:`~amr_gym.baselines.ppo.PPOPolicy`
    features (8 centroids, 8 actions, leaky integral) trained on ``AMRTrack-v1`` under the
    world distribution of ``amr_gym/train/configs/ppo_hist.json``
    (``results/learned/README.md``).
    """
    return PPOPolicy(_shipped("PPO-hist"), name=name)


def shipped_residual(name: str = "PPO-residual"):
    """The shipped residual on LQG-delay (:mod:`amr_gym.baselines.residual`), trained as
    :func:`shipped_hist` (config ``amr_gym/train/configs/ppo_residual.json``).
    """
    from amr_gym.baselines.residual import ResidualPolicy

    return ResidualPolicy(_shipped("PPO-residual"), name=name)


def shipped_rppo_hist(name: str = "RPPO-hist") -> RecurrentPolicy:
    """The shipped recurrent entry of issue 22: sb3-contrib's RecurrentPPO (an LSTM of 64
    on 4 centroids and 4 actions) trained as :func:`shipped_hist`, with its reward, plus a
    third world group: the nominal robot with only its speed drawn (config
    ``amr_gym/train/configs/rppo_hist.json``; ``results/learned/README.md``).
    """
    return RecurrentPolicy(_shipped("RPPO-hist"), name=name)
