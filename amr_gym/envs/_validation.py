"""Checks of what a user passes to the env: constructor arguments, actions, reset options.

One module for both envs, :class:`~amr_gym.envs.amr_track.AMRTrackEnv` and the native
vector env :class:`~amr_gym.envs.amr_track_vector.AMRTrackVectorEnv`: the vector env
refuses every action, seed and call the scalar env refuses, with the same messages (a
sub-env's action with the scalar message and ``for sub-env i``).

Each check names the bad value and what is allowed. Integers are Python or numpy integers,
never ``bool``; numbers are those or Python / numpy floats, never ``bool``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

import gymnasium as gym
import numpy as np

#: numpy dtype kinds of a real number: signed and unsigned integers, floating point.
_REAL_KINDS = "iuf"


#: Not numbers, though numpy's ``timedelta64`` subclasses ``np.signedinteger``.
_NOT_NUMBERS = (bool, np.bool_, np.timedelta64, np.datetime64)


def is_integer(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer (``bool`` and ``timedelta64`` are
    not).
    """
    return isinstance(value, (int, np.integer)) and not isinstance(value, _NOT_NUMBERS)


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real Python or numpy number (``bool`` and ``timedelta64``
    are not).
    """
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, _NOT_NUMBERS
    )


def check_integer(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    """``value`` as an ``int`` if it is an integer in ``[lo, hi]``, else ``ValueError``."""
    if not is_integer(value) or value < lo or (hi is not None and value > hi):
        allowed = f">= {lo}" if hi is None else f">= {lo} and <= {hi}"
        raise ValueError(f"{name} must be an integer {allowed}, got {value!r}")
    return int(value)


def check_range(name: str, value: Any, lo: float, hi: float, upper_open: bool = False) -> float:
    """``value`` as a ``float`` if it is a finite number in ``[lo, hi]`` (or ``[lo, hi)``)."""
    ok = is_number(value) and math.isfinite(float(value)) and lo <= float(value)
    ok = ok and (float(value) < hi if upper_open else float(value) <= hi)
    if not ok:
        bracket = ")" if upper_open else "]"
        raise ValueError(f"{name} must be a number in [{lo}, {hi}{bracket}, got {value!r}")
    return float(value)


def parameters(name: str, value: Any, cls: type) -> Any:
    """The dataclass ``cls`` from ``value``: ``None`` (the defaults), an instance, or a
    non-empty dict of its fields (what ``EnvSpec.to_json`` keeps of it).

    Raises:
        TypeError: any other type.
        ValueError: an empty dict, or one with a key that is not a field.
    """
    if value is None or isinstance(value, cls):
        return value
    if isinstance(value, dict):
        fields = [f.name for f in dataclasses.fields(cls)]
        if not value:
            raise ValueError(
                f"{name}={{}} is empty: pass None for the default {cls.__name__}, or give "
                f"some of its fields ({', '.join(fields)})"
            )
        unknown = [key for key in value if key not in fields]
        if unknown:
            raise ValueError(
                f"unknown {cls.__name__} field(s) in {name}: {', '.join(map(repr, unknown))}; "
                f"expected some of {', '.join(fields)}"
            )
        return cls(**value)
    raise TypeError(
        f"{name} must be None, a {cls.__name__} or a dict of its fields, "
        f"got {type(value).__name__} {value!r}"
    )


def action_to_dv(action: Any) -> float:
    """``dV`` from an action that is a real number: a Python or numpy int or float, or an
    array (or list, tuple) of shape ``(1,)`` or ``()`` with an integer or floating dtype.
    Not clipped.

    Raises:
        TypeError: anything else (None, str, bytes, bool, complex, datetime, range,
            object or masked arrays, ...).
        ValueError: another shape, or a NaN or infinite value.
    """
    if action is None:
        raise TypeError("action must be a number, got None")
    if is_number(action):
        try:
            dv = float(action)
        except OverflowError:
            dv = math.inf
    else:
        if isinstance(action, (str, bytes, bytearray, range, dict, set, numbers.Complex)):
            raise TypeError(_not_real(action))
        if isinstance(action, np.ma.MaskedArray):
            raise TypeError(
                "action must not be a masked array (a masked value has no dV): "
                "pass np.ma.filled(action, value)"
            )
        try:
            arr = np.asarray(action)
        except (TypeError, ValueError) as exc:
            raise TypeError(_not_real(action)) from exc
        if arr.dtype.kind not in _REAL_KINDS:
            raise TypeError(_not_real(action, arr.dtype))
        if arr.shape not in ((1,), ()):
            raise ValueError(f"action must have shape (1,) (dV in volts), got shape {arr.shape}")
        dv = float(arr.reshape(()))
    if not math.isfinite(dv):
        raise ValueError(f"action must be finite, got {dv!r}")
    return dv


def _not_real(action: Any, dtype: np.dtype | None = None) -> str:
    what = type(action).__name__ if dtype is None else f"{type(action).__name__} of dtype {dtype}"
    return (
        f"action must be a real number (dV in volts): an int or float, or an array of shape "
        f"(1,) of an integer or floating dtype; got {what} {action!r}"
    )


def check_reset_options(options: Any, known: frozenset[str]) -> None:
    """``reset(options=...)`` is None or a dict whose keys are all in ``known``."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise TypeError(f"options must be None or a dict, got {type(options).__name__}")
    unknown = sorted(map(repr, set(options) - known))
    if unknown:
        allowed = ", ".join(sorted(known)) if known else "none: reset takes no options yet"
        raise ValueError(f"unknown reset option(s) {', '.join(unknown)}; known options: {allowed}")


def check_reset_mask(mask: Any, num_envs: int) -> np.ndarray:
    """The vector env's ``options["reset_mask"]``: a numpy bool array of shape
    ``(num_envs,)`` with a True value.
    """
    if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_):
        raise TypeError(
            f"options['reset_mask'] must be a numpy bool array, got {type(mask).__name__} {mask!r}"
        )
    if mask.shape != (num_envs,) or not mask.any():
        raise ValueError(
            f"options['reset_mask'] must have shape ({num_envs},) and a True value, got "
            f"shape {mask.shape}"
        )
    return mask


def _seed_ok(seed: Any) -> bool:
    return is_integer(seed) and seed >= 0


def check_seed(seed: Any) -> int | None:
    """A reset seed: None or an integer >= 0 (Python or numpy, never ``bool``)."""
    if seed is None:
        return None
    if not _seed_ok(seed):
        raise TypeError(f"seed must be None or an integer >= 0, got {type(seed).__name__} {seed!r}")
    return int(seed)


def vector_seeds(seed: Any, num_envs: int) -> list[int | None]:
    """The vector env's ``reset(seed=...)`` as one seed per sub-env: None (each sub-env's
    generator goes on, or starts from entropy), an integer ``s`` (sub-env i gets ``s + i``)
    or a list of ``num_envs`` values, each None or an integer >= 0.

    Raises:
        TypeError: anything else (a bool, a float, a tuple, an array, ...).
        ValueError: a list of another length.
    """
    if seed is None:
        return [None] * num_envs
    if _seed_ok(seed):
        return [int(seed) + i for i in range(num_envs)]
    if not isinstance(seed, list):
        raise TypeError(
            f"seed must be None, an integer >= 0 or a list of {num_envs} seeds (each None or "
            f"an integer >= 0), got {type(seed).__name__} {seed!r}"
        )
    if len(seed) != num_envs:
        raise ValueError(f"a list of seeds needs one per sub-env ({num_envs}), got {len(seed)}")
    for i, s in enumerate(seed):
        if s is not None and not _seed_ok(s):
            raise TypeError(
                f"seed[{i}] must be None or an integer >= 0, got {type(s).__name__} {s!r}"
            )
    return [None if s is None else int(s) for s in seed]


def lifecycle_error(what: str, phase: str, owner: str) -> Exception:
    """The error of calling ``what`` on ``owner`` (an env's class name) outside a running
    episode: ``phase`` is ``"new"`` (before the first reset), ``"closed"`` or ``"ended"``.
    """
    if phase == "closed":
        return gym.error.ClosedEnvironmentError(
            f"{what}() on a closed {owner}: call reset() to start a new episode"
        )
    if phase == "new":
        return gym.error.ResetNeeded(f"{what}() before reset(): call reset() first")
    return gym.error.ResetNeeded(
        f"{what}() after the episode terminated (lap count reached or line lost): "
        "call reset() to start a new episode"
    )


def actions_to_dv(actions: Any, num_envs: int) -> np.ndarray:
    """The vector env's ``dV`` of each sub-env, float64 ``(num_envs,)``, not clipped, from
    an array (or nested list) of shape ``(num_envs, 1)`` or ``(num_envs,)`` of real numbers.

    A batch of a real dtype is checked at once; anything else row by row with
    :func:`action_to_dv`, so that each sub-env's action is refused exactly as the scalar
    env refuses it, its message followed by ``for sub-env i``.

    Raises:
        TypeError: a row that is not a real number (a string, a bool, a complex,
            datetime or object value, None...), a masked array, or a batch that is not
            an array or a list (None, a number, a string, a dict...).
        ValueError: another shape, or a NaN or infinite value.
    """
    shape = f"({num_envs}, 1)"
    if isinstance(actions, np.ma.MaskedArray):
        raise TypeError(
            "actions must not be a masked array (a masked value has no dV): "
            "pass np.ma.filled(actions, value)"
        )
    if not isinstance(actions, (np.ndarray, list, tuple)):
        raise TypeError(
            f"actions must be an array of shape {shape} of real numbers (dV in volts, one row "
            f"per sub-env), got {type(actions).__name__} {actions!r}"
        )
    if isinstance(actions, (list, tuple)):  # numpy would cast a bool or str row silently
        for i, row in enumerate(actions):
            if not _plain_real(row):
                _sub_env_dv(row, i)
    arr: np.ndarray | None
    try:
        arr = np.asarray(actions)
    except (TypeError, ValueError, OverflowError):  # ragged nested lists
        arr = None
    if arr is not None and arr.dtype.kind in _REAL_KINDS:
        if arr.shape == (num_envs,):
            arr = arr[:, None]
        if arr.shape != (num_envs, 1):
            raise ValueError(f"actions must have shape {shape} (dV in volts), got {arr.shape}")
        dv = arr[:, 0].astype(np.float64)
        bad = ~np.isfinite(dv)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"action must be finite, got {float(dv[i])!r} for sub-env {i}")
        return dv
    rows = list(actions) if arr is None or arr.ndim > 0 else []
    if len(rows) != num_envs:
        got = "ragged rows" if arr is None else str(arr.shape)
        raise ValueError(f"actions must have shape {shape} (dV in volts), got {got}")
    return np.array([_sub_env_dv(row, i) for i, row in enumerate(rows)])


def _plain_real(row: Any) -> bool:
    """Whether a row of a list of actions is plainly one real number (the fast check)."""
    if type(row) is np.ndarray:
        return row.dtype.kind in _REAL_KINDS and row.shape in ((1,), ())
    if isinstance(row, (list, tuple)):
        return len(row) == 1 and is_number(row[0])
    return is_number(row)


def _sub_env_dv(row: Any, i: int) -> float:
    """Sub-env ``i``'s dV, refused as the scalar env refuses it, ``for sub-env i``."""
    try:
        return action_to_dv(row)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{exc} for sub-env {i}") from None
