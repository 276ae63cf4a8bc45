"""The vector env's ``info`` in Gymnasium's vector conventions (every key of the scalar
env's info as an array of N values with its ``_key`` mask), and its small helpers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from amr_gym import paper
from amr_gym.plants import _batch_kernels as bk

#: The reward terms, in the order of the batch kernel's columns.
TERMS = ("progress", "tracking", "effort", "failure")


def batched_info(env, mask: np.ndarray | None = None, reset=None) -> dict[str, Any]:
    """The scalar env's info of every sub-env of ``env`` (an
    :class:`~amr_gym.envs.amr_track_vector.AMRTrackVectorEnv`), or of those of ``mask``;
    the sub-envs of ``reset`` have just been reset (their ``conditions``, if drawn, and
    ``disturbances``, their floor's, if the env draws floors).
    """
    mask = np.ones(env.num_envs, dtype=np.bool_) if mask is None else mask
    s = env._state
    cols = (bk.KS, bk.KLAT, bk.KHE) if env._kinematic else (bk.IS, bk.ILAT, bk.IHE)
    lap_length = env._packed.tracks.lap_length[env._track_id]
    n_laps = env._n_laps
    frac = env._lap[:, bk.LPROGRESS] / lap_length - n_laps
    lap_progress = np.where(n_laps >= env.laps, 1.0, clip01(frac))
    total = clip01(env._lap[:, bk.LPROGRESS] / (env.laps * lap_length))
    centroid, visible = env._scored()
    values = {
        "centroid_px": centroid,
        "tracking_error_px": centroid - paper.REFERENCE_PX,
        "lateral_error_m": s[:, cols[1]],
        "heading_error_rad": s[:, cols[2]],
        "s_m": s[:, cols[0]],
        "line_visible": visible,
        "lap_progress": lap_progress,
        "total_progress": total,
        "laps_completed": n_laps,
        "lap_times": env._lap_tuples,
        "dv": env._dv,
    }
    if env._v1:  # what the camera delivered (AMRTrack-v1)
        values["sensor_centroid_px"] = env._centroid
        values["line_detected"] = env._visible
    info: dict[str, Any] = {}
    full = bool(mask.all())
    for key, value in values.items():
        info[key] = value.copy() if full else masked(value, mask)
        info[f"_{key}"] = mask.copy()
    terms: dict[str, Any] = {}
    for k, key in enumerate(TERMS):
        terms[key] = env._terms[:, k].copy() if full else masked(env._terms[:, k], mask)
        terms[f"_{key}"] = mask.copy()
    info["reward_terms"], info["_reward_terms"] = terms, mask.copy()
    if reset is not None and env._drawn.any():
        drawn = reset & env._drawn
        if drawn.any():
            info["conditions"], info["_conditions"] = masked(env._world_info, drawn), drawn
    if reset is not None and (env.disturbances is not None or env._frame_cameras is not None):
        floors = reset & np.array([f is not None for f in env._floor_info], dtype=np.bool_)
        if floors.any():  # the scalar env's reset info["disturbances"]
            info["disturbances"], info["_disturbances"] = masked(env._floor_info, floors), floors
    return info


def autoreset_mode(value) -> AutoresetMode:
    """An :class:`AutoresetMode`, its value (``"NextStep"``) or its name (``"next_step"``)."""
    if isinstance(value, AutoresetMode):
        return value
    for mode in AutoresetMode:
        if isinstance(value, str) and value in (mode.value, mode.name, mode.name.lower()):
            return mode
    allowed = ", ".join(f"{m.name.lower()!r}" for m in AutoresetMode)
    raise ValueError(f"unknown autoreset_mode {value!r}: expected an AutoresetMode or {allowed}")


def clip01(x: np.ndarray) -> np.ndarray:
    """``min(max(x, 0.0), 1.0)`` element-wise, with Python's semantics."""
    x = np.where(0.0 > x, 0.0, x)
    return np.where(1.0 < x, 1.0, x)


def masked(value: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A fresh copy of ``value`` with the entries outside ``mask`` zeroed (None)."""
    out = value.copy()
    if not mask.all():
        out[~mask] = None if out.dtype == object else 0
    return out
