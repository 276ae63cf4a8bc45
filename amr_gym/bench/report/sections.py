"""The sections of a tiered result set (protocols v2 and v3) and :func:`render`, which
writes the sections, data files and figures a :class:`~amr_gym.bench.report.Layout`
names, in its order.

A section is a function of the :class:`Context` (the run, its per-tier statistics, the
curve points, the leading pairs) that returns README lines, each section beginning with
its blank separator line; :data:`README_SECTIONS` names them, :data:`TIER_SECTIONS` the
parts of one tier's table (README and ``tier_<t>.md``), :data:`DATA_FILES` the CSV files.
What differs between protocol versions is which of these a layout lists and its wording
(:attr:`~amr_gym.bench.report.Layout.words`), not code.

This module imports no gymnasium.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import amr_gym.bench.report.tiers as ts_
from amr_gym.bench.protocol_v2 import size_key
from amr_gym.bench.report.tiers import TierStats, fmt

#: Where the ensemble's P and lead outcome over all robots is (relative to the checkout).
ENSEMBLE_LAPS = Path("results/conditions/ensemble_laps.csv")


@dataclass
class Context:
    """What the sections of one result set read (built once by :func:`render`)."""

    result: Any
    layout: Any
    reps: int
    by_tier: dict[str, TierStats] = field(default_factory=dict)
    pairs: dict[str, dict[str, Any] | None] = field(default_factory=dict)
    curve_rows: list[dict[str, Any]] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)

    @property
    def protocol(self):
        """The run's protocol."""
        return self.result.protocol

    def tiers_named(self, names) -> str:
        """``(c) and (d)``."""
        return " and ".join(f"({t})" for t in names)


# ------------------------------------------------------------------------- one tier
def tier_table(ctx: Context, ts: TierStats) -> list[str]:
    """Every entry of a tier, best (lowest lap-equivalent error) first."""
    lines = [
        "| entry | family | laps completed, % | RMS error, px | lap-equivalent error, px "
        "| tracking IQM | optimality gap | score (0 = P, 1 = best classical) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in sorted(ts.summary(), key=lambda s: s["lap_error_px"]):
        ref = f"{s['reference_score']:.2f}" if math.isfinite(s["reference_score"]) else "-"
        lines.append(
            f"| {s['policy']} | {s['family']} "
            f"| {fmt(s['completed'], s['completed_lo'], s['completed_hi'], 0, 100.0)} "
            f"| {s['rms_error_px']:.1f} "
            f"| {fmt(s['lap_error_px'], s['lap_error_px_lo'], s['lap_error_px_hi'], 1)} "
            f"| {fmt(s['tracking_iqm'], s['tracking_iqm_lo'], s['tracking_iqm_hi'], 3)} "
            f"| {fmt(s['tracking_gap'], s['tracking_gap_lo'], s['tracking_gap_hi'], 3)} "
            f"| {ref} |"
        )
    return lines


def ensemble_table(ctx: Context, ts: TierStats) -> list[str]:
    """A tier with ensemble robots (the paper's): laps on the nominal robot and over the
    ensemble, and the paper's outcome over the whole calibration ensemble.
    """
    if not any(r.get("conditions") == "ensemble" for r in ts.rows):
        return []
    lines = [
        "",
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
        err = np.mean([ts_.lap_error(r) for r in ens])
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


def poi_table(ctx: Context, ts: TierStats) -> list[str]:
    """P(X > Y) of every learned or diagnostic X over every classical Y."""
    if not ts.poi:
        return []
    lines = ["", "| X | Y | P(X > Y), tracking [95 % CI] |", "|---|---|---|"]
    for key, (p, ci) in ts.poi.items():
        x, y = key.split(",")
        lines.append(f"| {x} | {y} | {fmt(p, ci[0], ci[1], 2)} |")
    return lines


def half_widths(ctx: Context, ts: TierStats) -> list[str]:
    """The achieved 95 % half-width of each entry's error difference to the strongest."""
    hw = ts.half_widths()
    if not hw:
        return []
    head = f"to {ts.strongest} ({len(ts.sm.tasks)} tasks): "
    return [
        "",
        "Achieved 95 % half-width of the mean paired error difference " + head + "; ".join(hw)
        + ".",
    ]  # fmt: skip


#: The parts of one tier's section, by name.
TIER_SECTIONS: dict[str, Callable[[Context, TierStats], list[str]]] = {
    "table": tier_table,
    "ensemble": ensemble_table,
    "poi": poi_table,
    "half_widths": half_widths,
}


# --------------------------------------------------------------------- the README
def title(ctx: Context) -> list[str]:
    """``# <env> leaderboard, protocol v<version>``."""
    return [f"# {ctx.protocol.env_id} leaderboard, protocol v{ctx.protocol.version}"]


def about(ctx: Context) -> list[str]:
    """The protocol, the package and the scale (the layout's words), then the
    protocol's own header lines.
    """
    return ["", ctx.layout.words["about"](ctx.result), *ctx.protocol.header]


def scores(ctx: Context) -> list[str]:
    """What the scores are (the layout's words)."""
    return ["", ctx.layout.words["scores"]]


def failures(ctx: Context) -> list[str]:
    """The entries that failed, with their messages."""
    if not ctx.result.failures:
        return []
    return ["", "Entries that failed: " + "; ".join(f.message for f in ctx.result.failures)]


def feasibility(ctx: Context) -> list[str]:
    """The screening by the privileged reference: drawn, completed, replaced, dropped."""
    rule = ctx.protocol.feasibility
    if rule is None or not ctx.result.screenings:
        return []
    lines = [
        "",
        "## Feasibility (privileged reference)",
        "",
        "| tier | drawn tasks | reference completes, % | replaced | dropped | required |",
        "|---|---|---|---|---|---|",
    ]
    for tier, scs in ctx.result.screenings.items():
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


def worlds(ctx: Context) -> list[str]:
    """How many distinct worlds each tier drew (rows with a world digest)."""
    out = []
    for tier in ctx.by_tier:
        mine = [r for r in ctx.result.rows if r.get("tier") == tier and r.get("world")]
        if not mine:
            continue
        first = mine[0]["policy"]
        tasks = sum(1 for r in mine if r["policy"] == first)
        out.append(f"Tier ({tier}): {len({r['world'] for r in mine})} distinct worlds over "
                   f"{tasks} tasks.")  # fmt: skip
    return ["", "## Worlds", "", " ".join(out)] if out else []


def tier_sections(ctx: Context) -> list[str]:
    """Every tier's section (and its ``tier_<t>.md``)."""
    lines: list[str] = []
    for t, ts in ctx.by_tier.items():
        body = [x for part in ctx.layout.tier_sections for x in TIER_SECTIONS[part](ctx, ts)]
        lines += ["", f"## Tier ({t}): {ctx.protocol.tiers[t]}", "", *body]
    return lines


def tier_file(ctx: Context, t: str) -> str:
    """``tier_<t>.md``: the tier's section under its own title."""
    ts = ctx.by_tier[t]
    body = [x for part in ctx.layout.tier_sections for x in TIER_SECTIONS[part](ctx, ts)]
    return "\n".join([f"# Protocol v{ctx.protocol.version}, tier ({t})", "", *body, ""])


def curve_tables(ctx: Context) -> list[str]:
    """The shift tier's curves as tables: laps and lap-equivalent error per size."""
    if not ctx.curve_rows:
        return []
    p = ctx.protocol
    lines = ["", f"## Robustness curves (tier ({p.shift_tier}))", ""]
    entries = list(dict.fromkeys(c["policy"] for c in ctx.curve_rows))
    pts = {(c["policy"], c["shift"], c["shift_size"]): c for c in ctx.curve_rows}
    for name, shift in p.shifts.items():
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


def _gap_rows(ctx: Context) -> list[dict[str, Any]]:
    if "a" not in ctx.by_tier or "b" not in ctx.by_tier:
        return []
    return ts_.gap(ctx.by_tier["a"], ctx.by_tier["b"], ctx.reps)


def gap_table(ctx: Context) -> list[str]:
    """The generalisation gap (a) - (b) per entry, with its bootstrap interval."""
    gap = _gap_rows(ctx)
    if not gap:
        return []
    lines = [
        "",
        "## Generalisation gap (a) - (b)",
        "",
        "| entry | laps (a), % | laps (b), % | gap (a) - (b), pp | error (a), px | error (b), px "
        "| gap (a) - (b), px |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in gap:
        err_gap = fmt(g["lap_error_px_gap"], g["lap_error_px_gap_lo"], g["lap_error_px_gap_hi"], 1)
        lines.append(
            f"| {g['policy']} | {100 * g['completed_a']:.0f} | {100 * g['completed_b']:.0f} "
            f"| {fmt(g['completed_gap'], g['completed_gap_lo'], g['completed_gap_hi'], 0, 100.0)} "
            f"| {g['lap_error_px_a']:.1f} | {g['lap_error_px_b']:.1f} "
            f"| {err_gap} |"
        )
    return lines


def _learned(ctx: Context) -> list[str]:
    p = ctx.protocol
    every = (e for ts in ctx.by_tier.values() for e in ts.entries)
    return list(dict.fromkeys(e for e in every if p.family_of(e) == "learned"))


def _against_strongest(ctx: Context, e: str, need, prefix: str) -> tuple[bool, list[str]]:
    """Whether ``e`` beats each tier's strongest classical entry with P(improvement)
    above the protocol's threshold on every tier of ``need``, and the P of each.
    """
    wins, parts = True, []
    for t in need:
        ts = ctx.by_tier[t]
        poi, ci = ts.poi.get(f"{e},{ts.strongest}", (math.nan, (math.nan, math.nan)))
        wins = wins and poi > ctx.protocol.verdict_poi
        parts.append(f"{prefix}({t}) P({e} > {ts.strongest}) = {fmt(poi, ci[0], ci[1], 2)}")
    return wins, parts


def _head(ctx: Context, winners: list[str], tiers: str, loses: str = "") -> str:
    poi = ctx.protocol.verdict_poi
    if winners:
        verb = "beats" if len(winners) == 1 else "beat"
        return (f"**Verdict: {', '.join(winners)} {verb} the strongest classical entry on "
                f"tiers {tiers} with P(improvement) > {poi}.**")  # fmt: skip
    return (f"**Verdict: no learned entry beats the strongest classical entry on tiers "
            f"{tiers} with P(improvement) > {poi}.**{loses}")  # fmt: skip


def worst_shift(ctx: Context, entry: str, ref: str | None) -> str:
    """Per shift of the shift tier, the smallest size where ``entry`` completes at least
    50 points fewer laps than ``ref``.
    """
    if ref is None:
        return ""
    pts = {(c["shift"], c["shift_size"]): c for c in ctx.curve_rows if c["policy"] == entry}
    refs = {(c["shift"], c["shift_size"]): c for c in ctx.curve_rows if c["policy"] == ref}
    losses = []
    for name, shift in ctx.protocol.shifts.items():
        for size in map(size_key, shift.sizes):
            key = (name, size)
            if key in pts and key in refs:
                mine, theirs = pts[key]["completed"], refs[key]["completed"]
                if theirs - mine >= 0.5:
                    losses.append(
                        f"{name} {size} {shift.unit} ({100 * mine:.0f} % vs {100 * theirs:.0f} %)"
                    )
                    break
    tier = ctx.protocol.shift_tier
    if not losses:
        return f"in ({tier}) it never completes 50 points fewer laps than {ref}"
    return f"in ({tier}) it loses the laps {ref} keeps from " + ", ".join(losses)


def verdict_by_shift(ctx: Context) -> list[str]:
    """``## Verdict``: whether a learned entry beats the strongest classical one on the
    verdict tiers, and where on the shift tier each one loses its laps.
    """
    p, learned = ctx.protocol, _learned(ctx)
    need = [t for t in p.verdict_tiers if t in ctx.by_tier]
    tiers = ctx.tiers_named(p.verdict_tiers)
    if not learned or len(need) < len(p.verdict_tiers):
        return ["", "## Verdict", "", f"No verdict: it needs a learned entry and tiers {tiers}."]
    lines, winners = [], []
    shift_ref = ctx.by_tier[p.shift_tier].strongest if p.shift_tier in ctx.by_tier else None
    for e in learned:
        wins, parts = _against_strongest(ctx, e, need, "tier ")
        worst = worst_shift(ctx, e, shift_ref)
        lines.append(f"- {e}: " + "; ".join(parts) + (f"; {worst}" if worst else "") + ".")
        if wins:
            winners.append(e)
    head = _head(ctx, winners, tiers, " Where each loses:")
    return ["", "## Verdict", "", head, "", *lines]


def verdict_leading(ctx: Context) -> list[str]:
    """The verdict first: per tier the best entry, its margin over the second and P(best >
    second); then whether a learned entry beats the strongest classical one on the
    verdict tiers.
    """
    p = ctx.protocol
    lines = []
    for t, pair in ctx.pairs.items():
        if pair is None:
            continue
        margin = fmt(pair["margin_px"], pair["margin_lo"], pair["margin_hi"], 1)
        lines.append(
            f"- Tier ({t}): **{pair['best']}** is best ({pair['error_best']:.1f} px "
            f"lap-equivalent error), {margin} px better than {pair['second']} "
            f"({pair['error_second']:.1f} px); "
            f"P({pair['best']} > {pair['second']}) = "
            f"{fmt(pair['poi'], pair['poi_lo'], pair['poi_hi'], 2)} "
            f"(+-{pair['poi_half_width']:.3f}, {pair['tasks']} tasks)."
        )
    learned = _learned(ctx)
    need = [t for t in p.verdict_tiers if t in ctx.by_tier]
    if not learned or len(need) < len(p.verdict_tiers):
        head = (
            "**No learned-vs-classical verdict**: it needs a learned entry and tiers "
            + ", ".join(f"({t})" for t in p.verdict_tiers)
            + "."
        )
        return ["", head, "", *lines]
    winners, detail = [], []
    for e in learned:
        wins, parts = _against_strongest(ctx, e, need, "")
        detail.append(f"- {e}: " + "; ".join(parts) + ".")
        if wins:
            winners.append(e)
    head = _head(ctx, winners, ctx.tiers_named(need))
    return ["", head, "", *lines, "", "Learned entries against the strongest classical one:",
            *detail]  # fmt: skip


def power(ctx: Context) -> list[str]:
    """The half-width of P(best > second)'s interval per tier against the target."""
    p = ctx.protocol
    got = [
        f"({t}) +-{pr['poi_half_width']:.3f} ({pr['tasks']} tasks)"
        for t, pr in ctx.pairs.items()
        if pr is not None
    ]
    if not got:
        return []
    met = all(pr["poi_half_width"] <= p.poi_half_width for pr in ctx.pairs.values() if pr)
    return [
        "",
        f"Power: half-width of the 95 % interval of P(best > second), target "
        f"+-{p.poi_half_width}: " + "; ".join(got) + ("." if met else " (**not met**)."),
    ]


def files(ctx: Context) -> list[str]:
    """``## Files``: the data files (the layout's words) and every figure."""
    names = ", ".join(f"`{n}`" for n in ctx.figures)
    return ["", "## Files", "", ctx.layout.words["files"] + names + ".", ""]


#: The README's sections, by name.
README_SECTIONS: dict[str, Callable[[Context], list[str]]] = {
    "title": title,
    "about": about,
    "scores": scores,
    "failures": failures,
    "feasibility": feasibility,
    "worlds": worlds,
    "verdict_leading": verdict_leading,
    "power": power,
    "tiers": tier_sections,
    "curves": curve_tables,
    "gap": gap_table,
    "verdict_by_shift": verdict_by_shift,
    "files": files,
}


# ------------------------------------------------------------------------ data files
def _tier_csvs(ctx: Context) -> dict[str, str]:
    return {f"tier_{t}.csv": ts_.csv_text(ts.summary()) for t, ts in ctx.by_tier.items()}


def _curves_csv(ctx: Context) -> dict[str, str]:
    if not ctx.curve_rows:
        return {}
    return {"curves.csv": ts_.csv_text(ctx.curve_rows, ctx.layout.curve_columns)}


def _gap_csv(ctx: Context) -> dict[str, str]:
    rows = _gap_rows(ctx)
    return {"gap.csv": ts_.csv_text(rows)} if rows else {}


def _leading_csv(ctx: Context) -> dict[str, str]:
    return {"leading.csv": ts_.csv_text([pr for pr in ctx.pairs.values() if pr])}


#: The CSV files of a result set, by name (each gives ``{file name: text}``).
DATA_FILES: dict[str, Callable[[Context], dict[str, str]]] = {
    "tiers": _tier_csvs,
    "curves": _curves_csv,
    "gap": _gap_csv,
    "leading": _leading_csv,
}


def tier_statistics(jobs, reps: int, family, workers: int = 1) -> dict[str, TierStats]:
    """``{tier: TierStats}`` of ``jobs`` (``(tier, rows)`` pairs), in order, on up to
    ``workers`` spawned processes (the costliest tiers, by rows, first).
    """
    if workers < 2 or len(jobs) < 2:
        return {t: TierStats(t, rows, reps, family=family) for t, rows in jobs}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    order = sorted(range(len(jobs)), key=lambda i: -len(jobs[i][1]))
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
        futures = {i: pool.submit(TierStats, jobs[i][0], jobs[i][1], reps, family) for i in order}
        return {jobs[i][0]: futures[i].result() for i in range(len(jobs))}


def render(
    result, layout, *, reps: int = 2000, workers: int = 1
) -> tuple[dict[str, str], dict[str, Any]]:
    """The text files and figures (name -> text, name -> figure) of a tiered result set
    in ``layout``: its README sections, per-tier files, data files, figures, and the
    episode (and feasibility) rows in the layout's columns. With ``workers`` > 1 the
    tiers' statistics (:class:`TierStats`: every bootstrap seeds its own generator) are
    computed on a pool of that many processes: the same numbers, so the same files.
    """
    from amr_gym.bench import scoring
    from amr_gym.bench.report.figures import build as build_figures

    p = result.protocol
    ctx = Context(result, layout, reps)
    jobs = [(t, [r for r in result.rows if r.get("tier") == t]) for t in result.tiers]
    jobs = [(t, rows) for t, rows in jobs if rows]
    ctx.by_tier.update(tier_statistics(jobs, reps, p.family_of, workers))
    if "leading" in layout.data_files or "verdict_leading" in layout.readme:
        ctx.pairs = {t: ts_.leading_pair(ts) for t, ts in ctx.by_tier.items()}
    ctx.curve_rows = ts_.curves(result.rows, p.shift_tier, p.family_of)
    ctx.figures = build_figures(layout.figures, ctx)
    texts = {f"tier_{t}.md": tier_file(ctx, t) for t in ctx.by_tier}
    for name in layout.data_files:
        texts.update(DATA_FILES[name](ctx))
    readme = [line for name in layout.readme for line in README_SECTIONS[name](ctx)]
    texts["README.md"] = "\n".join(readme)
    texts["episodes.csv"] = scoring.to_csv(result.rows, layout.episode_columns)
    if result.feasibility_rows and layout.feasibility_columns:
        texts["feasibility.csv"] = scoring.to_csv(
            result.feasibility_rows, layout.feasibility_columns
        )
    return texts, ctx.figures


__all__ = ["DATA_FILES", "README_SECTIONS", "TIER_SECTIONS", "Context", "render"]
