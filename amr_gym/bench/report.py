"""One report for every protocol given as data (:func:`build`), in the protocol's layout
(:data:`LAYOUTS`, named by :attr:`~amr_gym.bench.protocols.TieredProtocol.report`):

- ``v1``: ``leaderboard.md``, ``leaderboard.csv`` (one row per entry, bootstrap CIs over
  episodes), ``leaderboard_episodes.csv`` and ``leaderboard.png``
  (:func:`amr_gym.bench.tables.files`);
- ``v2``: the README (tier tables, gap, v2's verdict), per-tier tables, curves, figures
  (:func:`amr_gym.bench.leaderboard_v2_report.build`) and ``episodes.csv``;
- ``tiered`` (v3): the layout below.

No file of a result set holds a wall-clock time (the runner logs it), so a rerun writes
the same bytes.

The ``tiered`` layout: the verdict first, then feasibility, power, the tier tables, the
robustness curves and the figures.

The statistics are v2's (:class:`amr_gym.bench.leaderboard_v2_report.TierStats`: rliable's
stratified bootstrap over tasks, the ``"bounded"`` tracking score ``1 - e / 160`` of the
lap-equivalent error ``e``), with the protocol's entry families. The verdict names, per
tier, the best entry (lowest mean lap-equivalent error), its margin over the second with
a paired bootstrap interval over tasks, and P(best > second) with its 95 % interval,
whose half-width is the protocol's power target; then whether a learned entry beats the
strongest classical one on the verdict tiers with P(improvement) above the threshold.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from amr_gym.bench import leaderboard_v2_report as v2r
from amr_gym.bench import scoring
from amr_gym.bench.protocol_v2 import size_key

#: Columns of v2's ``episodes.csv``.
V2_EPISODE_COLUMNS: tuple[str, ...] = scoring.EPISODE_COLUMNS + (
    "source",
    "family",
    "env_id",
    "package_version",
    "protocol_version",
    "calibration_id",
    "tier",
    "conditions",
    "shift",
    "shift_size",
    "member",
    "obs_mode",
    "measurement_noise_px",
    "start_offset_px",
    "train_seed",
)
#: Columns of the ``tiered`` layout's ``episodes.csv``: v2's and the world digest.
EPISODE_COLUMNS: tuple[str, ...] = V2_EPISODE_COLUMNS + ("world",)
#: Columns of ``feasibility.csv``: every drawn task and what became of it.
FEASIBILITY_COLUMNS: tuple[str, ...] = (
    "tier",
    "block",
    "conditions",
    "track",
    "seed",
    "world",
    "completed",
    "completion",
    "rms_lateral_m",
    "replaced_by",
)


def _fmt(point: float, lo: float, hi: float, digits: int, scale: float = 1.0) -> str:
    return v2r._fmt(point, lo, hi, digits, scale)


def leading_pair(ts) -> dict[str, Any] | None:
    """The two entries of lowest mean lap-equivalent error on a tier, the best one's
    margin (error difference, paired bootstrap over tasks) and P(best > second) with its
    interval (rliable, tracking score).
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
    tracking = ts.sm.scores["tracking"]
    p, ci = v2r._poi_stacked(tracking[best], tracking[second], ts.reps)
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


def curves(rows: Sequence[Mapping[str, Any]], protocol) -> list[dict[str, Any]]:
    """The shift tier's curve points: per entry, shift and size, the mean over tasks of
    laps, RMS error and lap-equivalent error.
    """
    cells: dict[tuple, list] = {}
    for r in rows:
        if r.get("tier") == protocol.shift_tier:
            cells.setdefault((r["policy"], r["shift"], size_key(r["shift_size"])), []).append(r)
    out = []
    for (e, shift, size), rs in cells.items():
        out.append(
            {
                "policy": e,
                "family": protocol.family_of(e),
                "shift": shift,
                "shift_size": size,
                "episodes": len(rs),
                "completed": float(np.mean([float(r["completed"]) for r in rs])),
                "rms_error_px": float(np.nanmean([float(r["rms_error_px"]) for r in rs])),
                "lap_error_px": float(np.mean([v2r._lap_error(r) for r in rs])),
            }
        )
    return out


def _curve_tables(curve_rows, protocol) -> list[str]:
    lines = []
    entries = list(dict.fromkeys(c["policy"] for c in curve_rows))
    pts = {(c["policy"], c["shift"], c["shift_size"]): c for c in curve_rows}
    for name, shift in protocol.shifts.items():
        sizes = [size_key(s) for s in shift.sizes]
        if not any((e, name, s) in pts for e in entries for s in sizes):
            continue
        lines += [
            f"**{shift.what}** ({shift.unit}): laps completed, % / lap-equivalent error, px",
            "",
            "| entry | " + " | ".join(sizes) + " |",
            "|---|" + "---|" * len(sizes),
        ]
        for e in entries:
            cells = []
            for s in sizes:
                c = pts.get((e, name, s))
                cells.append(f"{100 * c['completed']:.0f} / {c['lap_error_px']:.1f}" if c else "-")
            lines.append(f"| {e} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _feasibility_lines(result) -> list[str]:
    rule = result.protocol.feasibility
    if rule is None or not result.screenings:
        return []
    lines = [
        "| tier | drawn tasks | reference completes, % | replaced | dropped | required |",
        "|---|---|---|---|---|---|",
    ]
    for tier, scs in result.screenings.items():
        drawn = sum(len(s.drawn) for s in scs)
        done = sum(sum(bool(r["completed"]) for r in s.drawn) for s in scs)
        replaced = sum(1 for s in scs for _, new in s.replacements if new is not None)
        dropped = sum(1 for s in scs for _, new in s.replacements if new is None)
        frac = done / drawn if drawn else math.nan
        need = "-"
        if tier in rule.gated:
            ok = frac >= rule.required
            need = f">= {100 * rule.required:.1f} %: {'met' if ok else '**not met**'}"
        lines.append(f"| {tier} | {drawn} | {100 * frac:.1f} | {replaced} | {dropped} | {need} |")
    lines += [
        "",
        f"Rule: a task the privileged reference does not complete is replaced, in place, by "
        f"the same track with the first of reset seeds {rule.spare_seed_base}.."
        f"{rule.spare_seed_base + rule.tries - 1} that is not in its block and that the "
        f"reference completes, else dropped (`feasibility.csv`: every drawn task).",
    ]
    return lines


def _worlds_line(rows, tier: str) -> str:
    mine = [r for r in rows if r.get("tier") == tier and r.get("world")]
    if not mine:
        return ""
    worlds = {r["world"] for r in mine}
    first = mine[0]["policy"]
    tasks = sum(1 for r in mine if r["policy"] == first)
    return f"Tier ({tier}): {len(worlds)} distinct worlds over {tasks} tasks."


def _verdict(result, by_tier, pairs) -> list[str]:
    p = result.protocol
    lines = []
    for t, pair in pairs.items():
        if pair is None:
            continue
        margin = _fmt(pair["margin_px"], pair["margin_lo"], pair["margin_hi"], 1)
        lines.append(
            f"- Tier ({t}): **{pair['best']}** is best ({pair['error_best']:.1f} px "
            f"lap-equivalent error), {margin} px better than {pair['second']} "
            f"({pair['error_second']:.1f} px); "
            f"P({pair['best']} > {pair['second']}) = "
            f"{_fmt(pair['poi'], pair['poi_lo'], pair['poi_hi'], 2)} "
            f"(+-{pair['poi_half_width']:.3f}, {pair['tasks']} tasks)."
        )
    learned = list(
        dict.fromkeys(
            e for ts in by_tier.values() for e in ts.entries if p.family_of(e) == "learned"
        )
    )
    need = [t for t in p.verdict_tiers if t in by_tier]
    if not learned or len(need) < len(p.verdict_tiers):
        head = (
            "**No learned-vs-classical verdict**: it needs a learned entry and tiers "
            + ", ".join(f"({t})" for t in p.verdict_tiers)
            + "."
        )
        return [head, "", *lines]
    winners, detail = [], []
    for e in learned:
        parts, wins = [], True
        for t in need:
            ts = by_tier[t]
            poi, ci = ts.poi.get(f"{e},{ts.strongest}", (math.nan, (math.nan, math.nan)))
            wins = wins and poi > p.verdict_poi
            parts.append(f"({t}) P({e} > {ts.strongest}) = {_fmt(poi, ci[0], ci[1], 2)}")
        detail.append(f"- {e}: " + "; ".join(parts) + ".")
        if wins:
            winners.append(e)
    tiers = " and ".join(f"({t})" for t in need)
    head = (
        f"**Verdict: {', '.join(winners)} beat(s) the strongest classical entry on tiers "
        f"{tiers} with P(improvement) > {p.verdict_poi}.**"
        if winners
        else f"**Verdict: no learned entry beats the strongest classical entry on tiers "
        f"{tiers} with P(improvement) > {p.verdict_poi}.**"
    )
    return [head, "", *lines, "", "Learned entries against the strongest classical one:", *detail]


def figures(result, by_tier, curve_rows) -> dict[str, Any]:
    """Every figure of the result set, by file name."""
    from amr_gym.bench import leaderboard_v2_figures as figs
    from amr_gym.bench import stats

    p = result.protocol
    out = {}
    if curve_rows:
        ref = by_tier[p.shift_tier].strongest if p.shift_tier in by_tier else None
        shifts = {n: (s.what, s.unit, s.sizes) for n, s in p.shifts.items()}
        present = {c["family"] for c in curve_rows}
        for family in ("classical", "learned", "diagnostic"):
            if family in present:
                out[f"robustness_{family}.png"] = figs.robustness_figure(
                    family, curve_rows, ref, shifts
                )
    for t, ts in by_tier.items():
        for score in stats.SCORES:
            out[f"intervals_{t}_{score}.png"] = figs.interval_figure(ts, score)
        out[f"profiles_{t}.png"] = figs.profile_figure(ts)
    fig = figs.improvement_figure(by_tier)
    if fig is not None:
        out["improvement.png"] = fig
    return out


def tiered(result, *, reps: int = 2000) -> tuple[dict[str, str], dict[str, Any]]:
    """The ``tiered`` layout's text files and figures (name -> text, name -> figure)."""
    import amr_gym

    p = result.protocol
    by_tier = {}
    for t in result.tiers:
        rows = [r for r in result.rows if r.get("tier") == t]
        if rows:
            by_tier[t] = v2r.TierStats(t, rows, reps, family=p.family_of)
    pairs = {t: leading_pair(ts) for t, ts in by_tier.items()}
    curve_rows = curves(result.rows, p)
    texts: dict[str, str] = {}
    readme = [f"# {p.env_id} leaderboard, protocol v{p.version}", ""]
    readme += _verdict(result, by_tier, pairs)
    power = [
        f"({t}) +-{pr['poi_half_width']:.3f} ({pr['tasks']} tasks)"
        for t, pr in pairs.items()
        if pr is not None
    ]
    if power:
        met = all(pr["poi_half_width"] <= p.poi_half_width for pr in pairs.values() if pr)
        readme += [
            "",
            f"Power: half-width of the 95 % interval of P(best > second), target "
            f"+-{p.poi_half_width}: " + "; ".join(power) + ("." if met else " (**not met**)."),
        ]
    readme += [
        "",
        f"Protocol v{p.version}, amr-gym {amr_gym.__version__}, scale {result.scale:g}. ",
        *p.header,
        "",
        "Scores: laps completed; RMS error over the steps driven; the lap-equivalent error "
        "`e = sqrt(c rms^2 + (1 - c) 160^2)` (a line lost after a fraction `c` of the lap "
        "is charged half the image for the rest: no reward for an early loss); the tracking "
        "score `1 - e / 160` (IQM, optimality gap, P(X > Y); rliable's stratified bootstrap "
        "over tasks, never over episodes).",
    ]
    if result.failures:
        readme += ["", "Entries that failed: " + "; ".join(f.message for f in result.failures)]
    feas = _feasibility_lines(result)
    if feas:
        readme += ["", "## Feasibility (privileged reference)", "", *feas]
    worlds = [w for w in (_worlds_line(result.rows, t) for t in by_tier) if w]
    if worlds:
        readme += ["", "## Worlds", "", " ".join(worlds)]
    for t, ts in by_tier.items():
        lines = [f"## Tier ({t}): {p.tiers[t]}", "", *v2r._tier_table(ts)]
        if t == "e":
            lines += ["", *v2r._ensemble_section(ts)]
        if ts.poi:
            lines += ["", *v2r._poi_table(ts)]
        texts[f"tier_{t}.md"] = "\n".join(
            [f"# Protocol v{p.version}, tier ({t})", "", *lines[2:], ""]
        )
        texts[f"tier_{t}.csv"] = v2r._csv(ts.summary())
        readme += ["", *lines]
    if curve_rows:
        texts["curves.csv"] = v2r._csv(curve_rows)
        readme += ["", f"## Robustness curves (tier ({p.shift_tier}))", ""]
        readme += _curve_tables(curve_rows, p)
    if "a" in by_tier and "b" in by_tier:
        gap = v2r._gap(by_tier["a"], by_tier["b"], reps)
        for g in gap:
            g["family"] = p.family_of(g["policy"])
        texts["gap.csv"] = v2r._csv(gap)
        readme += ["", "## Generalisation gap (a) - (b)", "", *v2r._gap_table(gap)]
    texts["leading.csv"] = v2r._csv([pr for pr in pairs.values() if pr])
    figs = figures(result, by_tier, curve_rows)
    readme += [
        "",
        "## Files",
        "",
        "`episodes.csv` (every episode, with the world digest), `feasibility.csv` (every "
        "drawn task and the reference's outcome), `tier_<t>.md`, `tier_<t>.csv`, "
        "`leading.csv`, `curves.csv`, `gap.csv`; figures: "
        + ", ".join(f"`{n}`" for n in figs)
        + ".",
        "",
    ]
    texts["README.md"] = "\n".join(readme)
    texts["episodes.csv"] = scoring.to_csv(result.rows, EPISODE_COLUMNS)
    if result.feasibility_rows:
        texts["feasibility.csv"] = scoring.to_csv(result.feasibility_rows, FEASIBILITY_COLUMNS)
    return texts, figs


def v2(result, *, reps: int = 2000) -> tuple[dict[str, str], dict[str, Any]]:
    """The ``v2`` layout's text files and figures."""
    texts, figs = v2r.build(result, reps=reps)
    texts["episodes.csv"] = scoring.to_csv(result.rows, V2_EPISODE_COLUMNS)
    return texts, figs


def v1(result, *, reps: int = 2000) -> tuple[dict[str, str], dict[str, Any]]:
    """The ``v1`` layout's files (``reps`` is v1's fixed 2000)."""
    from amr_gym.bench import tables

    return tables.files(tables.v1_result(result), result.extra_sections)


@dataclass(frozen=True)
class Layout:
    """How a result set is written: ``build(result, reps=...) -> (texts, figures)`` and
    the keyword arguments of every figure's ``savefig``.
    """

    build: Callable[..., tuple[dict[str, str], dict[str, Any]]]
    figure_options: Mapping[str, Any]


#: The report layouts by name (:attr:`~amr_gym.bench.protocols.TieredProtocol.report`).
LAYOUTS: dict[str, Layout] = {
    "v1": Layout(v1, {"dpi": 90}),
    "v2": Layout(v2, {"dpi": 90, "bbox_inches": "tight"}),
    "tiered": Layout(tiered, {"dpi": 90, "bbox_inches": "tight"}),
}


def build(result, *, reps: int = 2000) -> tuple[dict[str, str], dict[str, Any]]:
    """The text files and figures of a run's result set in its protocol's layout."""
    return LAYOUTS[result.protocol.report].build(result, reps=reps)


__all__ = ["LAYOUTS", "build", "curves", "figures", "leading_pair"]
