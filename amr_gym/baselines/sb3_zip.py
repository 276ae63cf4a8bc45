"""Load a stable-baselines3 PPO zip (and sb3-contrib's RecurrentPPO) without running any
code from it.

An SB3 zip holds ``data`` (JSON; the values JSON cannot hold are pickles under
``:serialized:``), ``policy.pth`` (the weights, ``torch.save``) and optimiser state.
``PPO.load`` unpickles the ``:serialized:`` values, and a pickle can run any code: a zip
from someone else is a program, not data. :func:`load_safe` reads only

- the JSON fields ``observation_space`` and ``action_space`` (``dtype``, ``_shape``,
  ``low``, ``high``: the attributes SB3 writes as text beside the pickle), the plain-JSON
  ``policy_kwargs`` (``net_arch``, ``log_std_init``, ``ortho_init``, ``activation_fn``
  absent, i.e. the default tanh), and the plain-JSON ``amr_features`` /
  ``amr_image_features`` / ``amr_residual`` / ``amr_training`` written by
  :mod:`amr_gym.train`;
- ``policy.pth`` with ``torch.load(..., weights_only=True)``, which refuses anything but
  tensors and plain containers;

rebuilds the policy from them and loads the weights strictly (every key and shape must
match). Three kinds of policy are rebuilt, told apart by data alone:

- ``"mlp"``: SB3's ``ActorCriticPolicy`` (an MLP for a Box observation and a Box action);
- ``"cnn"``: SB3's ``ActorCriticCnnPolicy`` whose ``policy_kwargs`` name the feature
  extractor :class:`amr_gym.baselines.learned_cnn.SmallCNN`: SB3 writes such a
  ``policy_kwargs`` as a pickle, with each entry beside it as JSON or, for the class, as
  the text ``"<class 'amr_gym.baselines.learned_cnn.SmallCNN'>"``; that exact text is
  mapped to the class here (an allowlist of one; the pickle is never decoded), every
  other entry must be JSON of the expected type. The observation must be a ``uint8``
  image box, whose ``low`` / ``high`` SB3 prints abridged (``...``): every number printed
  must be 0 (resp. 255), and the box is rebuilt as ``Box(0, 255)``;
- ``"recurrent"``: sb3-contrib's ``RecurrentActorCriticPolicy`` (weights with
  ``lstm_actor.*``), with ``lstm_hidden_size``, ``n_lstm_layers``, ``shared_lstm``,
  ``enable_critic_lstm`` as plain JSON (needs sb3-contrib installed).

A zip of any other kind (another algorithm, another custom network or feature
extractor, non-Box spaces) is refused with :class:`UnsafeModelError`, which names the
opt-in: ``load_model(..., unsafe=True)`` (CLI ``--unsafe-load``) runs the full
``PPO.load``, executing whatever the zip's pickles contain. The ``:serialized:`` strings
are never decoded.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

#: Keys of ``policy_kwargs`` the safe loader understands, by kind of policy.
SAFE_POLICY_KWARGS = frozenset({"net_arch", "log_std_init", "ortho_init"})
_KIND_KWARGS = {
    "mlp": SAFE_POLICY_KWARGS,
    "cnn": SAFE_POLICY_KWARGS
    | {"features_extractor_class", "features_extractor_kwargs", "share_features_extractor"},
    "recurrent": SAFE_POLICY_KWARGS
    | {"lstm_hidden_size", "n_lstm_layers", "shared_lstm", "enable_critic_lstm"},
}
_LABELS = {"mlp": "an MLP", "cnn": "a CNN", "recurrent": "a recurrent"}
#: The one custom feature extractor a zip may name, by the text SB3 writes for it.
SAFE_EXTRACTORS = {"<class 'amr_gym.baselines.learned_cnn.SmallCNN'>": "SmallCNN"}
_TYPES = {
    "log_std_init": (int, float),
    "ortho_init": (bool,),
    "share_features_extractor": (bool,),
    "lstm_hidden_size": (int,),
    "n_lstm_layers": (int,),
    "shared_lstm": (bool,),
    "enable_critic_lstm": (bool,),
}


#: Most members a model zip may have (SB3 writes six).
MAX_ZIP_MEMBERS = 64
#: Largest uncompressed size of one member, bytes (the shipped pixel policy's weights are
#: 0.6 MB; an MLP of 4 x 1024 units is 17 MB).
MAX_MEMBER_BYTES = 256 * 2**20
#: Largest uncompressed size of all members together, bytes.
MAX_ZIP_BYTES = 512 * 2**20


class UnsafeModelError(ValueError):
    """The zip cannot be loaded without unpickling (or is not an SB3 PPO zip)."""


class ZipLimitError(UnsafeModelError):
    """The zip has too many members or a member too large once decompressed."""


def check_zip_limits(path: str | Path, archive: zipfile.ZipFile | None = None) -> None:
    """Refuse a zip whose directory declares more than :data:`MAX_ZIP_MEMBERS` members,
    a member larger than :data:`MAX_MEMBER_BYTES` or a total beyond :data:`MAX_ZIP_BYTES`
    once decompressed. Reads only the central directory: nothing is decompressed.

    A zip may not lie its way past this: :mod:`zipfile` stops decompressing a member at
    its declared size (and a member that decompresses to more or less fails its CRC).

    Raises:
        ZipLimitError: a limit is exceeded.
        UnsafeModelError: not a readable zip.
    """
    if archive is None:
        try:
            with zipfile.ZipFile(path) as opened:
                check_zip_limits(path, opened)
        except (zipfile.BadZipFile, OSError) as exc:
            raise UnsafeModelError(f"{path}: not a readable zip: {exc}") from exc
        return
    members = archive.infolist()
    if len(members) > MAX_ZIP_MEMBERS:
        raise ZipLimitError(
            f"{path}: {len(members)} members in the zip, more than the {MAX_ZIP_MEMBERS} a "
            "model zip may have (SB3 writes six)"
        )
    for info in members:
        if info.file_size > MAX_MEMBER_BYTES:
            raise ZipLimitError(
                f"{path}: member {info.filename!r} decompresses to {info.file_size:,} bytes "
                f"({info.compress_size:,} in the zip), more than the limit of "
                f"{MAX_MEMBER_BYTES:,} bytes per member (a decompression bomb?)"
            )
    total = sum(info.file_size for info in members)
    if total > MAX_ZIP_BYTES:
        raise ZipLimitError(
            f"{path}: the members decompress to {total:,} bytes in all, more than the limit "
            f"of {MAX_ZIP_BYTES:,} bytes"
        )


_HINT = "; loading it fully executes code stored in the file: only with --unsafe-load"


def _space(data: dict[str, Any], key: str):
    import gymnasium as gym

    entry = data.get(key)
    if not isinstance(entry, dict) or "box.Box" not in str(entry.get(":type:", "")):
        raise UnsafeModelError(f"{key} is not a gymnasium Box{_HINT}")
    try:
        shape = tuple(int(n) for n in entry["_shape"])
        dtype = np.dtype(str(entry["dtype"]))
        if dtype == np.uint8 and len(shape) == 3:
            return _image_box(entry, shape, key)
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


def _image_box(entry: dict[str, Any], shape: tuple[int, ...], key: str):
    """A ``uint8`` image box ``[0, 255]``, if every number SB3 printed of it says so."""
    import gymnasium as gym

    for side, value in (("low", "0"), ("high", "255")):
        numbers = re.findall(r"[^\s\[\].]+", str(entry.get(side, "")))
        if not numbers or any(n != value for n in numbers):
            raise UnsafeModelError(
                f"{key}: a uint8 image box must have {side} = {value} everywhere{_HINT}"
            )
    return gym.spaces.Box(0, 255, shape=shape, dtype=np.uint8)


def _policy_kwargs(data: dict[str, Any], kind: str) -> dict[str, Any]:
    kwargs = data.get("policy_kwargs", {})
    if not isinstance(kwargs, dict):
        raise UnsafeModelError(f"policy_kwargs is not a JSON object{_HINT}")
    if ":serialized:" in kwargs:  # SB3 pickled it; its entries are beside it as JSON/text
        if kind != "cnn":
            raise UnsafeModelError(f"policy_kwargs hold Python objects (e.g. a custom net){_HINT}")
        kwargs = {k: v for k, v in kwargs.items() if not k.startswith(":")}
    unknown = set(kwargs) - _KIND_KWARGS[kind]
    if unknown:
        raise UnsafeModelError(
            f"policy_kwargs {sorted(unknown)} are not understood for a {kind} policy{_HINT}"
        )
    for name, types in _TYPES.items():
        if name in kwargs and (
            not isinstance(kwargs[name], types)
            or (bool not in types and isinstance(kwargs[name], bool))
        ):
            raise UnsafeModelError(f"policy_kwargs {name} = {kwargs[name]!r} is not plain{_HINT}")
    if "net_arch" in kwargs and not _is_net_arch(kwargs["net_arch"]):
        raise UnsafeModelError(f"policy_kwargs net_arch = {kwargs['net_arch']!r}{_HINT}")
    if kind == "cnn":
        extractor = kwargs.get("features_extractor_class")
        if extractor not in SAFE_EXTRACTORS:
            raise UnsafeModelError(
                f"feature extractor {str(extractor)[:80]!r} is not one the safe loader "
                f"knows ({', '.join(SAFE_EXTRACTORS)}){_HINT}"
            )
        from amr_gym.baselines.learned_cnn import SmallCNN

        kwargs["features_extractor_class"] = {"SmallCNN": SmallCNN}[SAFE_EXTRACTORS[extractor]]
        extra = kwargs.get("features_extractor_kwargs", {})
        if not isinstance(extra, dict) or set(extra) - {"features_dim"}:
            raise UnsafeModelError(f"features_extractor_kwargs = {extra!r}{_HINT}")
        dim = extra.get("features_dim", 64)
        if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
            raise UnsafeModelError(f"features_dim = {dim!r} is not a positive integer{_HINT}")
    return dict(kwargs)


def _is_net_arch(value) -> bool:
    def layers(v) -> bool:
        return isinstance(v, list) and all(
            isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in v
        )

    if isinstance(value, dict):
        return set(value) <= {"pi", "vf"} and all(layers(v) for v in value.values())
    return layers(value)


def _kind(data: dict[str, Any], state: dict[str, Any]) -> str:
    """``"recurrent"`` (LSTM weights), ``"cnn"`` (a feature extractor named) or ``"mlp"``."""
    if any(k.startswith("lstm_actor.") for k in state):
        return "recurrent"
    kwargs = data.get("policy_kwargs")
    if isinstance(kwargs, dict) and "features_extractor_class" in kwargs:
        return "cnn"
    return "mlp"


def _policy_class(kind: str):
    if kind == "recurrent":
        try:
            from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
        except ImportError as exc:
            raise UnsafeModelError(
                "a RecurrentPPO zip needs sb3-contrib (pip install 'amr-gym[train]')"
            ) from exc
        return RecurrentActorCriticPolicy
    from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy

    return ActorCriticCnnPolicy if kind == "cnn" else ActorCriticPolicy


class SafeModel:
    """What the leaderboard needs of an SB3 model: spaces, ``predict`` and the amr-gym
    attributes, from :func:`load_safe`.
    """

    def __init__(self, policy, data: dict[str, Any], kind: str = "mlp") -> None:
        self.policy = policy
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space
        #: ``"mlp"``, ``"cnn"`` or ``"recurrent"`` (see the module docstring).
        self.kind = kind
        from amr_gym.baselines.forward import Forward, supports

        self._forward = Forward(policy) if supports(policy) else None
        for key in ("amr_features", "amr_image_features", "amr_residual", "amr_training"):
            value = data.get(key)
            if isinstance(value, dict) and ":serialized:" not in value:
                setattr(self, key, value)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        """As ``BaseAlgorithm.predict`` (it delegates to the policy); deterministic, on one
        observation or a batch, through :class:`~amr_gym.baselines.forward.Forward` (the
        same actions bit for bit, without ``predict``'s overhead).
        """
        if self._forward is not None:
            out = self._forward(observation, state, episode_start, deterministic)
            if out is not None:
                return out
        return self.policy.predict(observation, state, episode_start, deterministic)


def load_safe(path: str | Path) -> SafeModel:
    """An SB3 PPO (or RecurrentPPO) zip's policy, read as data only (see the module
    docstring).

    Raises:
        ZipLimitError: too many members, or one too large (:func:`check_zip_limits`),
            refused before anything is decompressed.
        UnsafeModelError: the zip is not one of the kinds readable without pickles.
    """
    import torch

    try:
        with zipfile.ZipFile(path) as archive:
            check_zip_limits(path, archive)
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
    if data.get("use_sde"):
        raise UnsafeModelError(f"{path}: gSDE policies are not supported{_HINT}")
    try:
        state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise UnsafeModelError(
            f"{path}: policy.pth holds more than tensors ({type(exc).__name__}){_HINT}"
        ) from exc
    if not isinstance(state, dict):
        raise UnsafeModelError(f"{path}: policy.pth is not a state dict{_HINT}")
    kind = _kind(data, state)
    kwargs = _policy_kwargs(data, kind)
    obs_space = _space(data, "observation_space")
    action_space = _space(data, "action_space")
    if (kind == "cnn") != (obs_space.dtype == np.uint8 and len(obs_space.shape) == 3):
        raise UnsafeModelError(
            f"{path}: a {kind} policy on observations {obs_space.dtype} {obs_space.shape}{_HINT}"
        )
    try:
        policy = _policy_class(kind)(obs_space, action_space, lambda _: 0.0, **kwargs)
        policy.load_state_dict(state, strict=True)
    except (RuntimeError, TypeError, ValueError, AssertionError) as exc:
        raise UnsafeModelError(
            f"{path}: the weights do not fit {_LABELS[kind]} PPO policy with "
            f"net_arch={kwargs.get('net_arch')}: {str(exc).splitlines()[0]}{_HINT}"
        ) from exc
    policy.set_training_mode(False)
    return SafeModel(policy, data, kind)
