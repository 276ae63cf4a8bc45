"""Checks of what a user passes to the env: constructor arguments, actions, reset options.

Each check names the bad value and what is allowed. Integers are Python or numpy integers,
never ``bool``; numbers are those or Python / numpy floats, never ``bool``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

import numpy as np

#: numpy dtype kinds of a real number: signed and unsigned integers, floating point.
_REAL_KINDS = "iuf"


def is_integer(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer (``bool`` is not)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real Python or numpy number (``bool`` is not)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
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
