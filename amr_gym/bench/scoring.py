"""Metrics of an episode and of a set of episodes, and atomic result files.

This module imports no gymnasium.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

#: Metrics averaged over episodes by :func:`aggregate`.
METRICS: tuple[str, ...] = (
    "completion",
    "completed",
    "lap_time_s",
    "rms_error_px",
    "max_error_px",
    "rms_dv",
    "smoothness_dv",
)

#: Columns of a per-episode row, in order.
EPISODE_COLUMNS: tuple[str, ...] = (
    ("policy", "track", "plant", "seed") + METRICS + ("steps", "return", "end")
)


def episode_metrics(
    errors_px: Sequence[float],
    dvs: Sequence[float],
    *,
    completion: float,
    completed: bool,
    lap_time_s: float | None,
) -> dict[str, float]:
    """Scores of one episode.

    Args:
        errors_px: centroid minus reference after each step, pixels.
        dvs: applied dV at each step, volts.
        completion: fraction of the laps driven before the episode ended, in [0, 1].
        completed: whether all laps were driven.
        lap_time_s: time of the first lap, or None if it was not completed.

    Returns:
        completion, completed (0 or 1), lap_time_s (NaN if none), rms_error_px,
        max_error_px, rms_dv (control effort), smoothness_dv (mean |dV[k] - dV[k-1]|).
    """
    e = np.asarray(errors_px, dtype=np.float64)
    u = np.asarray(dvs, dtype=np.float64)
    if e.size == 0 or e.shape != u.shape:
        raise ValueError(f"need equal, non-empty error and dV records, got {e.shape} and {u.shape}")
    return {
        "completion": float(completion),
        "completed": float(bool(completed)),
        "lap_time_s": math.nan if lap_time_s is None else float(lap_time_s),
        "rms_error_px": float(np.sqrt(np.mean(e * e))),
        "max_error_px": float(np.max(np.abs(e))),
        "rms_dv": float(np.sqrt(np.mean(u * u))),
        "smoothness_dv": float(np.mean(np.abs(np.diff(u, prepend=0.0)))),
    }


def aggregate(rows: Iterable[Mapping[str, object]]) -> dict[str, float]:
    """Mean of each metric over episodes (NaN lap times are skipped), plus ``episodes``."""
    rows = list(rows)
    out: dict[str, float] = {"episodes": float(len(rows))}
    for key in METRICS:
        values = np.array([float(r[key]) for r in rows], dtype=np.float64)  # type: ignore[arg-type]
        finite = values[np.isfinite(values)]
        out[key] = float(np.mean(finite)) if finite.size else math.nan
    return out


def write_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` all or nothing (:func:`amr_gym.utils.atomic.write_text`)."""
    from amr_gym.utils import atomic

    return atomic.write_text(path, text)


def to_csv(rows: Sequence[Mapping[str, object]], columns: Sequence[str]) -> str:
    """Rows as CSV text with the given columns (floats with 6 significant digits)."""
    buf = io.StringIO()
    writer = csv.DictWriter(
        buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n"
    )
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _fmt(row.get(k)) for k in columns})
    return buf.getvalue()


def to_json(data: object) -> str:
    """JSON text with NaN and infinities written as null (strict JSON)."""
    return json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n"


def _fmt(value: object) -> object:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return value


def _jsonable(value: object) -> object:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
