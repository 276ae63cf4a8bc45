"""Tables, statistics and figures of the protocol v2 leaderboard (:func:`build`).

Per tier: the score matrices of :func:`amr_gym.bench.stats.score_matrices` (tasks = tracks;
in tier (d) a (shift, size, track) triple; in tier (e) the track and the ensemble member;
runs = column ``train_seed``), with the ``"bounded"`` tracking score ``1 - e / 160`` of the
lap-equivalent error ``e`` (:mod:`amr_gym.bench.protocol_v2` says why); rliable interval
estimates (stratified bootstrap over tasks and runs, never over episodes), performance
profiles and the probability of improvement of every learned (and diagnostic) entry over
every classical one. Across tiers: the generalisation gap (a) - (b) with a bootstrap over
the tracks of each tier, the robustness curves of tier (d) and the verdict.

This module imports no gymnasium.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.bench import stats
from amr_gym.bench.protocol_v2 import (
    PROTOCOL_VERSION,
    SHIFTS,
    TIERS,
    calibration_id,
    describe,
    family_of,
    size_key,
)

#: P(improvement) a learned entry must pass on tiers (c) and (d) (issue 14).
VERDICT_POI = 0.75
#: Where the ensemble's P and lead outcome over all robots is.
ENSEMBLE_LAPS = Path("results/conditions/ensemble_laps.csv")


def _family(name: str) -> str:
    return family_of(name)


def task_of(row: Mapping[str, Any]) -> str:
    """The task of an episode row: its track, with the shift (tier d) or member (tier e)."""
    if row.get("tier") == "d":
        return f"{row['shift']}={row['shift_size']}:{row['track']}"
    if row.get("member", "") not in ("", None):
        return f"{row['track']}#{row['member']}"
    return str(row["track"])


def _lap_error(row: Mapping[str, Any]) -> float:
    return float(stats.lap_equivalent_error(float(row["rms_error_px"]), float(row["completion"])))


def _mean(m: np.ndarray) -> np.ndarray:
    return np.array([np.mean(m)])


def _fmt(point: float, lo: float, hi: float, digits: int, scale: float = 1.0) -> str:
    if not math.isfinite(point):
        return "-"
    return f"{point * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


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
        self.family = family or _family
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
                out[f"{x},{y}"] = _poi_stacked(a, b, reps)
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


def _poi_stacked(a: np.ndarray, b: np.ndarray, reps: int) -> tuple[float, np.ndarray]:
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


def _csv(rows: Sequence[Mapping[str, Any]]) -> str:
    if not rows:
        return ""
    from amr_gym.bench.scoring import to_csv

    return to_csv(rows, list(rows[0]))


def _tier_table(ts: TierStats) -> list[str]:
    lines = [
        "| entry | family | laps completed, % | RMS error, px | lap-equivalent error, px "
        "| tracking IQM | optimality gap | score (0 = P, 1 = best classical) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in sorted(ts.summary(), key=lambda s: s["lap_error_px"]):
        ref = f"{s['reference_score']:.2f}" if math.isfinite(s["reference_score"]) else "-"
        lines.append(
            f"| {s['policy']} | {s['family']} "
            f"| {_fmt(s['completed'], s['completed_lo'], s['completed_hi'], 0, 100.0)} "
            f"| {s['rms_error_px']:.1f} "
            f"| {_fmt(s['lap_error_px'], s['lap_error_px_lo'], s['lap_error_px_hi'], 1)} "
            f"| {_fmt(s['tracking_iqm'], s['tracking_iqm_lo'], s['tracking_iqm_hi'], 3)} "
            f"| {_fmt(s['tracking_gap'], s['tracking_gap_lo'], s['tracking_gap_hi'], 3)} "
            f"| {ref} |"
        )
    return lines


def _poi_table(ts: TierStats) -> list[str]:
    if not ts.poi:
        return []
    lines = ["| X | Y | P(X > Y), tracking [95 % CI] |", "|---|---|---|"]
    for key, (p, ci) in ts.poi.items():
        x, y = key.split(",")
        lines.append(f"| {x} | {y} | {_fmt(p, ci[0], ci[1], 2)} |")
    return lines


def _ensemble_section(ts: TierStats) -> list[str]:
    lines = [
        "| entry | nominal robot: laps, % (5 seeds) | ensemble robots: laps, % "
        "| ensemble lap-equivalent error, px |",
        "|---|---|---|---|",
    ]
    for e in ts.entries:
        rows = [r for r in ts.rows if r["policy"] == e]
        nom = [float(r["completed"]) for r in rows if r.get("conditions") != "ensemble"]
        ens = [r for r in rows if r.get("conditions") == "ensemble"]
        if not ens:
            lines.append(f"| {e} | {100 * np.mean(nom):.0f} | - | - |")
            continue
        laps = 100 * np.mean([float(r["completed"]) for r in ens])
        err = np.mean([_lap_error(r) for r in ens])
        lines.append(
            f"| {e} | {100 * np.mean(nom):.0f} | {laps:.0f} ({len(ens)} robots) | {err:.1f} |"
        )
    if ENSEMBLE_LAPS.exists():
        with ENSEMBLE_LAPS.open(encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        p = np.mean([r["P end"] == "lap" for r in rows])
        lead = np.mean([r["lead end"] == "lap" for r in rows])
        both = np.mean([r["P end"] != "lap" and r["lead end"] == "lap" for r in rows])
        lines += [
            "",
            f"The paper's outcome over the whole calibration ensemble ({len(rows)} robots whose "
            f"linearisation fits `G_ol`, `{ENSEMBLE_LAPS}`, no noise): P completes the lap on "
            f"{100 * p:.0f} %, the lead on {100 * lead:.0f} %; the paper's outcome (P loses "
            f"the lap, the lead completes it) holds on {100 * both:.0f} %.",
        ]
    return lines


def _gap(a: TierStats, b: TierStats, reps: int) -> list[dict[str, Any]]:
    """(a) - (b) per entry: completion and lap-equivalent error, with a percentile CI from
    resampling each tier's tasks independently.
    """
    rng = np.random.default_rng(0)
    out = []
    for e in a.entries:
        if e not in b.entries:
            continue
        row: dict[str, Any] = {"policy": e, "family": _family(e)}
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


def _gap_table(gap: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| entry | laps (a), % | laps (b), % | gap (a) - (b), pp | error (a), px | error (b), px "
        "| gap (a) - (b), px |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in gap:
        err_gap = _fmt(g["lap_error_px_gap"], g["lap_error_px_gap_lo"], g["lap_error_px_gap_hi"], 1)
        lines.append(
            f"| {g['policy']} | {100 * g['completed_a']:.0f} | {100 * g['completed_b']:.0f} "
            f"| {_fmt(g['completed_gap'], g['completed_gap_lo'], g['completed_gap_hi'], 0, 100.0)} "
            f"| {g['lap_error_px_a']:.1f} | {g['lap_error_px_b']:.1f} "
            f"| {err_gap} |"
        )
    return lines


def curves(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Tier (d)'s curve points: per entry, shift and size, the mean over tracks."""
    out = []
    cells: dict[tuple, list] = {}
    for r in rows:
        if r.get("tier") == "d":
            cells.setdefault((r["policy"], r["shift"], size_key(r["shift_size"])), []).append(r)
    for (e, shift, size), rs in cells.items():
        err = [_lap_error(r) for r in rs]
        out.append(
            {
                "policy": e,
                "family": _family(e),
                "shift": shift,
                "shift_size": size,
                "episodes": len(rs),
                "completed": float(np.mean([float(r["completed"]) for r in rs])),
                "lap_error_px": float(np.mean(err)),
            }
        )
    return out


def _verdict(by_tier: dict[str, TierStats], curve_rows: list[dict[str, Any]]) -> list[str]:
    learned = [e for ts in by_tier.values() for e in ts.entries if _family(e) == "learned"]
    learned = list(dict.fromkeys(learned))
    need = [t for t in ("c", "d") if t in by_tier]
    if not learned or len(need) < 2:
        return ["No verdict: it needs a learned entry and tiers (c) and (d)."]
    lines, winners = [], []
    for e in learned:
        parts, wins = [], True
        for t in need:
            ts = by_tier[t]
            p, ci = ts.poi.get(f"{e},{ts.strongest}", (math.nan, (math.nan, math.nan)))
            wins = wins and p > VERDICT_POI
            parts.append(f"tier ({t}) P({e} > {ts.strongest}) = {_fmt(p, ci[0], ci[1], 2)}")
        worst = _worst_shift(e, by_tier["d"].strongest, curve_rows)
        lines.append(f"- {e}: " + "; ".join(parts) + (f"; {worst}" if worst else "") + ".")
        if wins:
            winners.append(e)
    head = (
        f"**Verdict: {', '.join(winners)} beat(s) the strongest classical entry on tiers (c) "
        f"and (d) with P(improvement) > {VERDICT_POI}.**"
        if winners
        else f"**Verdict: no learned entry beats the strongest classical entry on tiers (c) "
        f"and (d) with P(improvement) > {VERDICT_POI}.** Where each loses:"
    )
    return [head, "", *lines]


def _worst_shift(entry: str, ref: str | None, curve_rows: list[dict[str, Any]]) -> str:
    """Per shift of tier (d), the smallest size where ``entry`` completes at least 50
    points fewer laps than ``ref``.
    """
    if ref is None:
        return ""
    pts = {(c["shift"], c["shift_size"]): c for c in curve_rows if c["policy"] == entry}
    refs = {(c["shift"], c["shift_size"]): c for c in curve_rows if c["policy"] == ref}
    losses = []
    for shift, (_, unit, sizes) in SHIFTS.items():
        for size in map(size_key, sizes):
            key = (shift, size)
            if key in pts and key in refs:
                mine, theirs = pts[key]["completed"], refs[key]["completed"]
                if theirs - mine >= 0.5:
                    losses.append(
                        f"{shift} {size} {unit} ({100 * mine:.0f} % vs {100 * theirs:.0f} %)"
                    )
                    break
    if not losses:
        return f"in (d) it never completes 50 points fewer laps than {ref}"
    return f"in (d) it loses the laps {ref} keeps from " + ", ".join(losses)


def build(result, *, reps: int = 2000) -> tuple[dict[str, str], dict[str, Any]]:
    """The text files and figures of the result set (name -> text, name -> figure)."""
    from amr_gym.bench import leaderboard_v2_figures as figs

    by_tier = {}
    for t in result.tiers:
        rows = [r for r in result.rows if r.get("tier") == t]
        if rows:
            by_tier[t] = TierStats(t, rows, reps)
    curve_rows = curves(result.rows)
    texts: dict[str, str] = {}
    readme = _header(result)
    for t, ts in by_tier.items():
        tier_lines = [f"## Tier ({t}): {TIERS[t]}", "", *_tier_table(ts)]
        if t == "e":
            tier_lines += ["", *_ensemble_section(ts)]
        if ts.poi:
            tier_lines += ["", *_poi_table(ts)]
        hw = ts.half_widths()
        if hw:
            head = f"to {ts.strongest} ({len(ts.sm.tasks)} tasks): "
            tier_lines += [
                "",
                "Achieved 95 % half-width of the mean paired error difference "
                + head
                + "; ".join(hw)
                + ".",
            ]
        texts[f"tier_{t}.md"] = "\n".join([f"# Protocol v2, tier ({t})", "", *tier_lines[2:], ""])
        texts[f"tier_{t}.csv"] = _csv(ts.summary())
        readme += ["", *tier_lines]
    if "a" in by_tier and "b" in by_tier:
        gap = _gap(by_tier["a"], by_tier["b"], reps)
        texts["gap.csv"] = _csv(gap)
        readme += ["", "## Generalisation gap (a) - (b)", "", *_gap_table(gap)]
    if curve_rows:
        texts["curves.csv"] = _csv(curve_rows)
    readme += ["", "## Verdict", "", *_verdict(by_tier, curve_rows)]
    figures = figs.figures(by_tier, curve_rows)
    readme += ["", "## Files", "", "`episodes.csv` (every episode), `tier_<t>.md` and "
               "`tier_<t>.csv` (per tier), `gap.csv`, `curves.csv`; figures: "
               + ", ".join(f"`{n}`" for n in figures) + ".", ""]  # fmt: skip
    texts["README.md"] = "\n".join(readme)
    return texts, figures


def _header(result) -> list[str]:
    import amr_gym

    d = describe()
    return [
        "# AMRTrack-v0 leaderboard, protocol v2",
        "",
        f"Protocol v{PROTOCOL_VERSION}, env `{d['env_id']}`, amr-gym {amr_gym.__version__}, "
        f"calibration `{calibration_id()}`, scale {result.scale:g}. Training families "
        f"{', '.join(d['train_families'])} (track seeds {d['train_seeds'][0]}-"
        f"{d['train_seeds'][1]}); held-out families {', '.join(d['heldout_families'])}; "
        f"test seeds from {d['test_seed_base']}. `competition` and `pro-*` are calibration "
        "targets, not test tracks: tier (e) is the paper's experiment. Rules and sizes: "
        "`amr_gym/bench/protocol_v2.py`.",
        "",
        "Scores: laps completed; RMS error over the steps driven; the lap-equivalent error "
        "`e = sqrt(c rms^2 + (1 - c) 160^2)` (a lost line charged half the image for the rest "
        "of the lap); the tracking score `1 - e / 160` (IQM and optimality gap, rliable); the "
        "tier-level score 0 = P, 1 = the best classical entry. 95 % CIs from rliable's "
        "stratified bootstrap over tracks (and training seeds), never over episodes. "
        "P(X > Y): the probability that X's tracking score beats Y's on a random task.",
        *(
            ["", "Entries that failed: " + "; ".join(f.message for f in result.failures)]
            if result.failures
            else []
        ),
    ]


__all__ = ["TierStats", "build", "curves", "task_of"]
