"""Load a leaderboard entry from a spec: a built-in name, ``path/to/file.py:callable``, or
an SB3 model zip.

Specs (optionally ``NAME=SPEC`` to choose the entry's name):

- ``P``, ``lead``, ``PID``, ``LQG``, ``LQG-delay``, ``PPO``: the built-in entries (``PPO``
  is the shipped model; ``LQG-delay`` the LQG designed for a longer latency,
  :mod:`amr_gym.baselines.lqg_delay`); ``PPO-DR``, ``PPO-CNN``, ``RPPO``: the shipped
  learned entries of :mod:`amr_gym.baselines.learned` (domain-randomised, pixel and
  recurrent PPO; ``PPO-CNN`` has ``obs_mode = "image"``); ``PPO-hist``, ``PPO-residual``,
  ``RPPO-hist``: the delay-covering entries of issue 22 (a history MLP trained under a
  declared world distribution, a learned correction on LQG-delay,
  :mod:`amr_gym.baselines.residual`, and a recurrent PPO trained as the history MLP;
  ``results/learned/README.md``); ``feedforward``, the diagnostic floor that
  never reads the observation (the evaluation loop gives it each episode's track:
  :mod:`amr_gym.baselines.feedforward`).
- ``path/to/file.py:obj``: ``obj`` is looked up in the file, then

  - an object with ``act`` (and optionally ``reset``) is used as the controller;
  - a class is instantiated without arguments;
  - a callable with no required arguments is a factory, called once, that returns a
    controller (or a function);
  - a callable of one argument is a stateless policy ``obs -> action``.

- ``path/to/model.zip``: a stable-baselines3 PPO model, read as data (nothing in it is
  unpickled; :mod:`amr_gym.baselines.sb3_zip`) unless ``unsafe_load=True``. If it carries
  the feature config of ``amr_gym.train.ppo`` it is run as
  :class:`amr_gym.baselines.ppo.PPOPolicy` (a RecurrentPPO zip as
  :class:`amr_gym.baselines.learned.RecurrentPolicy`, a pixel zip of
  ``amr_gym.train.learned`` as :class:`amr_gym.baselines.learned.CNNPolicy`); otherwise it must
  observe the raw ``(1,)`` centroid and act in the env's action space (or in
  ``[-1, 1]``, then scaled to the env's ``+-3.5`` V).

Errors are :class:`EntryError` naming the spec. An entry's name may not contain ``|`` or a
control character (it would break the Markdown table).
"""

from __future__ import annotations

import importlib.util
import inspect
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym import paper

_NAMED = re.compile(r"^([A-Za-z0-9_.+-]+)=(.+)$")


class EntryError(ValueError):
    """A leaderboard entry could not be loaded."""


@dataclass
class Entry:
    """A named controller for the leaderboard, and where it came from."""

    name: str
    controller: Any
    source: str


class FunctionPolicy:
    """A stateless ``obs -> action`` function behind the controller protocol."""

    def __init__(self, fn, name: str) -> None:
        self.fn = fn
        self.name = name

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The function's action."""
        return self.fn(obs)


class _ResetFree:
    """Adds a no-op ``reset`` to a controller object that lacks one."""

    def __init__(self, obj) -> None:
        self.obj = obj

    def reset(self) -> None:
        """Nothing to forget."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The wrapped object's action."""
        return self.obj.act(obs)


class RawSB3Policy:
    """An SB3 model that observes the raw centroid; deterministic actions, rescaled from
    ``[-1, 1]`` to volts when the model's action space is that box.
    """

    def __init__(self, model, name: str) -> None:
        self.model = model
        self.name = name
        low = float(np.asarray(model.action_space.low).reshape(-1)[0])
        high = float(np.asarray(model.action_space.high).reshape(-1)[0])
        self.scale = paper.DV_MAX if (low, high) == (-1.0, 1.0) else 1.0

    def reset(self) -> None:
        """Stateless (an MLP on one frame)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for the observed centroid."""
        obs = np.asarray(obs, dtype=np.float32).reshape(1)
        action, _ = self.model.predict(obs, deterministic=True)
        return (np.asarray(action, dtype=np.float32).reshape(1) * self.scale).astype(np.float32)


def builtin_entries() -> dict[str, Any]:
    """Factories of the built-in entries, by name."""
    from amr_gym.baselines.classical import LeadCompensator, PController
    from amr_gym.baselines.feedforward import FeedforwardController
    from amr_gym.baselines.lqg import LQGController
    from amr_gym.baselines.lqg_delay import LQGDelayController
    from amr_gym.baselines.pid import PIDController

    def ppo():
        from amr_gym.baselines.ppo import shipped_policy

        return shipped_policy()

    def learned(name: str):
        def factory():
            from amr_gym.baselines import learned

            return {
                "PPO-DR": learned.shipped_dr,
                "PPO-CNN": learned.shipped_cnn,
                "RPPO": learned.shipped_rppo,
                "PPO-hist": learned.shipped_hist,
                "PPO-residual": learned.shipped_residual,
                "RPPO-hist": learned.shipped_rppo_hist,
            }[name]()

        return factory

    return {
        "P": PController,
        "lead": LeadCompensator,
        "PID": PIDController,
        "LQG": LQGController,
        "PPO": ppo,
        "feedforward": FeedforwardController,
        "PPO-DR": learned("PPO-DR"),
        "PPO-CNN": learned("PPO-CNN"),
        "RPPO": learned("RPPO"),
        "LQG-delay": LQGDelayController,
        "PPO-hist": learned("PPO-hist"),
        "PPO-residual": learned("PPO-residual"),
        "RPPO-hist": learned("RPPO-hist"),
    }


#: The built-in entries that need the ``train`` extra (torch, stable-baselines3).
LEARNED_ENTRIES: tuple[str, ...] = (
    "PPO",
    "PPO-DR",
    "PPO-CNN",
    "RPPO",
    "PPO-hist",
    "PPO-residual",
    "RPPO-hist",
)


def train_extra_missing() -> str | None:
    """Why the learned entries cannot load here (the ``train`` extra is not installed:
    torch or stable-baselines3 does not import), or None.
    """
    try:
        import torch  # noqa: F401, I001  (torch first: the module a base install lacks)
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


def canonical_spec(spec: str) -> str:
    """``spec`` with a built-in entry's name spelled as the registry spells it, matched
    case-insensitively (``ppo`` is ``PPO``, ``Lead`` is ``lead``); anything else as given.
    """
    name, bare = split_spec(spec)
    if bare in builtin_entries() or bare.endswith(".zip") or ":" in bare:
        return spec
    folded = {key.casefold(): key for key in builtin_entries()}
    match = folded.get(bare.casefold())
    if match is None:
        return spec
    return match if name is None else f"{name}={match}"


def split_spec(spec: str) -> tuple[str | None, str]:
    """``(name, spec)`` of ``NAME=SPEC`` (``name`` None when the spec gives no name)."""
    match = _NAMED.match(spec)
    if match and not Path(spec).exists():
        return match.group(1), match.group(2)
    return None, spec


def entry_name(spec: str) -> str:
    """The name :func:`load_entry` gives the entry of ``spec`` (nothing is loaded).

    Raises:
        EntryError: the name holds ``|``, a line break or another control character,
            which would break the Markdown and CSV tables.
    """
    name, spec = split_spec(spec)
    if name is None:
        if spec in builtin_entries():
            name = spec
        elif spec.endswith(".zip"):
            name = Path(spec).stem
        elif ":" in spec:
            file_part, _, attr = spec.rpartition(":")
            name = f"{Path(file_part).stem}:{attr}"
        else:
            name = spec
    bad = sorted({c for c in name if c == "|" or not c.isprintable()})
    if bad:
        raise EntryError(
            f"entry {name!r}: the name may not contain {', '.join(map(repr, bad))} "
            "(name it with NAME=SPEC, NAME of letters, digits and _.+-)"
        )
    return name


def load_entry(spec: str, *, unsafe_load: bool = False) -> Entry:
    """An :class:`Entry` from a spec (see the module docstring).

    ``unsafe_load``: load a model zip with SB3's full loader, which executes code stored
    in the file (by default a zip is read as data only).
    """
    label = entry_name(spec)
    name, spec = split_spec(spec)
    builtins = builtin_entries()
    if spec in builtins:
        try:
            controller = builtins[spec]()
        except ImportError as exc:
            if spec in LEARNED_ENTRIES:
                raise EntryError(
                    f"entry {spec!r} needs the 'train' extra: pip install 'amr-gym[train]' "
                    f"({type(exc).__name__}: {exc})"
                ) from exc
            raise EntryError(
                f"entry {spec!r}: could not be built: {type(exc).__name__}: {exc}"
            ) from exc
        except Exception as exc:
            raise EntryError(
                f"entry {spec!r}: could not be built: {type(exc).__name__}: {exc}"
            ) from exc
        return Entry(label, controller, "built-in")
    if spec.endswith(".zip"):
        return _load_zip(spec, label, unsafe_load)
    if ":" in spec:
        return _load_callable(spec, label)
    import difflib

    folded = {key.casefold(): key for key in builtins}
    close = difflib.get_close_matches(spec.casefold(), list(folded), n=1, cutoff=0.6)
    hint = f" (did you mean {folded[close[0]]!r}?)" if close else ""
    raise EntryError(
        f"entry {spec!r}: expected one of {', '.join(builtins)}, "
        f"'path/to/file.py:callable' or 'path/to/model.zip'{hint}"
    )


def _load_zip(spec: str, label: str, unsafe: bool = False) -> Entry:
    path = Path(spec)
    if not path.is_file():
        raise EntryError(f"entry {label!r}: no model file {spec}")
    from amr_gym.baselines.ppo import FEATURES_ATTRIBUTE, PPOPolicy, load_model
    from amr_gym.baselines.sb3_zip import UnsafeModelError

    try:
        model = load_model(path, unsafe=unsafe)
    except UnsafeModelError as exc:
        raise EntryError(f"entry {label!r}: not a loadable SB3 PPO zip: {exc}") from exc
    except Exception as exc:
        raise EntryError(
            f"entry {label!r}: {spec} is not a loadable SB3 PPO zip: {type(exc).__name__}: {exc}"
        ) from exc
    from amr_gym.baselines.learned import IMAGE_FEATURES_ATTRIBUTE, CNNPolicy, RecurrentPolicy
    from amr_gym.baselines.residual import RESIDUAL_ATTRIBUTE, ResidualPolicy

    try:
        if getattr(model, RESIDUAL_ATTRIBUTE, None) is not None:
            return Entry(label, ResidualPolicy(model, name=label), spec)
        if getattr(model, IMAGE_FEATURES_ATTRIBUTE, None) is not None:
            return Entry(label, CNNPolicy(model, name=label), spec)
        if getattr(model, "kind", None) == "recurrent":
            return Entry(label, RecurrentPolicy(model, name=label), spec)
    except ValueError as exc:
        raise EntryError(f"entry {label!r}: {exc}") from exc
    if getattr(model, FEATURES_ATTRIBUTE, None) is not None:
        return Entry(label, PPOPolicy(model, name=label), spec)
    if tuple(model.observation_space.shape) != (1,):
        raise EntryError(
            f"entry {label!r}: model observes shape "
            f"{model.observation_space.shape} and carries no feature config; "
            "expected the raw (1,) centroid"
        )
    return Entry(label, RawSB3Policy(model, label), spec)


def _load_callable(spec: str, label: str) -> Entry:
    file_part, _, attr = spec.rpartition(":")
    path = Path(file_part)
    if not path.is_file():
        raise EntryError(f"entry {label!r}: no file {file_part}")
    if not attr.isidentifier():
        raise EntryError(f"entry {label!r}: {attr!r} is not a Python name")
    module_name = f"amr_gym_user_{abs(hash(str(path.resolve())))}"
    try:
        module_spec = importlib.util.spec_from_file_location(module_name, path)
        if module_spec is None or module_spec.loader is None:
            raise ImportError(f"cannot import {path} as a module")
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[module_name] = module
        module_spec.loader.exec_module(module)
    except Exception as exc:
        raise EntryError(
            f"entry {label!r}: importing {file_part} raised {type(exc).__name__}: {exc}"
        ) from exc
    if not hasattr(module, attr):
        raise EntryError(f"entry {label!r}: {file_part} has no attribute {attr!r}")
    try:
        controller = _as_controller(getattr(module, attr), label)
    except EntryError:
        raise
    except Exception as exc:
        raise EntryError(
            f"entry {label!r}: building the controller raised {type(exc).__name__}: {exc}"
        ) from exc
    return Entry(label, controller, spec)


def _as_controller(obj, label: str, depth: int = 0):
    if hasattr(obj, "act") and not inspect.isclass(obj):
        return obj if hasattr(obj, "reset") else _ResetFree(obj)
    if inspect.isclass(obj):
        return _as_controller(obj(), label, depth + 1)
    if callable(obj):
        required = [
            p
            for p in inspect.signature(obj).parameters.values()
            if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]
        if len(required) == 1:
            return FunctionPolicy(obj, label)
        if not required and depth == 0:
            return _as_controller(obj(), label, depth + 1)
    raise EntryError(
        f"entry {label!r}: {type(obj).__name__} object is neither a "
        "controller (reset/act), a class, a factory nor a function of obs"
    )
