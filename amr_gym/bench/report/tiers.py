"""The statistics of a tiered result set, for every protocol (v2, v3).

Per tier (:class:`TierStats`): the score matrices of
:func:`amr_gym.bench.stats.score_matrices` (tasks = tracks; in a shift tier a (shift,
size, track) triple; in the paper's tier the track and the ensemble member; runs = column
``train_seed``), with the ``"bounded"`` tracking score ``1 - e / 160`` of the
lap-equivalent error ``e``; rliable interval estimates (stratified bootstrap over tasks
and runs, never over episodes), performance profiles and the probability of improvement of
every learned (and diagnostic) entry over every classical one. Across tiers: the
generalisation gap (a) - (b) with a bootstrap over the tasks of each tier
(:func:`gap`), the shift tier's robustness curves (:func:`curves`) and the two leading
entries of a tier (:func:`leading_pair`).

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from amr_gym.bench import stats
from amr_gym.bench.protocol_v2 import family_of as _v2_family
from amr_gym.bench.protocol_v2 import size_key


def task_of(row: Mapping[str, Any]) -> str:
    """The task of an episode row: its track, with the shift (a shift tier's rows) or the
    ensemble member (the paper's tier).
    """
    if row.get("shift", "") not in ("", None):
        return f"{row['shift']}={row['shift_size']}:{row['track']}"
    if row.get("member", "") not in ("", None):
        return f"{row['track']}#{row['member']}"
    return str(row["track"])


def lap_error(row: Mapping[str, Any]) -> float:
    """The lap-equivalent error of an episode row, px."""
    return float(stats.lap_equivalent_error(float(row["rms_error_px"]), float(row["completion"])))


def _mean(m: np.ndarray) -> np.ndarray:
    return np.array([np.mean(m)])


def fmt(point: float, lo: float, hi: float, digits: int, scale: float = 1.0) -> str:
    """``point [lo, hi]`` with ``digits`` decimals (times ``scale``), ``-`` if not finite."""
    if not math.isfinite(point):
        return "-"
    return f"{point * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


def csv_text(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """Rows as CSV (:func:`amr_gym.bench.scoring.to_csv`; columns: the first row's keys)."""
    if not rows:
        return ""
    from amr_gym.bench.scoring import to_csv

    return to_csv(rows, list(rows[0]) if columns is None else list(columns))


class TierStats:
    """The statistics of one tier's rows."""

    def __init__(
        self,
        tier: str,
        rows: Sequence[Mapping[str, Any]],
        reps: int,
        family: Callable[[str], str] | None = None,
    ) -> None:
        self.tier, self.rows, self.reps = tier, list(rows), reps
        self.family = family or _v2_family
        stat_rows = [{**r, "track": task_of(r)} for r in rows]
        self.sm = stats.score_matrices(stat_rows, run_key="train_seed", normalisation="bounded")
        self.entries = self.sm.entries
        self.completion = stats.interval_estimates(self.sm.scores["completion"], reps=reps)
        self.tracking = stats.interval_estimates(self.sm.scores["tracking"], reps=reps)
        self.error = stats.interval_estimates(self.sm.error_px, func=_mean, reps=reps)
        classical = [e for e in self.entries if self.family(e) == "classical"]
        self.strongest = max(classical, key=lambda e: self.tracking[0][e][2], default=None)
        self.poi = self._improvements(classical, reps)

    def _improvements(self, classical: list[str], reps: int) -> dict[str, tuple]:
        others = [e for e in self.entries if self.family(e) != "classical"]
        pairs = [(x, y) for x in others for y in classical]
        if not pairs:
            return {}
        matrices = self.sm.scores["tracking"]
        out = {}
        for x, y in pairs:
            a, b = matrices[x], matrices[y]
            n = max(len(a), len(b))
            if len(a) in (1, n) and len(b) in (1, n):
                out[f"{x},{y}"] = poi_stacked(a, b, reps)
            else:  # run counts differ: rliable's independent bootstrap (stats)
                point, ci, _ = stats.improvement_probabilities(matrices, [(x, y)], reps=reps)
                out[f"{x},{y}"] = (point[f"{x},{y}"], ci[f"{x},{y}"])
        return out

    def reference_score(self, entry: str) -> float:
        """Tier-level ``(e_P - e) / (e_P - e_best)`` (0 = P, 1 = best classical), or NaN."""
        err = {e: float(self.sm.error_px[e].mean()) for e in self.entries}
        classical = [e for e in self.entries if self.family(e) == "classical"]
        if "P" not in err or not classical:
            return math.nan
        best = min(err[c] for c in classical)
        gap = err["P"] - best
        return (err["P"] - err[entry]) / gap if gap > 1.0 else math.nan

    def summary(self) -> list[dict[str, Any]]:
        """One row per entry (CSV fields)."""
        out = []
        for e in self.entries:
            rows = [r for r in self.rows if r["policy"] == e]
            (cp, cc), (tp, tc), (ep, ec) = (
                (self.completion[0][e], self.completion[1][e]),
                (self.tracking[0][e], self.tracking[1][e]),
                (self.error[0][e], self.error[1][e]),
            )
            out.append(
                {
                    "tier": self.tier,
                    "policy": e,
                    "family": self.family(e),
                    "episodes": len(rows),
                    "tasks": len(self.sm.tasks),
                    "runs": len(self.sm.runs[e]),
                    "completed": cp[2],
                    "completed_lo": cc[0][2],
                    "completed_hi": cc[1][2],
                    "rms_error_px": float(np.nanmean([float(r["rms_error_px"]) for r in rows])),
                    "lap_error_px": ep[0],
                    "lap_error_px_lo": ec[0][0],
                    "lap_error_px_hi": ec[1][0],
                    "tracking_iqm": tp[1],
                    "tracking_iqm_lo": tc[0][1],
                    "tracking_iqm_hi": tc[1][1],
                    "tracking_gap": tp[3],
                    "tracking_gap_lo": tc[0][3],
                    "tracking_gap_hi": tc[1][3],
                    "reference_score": self.reference_score(e),
                }
            )
        return out

    def half_widths(self) -> list[str]:
        """Achieved 95 % half-widths of the mean paired error difference (power check)."""
        lines: list[str] = []
        if self.strongest is None:
            return lines
        for e in self.entries:
            if e == self.strongest:
                continue
            vt, vr, vc = stats.variance_components(
                self.sm.error_px[e], self.sm.error_px[self.strongest]
            )
            runs = max(len(self.sm.runs[e]), 1)
            hw = stats.ci_half_width(vt, vr, vc, len(self.sm.tasks), runs)
            lines.append(f"{e} - {self.strongest}: +-{hw:.1f} px")
        return lines


def mann_whitney_poi(stacked: np.ndarray) -> np.ndarray:
    """rliable's ``metrics.probability_of_improvement`` of ``stacked[..., 0]`` over
    ``stacked[..., 1]`` (runs x tasks each), vectorised over tasks: per task the
    Mann-Whitney U of X > Y (ties count one half) over ``runs^2``, averaged over tasks. The
    same number as rliable's loop of ``scipy.stats.mannwhitneyu`` per task, which costs
    about 100 us a task and resample (minutes for tier (d)'s 280 tasks).
    """
    x, y = stacked[..., 0], stacked[..., 1]
    diff = x[:, None, :] - y[None, :, :]
    u = (diff > 0).sum(axis=(0, 1)) + 0.5 * (diff == 0).sum(axis=(0, 1))
    return np.array([float(np.mean(u / (len(x) * len(y))))])


def poi_stacked(a: np.ndarray, b: np.ndarray, reps: int) -> tuple[float, np.ndarray]:
    """P(a > b) and its CI by rliable's stratified bootstrap of the pair stacked (the same
    resampled tasks for both; as :func:`amr_gym.bench.stats.improvement_probabilities`).
    """
    from rliable import library

    n = max(len(a), len(b))
    stacked = np.stack([np.repeat(a, n // len(a), 0), np.repeat(b, n // len(b), 0)], -1)
    with stats._seeded(0):
        p, ci = library.get_interval_estimates(
            {"pair": stacked}, mann_whitney_poi, reps=reps, task_bootstrap=True
        )
    return float(np.ravel(p["pair"])[0]), np.ravel(ci["pair"])


def gap(a: TierStats, b: TierStats, reps: int) -> list[dict[str, Any]]:
    """(a) - (b) per entry: completion and lap-equivalent error, with a percentile CI from
    resampling each tier's tasks independently.
    """
    rng = np.random.default_rng(0)
    out = []
    for e in a.entries:
        if e not in b.entries:
            continue
        row: dict[str, Any] = {"policy": e, "family": a.family(e)}
        for key, ma, mb in (
            ("completed", a.sm.scores["completion"][e], b.sm.scores["completion"][e]),
            ("lap_error_px", a.sm.error_px[e], b.sm.error_px[e]),
        ):
            ta, tb = ma.mean(axis=0), mb.mean(axis=0)
            ia = rng.integers(0, ta.size, (reps, ta.size))
            ib = rng.integers(0, tb.size, (reps, tb.size))
            diffs = ta[ia].mean(axis=1) - tb[ib].mean(axis=1)
            lo, hi = np.quantile(diffs, [0.025, 0.975])
            row.update(
                {f"{key}_a": ta.mean(), f"{key}_b": tb.mean(), f"{key}_gap": ta.mean() - tb.mean()}
            )
            row.update({f"{key}_gap_lo": lo, f"{key}_gap_hi": hi})
        out.append(row)
    return out


def curves(rows: Sequence[Mapping[str, Any]], tier: str, family: Callable[[str], str]) -> list:
    """The shift tier's curve points: per entry, shift and size, the number of episodes
    and the mean over tasks of laps, RMS error and lap-equivalent error.
    """
    cells: dict[tuple, list] = {}
    for r in rows:
        if r.get("tier") == tier:
            cells.setdefault((r["policy"], r["shift"], size_key(r["shift_size"])), []).append(r)
    out = []
    for (e, shift, size), rs in cells.items():
        out.append(
            {
                "policy": e,
                "family": family(e),
                "shift": shift,
                "shift_size": size,
                "episodes": len(rs),
                "completed": float(np.mean([float(r["completed"]) for r in rs])),
                "rms_error_px": float(np.nanmean([float(r["rms_error_px"]) for r in rs])),
                "lap_error_px": float(np.mean([lap_error(r) for r in rs])),
            }
        )
    return out


def leading_pair(ts: TierStats) -> dict[str, Any] | None:
    """The two entries of lowest mean lap-equivalent error on a tier, the best one's
    margin (error difference, paired bootstrap over tasks) and P(best > second) with its
    interval (rliable, tracking score); None with fewer than two entries.
    """
    err = {e: float(ts.sm.error_px[e].mean()) for e in ts.entries}
    if len(err) < 2:
        return None
    best, second = sorted(err, key=lambda e: err[e])[:2]
    a, b = ts.sm.error_px[best].mean(axis=0), ts.sm.error_px[second].mean(axis=0)
    diff = b - a
    rng = np.random.default_rng(0)
    idx = rng.integers(0, diff.size, (ts.reps, diff.size))
    lo, hi = np.quantile(diff[idx].mean(axis=1), [0.025, 0.975])
    p, ci = poi_stacked(ts.sm.scores["tracking"][best], ts.sm.scores["tracking"][second], ts.reps)
    return {
        "tier": ts.tier,
        "best": best,
        "second": second,
        "error_best": err[best],
        "error_second": err[second],
        "margin_px": float(diff.mean()),
        "margin_lo": float(lo),
        "margin_hi": float(hi),
        "poi": p,
        "poi_lo": float(ci[0]),
        "poi_hi": float(ci[1]),
        "poi_half_width": float(ci[1] - ci[0]) / 2.0,
        "tasks": len(ts.sm.tasks),
    }


__all__ = [
    "TierStats",
    "csv_text",
    "curves",
    "fmt",
    "gap",
    "lap_error",
    "leading_pair",
    "mann_whitney_poi",
    "poi_stacked",
    "task_of",
]
