"""Figures of a tiered result set (protocols v2 and v3): the shift tier's robustness
curves (one PNG per entry family), rliable interval estimates and performance profiles per
tier, and the probability of improvement of the learned and diagnostic entries over the
classical ones. :data:`FIGURES` names each group; a layout lists the groups it draws
(:func:`build`).

This module imports no gymnasium.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from amr_gym.bench import stats
from amr_gym.bench.protocol_v2 import size_key


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def robustness_figure(
    family: str,
    curve_rows: Sequence[Mapping[str, Any]],
    reference: str | None,
    shifts: Mapping[str, tuple[str, str, Sequence[Any]]],
    tier: str = "d",
):
    """Completion and lap-equivalent error against each shift's size for the entries of
    ``family`` (``reference``, the strongest classical entry of the shift tier ``tier``,
    dashed on the non-classical figures); ``shifts``: name -> (what, unit, sizes).
    """
    plt = _plt()
    names = list(dict.fromkeys(c["policy"] for c in curve_rows if c["family"] == family))
    if reference and family != "classical" and reference not in names:
        names.append(reference)
    fig, axes = plt.subplots(2, len(shifts), figsize=(2.3 * len(shifts), 5.0), sharey="row")
    for j, (shift, (what, unit, sizes)) in enumerate(shifts.items()):
        x = np.arange(len(sizes))
        for i, name in enumerate(names):
            pts = {
                c["shift_size"]: c
                for c in curve_rows
                if c["policy"] == name and c["shift"] == shift
            }
            style = (
                dict(ls="--", color="0.4") if name == reference and family != "classical" else {}
            )
            for row, key, scale in ((0, "completed", 100.0), (1, "lap_error_px", 1.0)):
                y = [pts[size_key(s)][key] * scale if size_key(s) in pts else np.nan for s in sizes]
                axes[row, j].plot(
                    x, y, marker="o", ms=3, label=name, **({"color": f"C{i}"} | style)
                )
        axes[1, j].set_xticks(x, [str(s) for s in sizes], fontsize=7)
        axes[0, j].set_xticks(x, [])
        axes[0, j].set_title(what, fontsize=9)
        axes[1, j].set_xlabel(unit, fontsize=8)
    axes[0, 0].set_ylabel("laps completed, %")
    axes[1, 0].set_ylabel("lap-equivalent error, px")
    axes[0, 0].set_ylim(-5, 105)
    axes[0, -1].legend(fontsize=7, loc="lower left")
    fig.suptitle(
        f"Tier ({tier}) robustness curves: {family} entries (mean over tracks)", fontsize=10
    )
    fig.tight_layout()
    return fig


def interval_figure(ts, score: str):
    """rliable's interval-estimate plot of one tier and score."""
    _plt()
    from rliable import plot_utils

    point, ci = ts.completion if score == "completion" else ts.tracking
    fig, _ = plot_utils.plot_interval_estimates(
        point, ci, metric_names=list(stats.METRICS), algorithms=list(ts.entries),
        xlabel=f"tier ({ts.tier}) {score} score", xlabel_y_coordinate=-0.35,
    )  # fmt: skip
    return fig


def profile_figure(ts):
    """Performance profiles of completion and tracking score for one tier."""
    plt = _plt()
    from rliable import plot_utils

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, score in zip(axes, stats.SCORES, strict=True):
        taus = np.linspace(0.0, 1.0, 81)
        prof, prof_ci = stats.performance_profiles(ts.sm.scores[score], taus, reps=ts.reps)
        plot_utils.plot_performance_profiles(
            prof, taus, performance_profile_cis=prof_ci, ax=ax,
            xlabel=rf"{score} score ($\tau$)", ylabel=r"fraction of runs x tasks $> \tau$",
        )  # fmt: skip
        ax.legend(ax.get_lines()[: len(ts.entries)], list(ts.entries), fontsize=7)
    fig.suptitle(f"Tier ({ts.tier}) performance profiles", fontsize=10)
    fig.tight_layout()
    return fig


def improvement_figure(by_tier: Mapping[str, Any]):
    """P(X > Y) of every learned or diagnostic X over every classical Y, by tier."""
    plt = _plt()
    from rliable import plot_utils

    point, ci = {}, {}
    for t, ts in by_tier.items():
        for key, (p, interval) in ts.poi.items():
            x, y = key.split(",")
            label = f"({t}) {x},{y}"
            point[label], ci[label] = np.array([p]), np.asarray(interval).reshape(2, 1)
    if not point:
        return None
    fig = plt.figure(figsize=(5.5, 0.28 * len(point) + 1.2))
    plot_utils.plot_probability_of_improvement(
        point, ci, ax=fig.gca(), xlabel="P(X > Y), tracking score"
    )
    return fig


def robustness_figures(ctx) -> dict[str, Any]:
    """``robustness_<family>.png`` for each entry family on the shift tier's curves."""
    p = ctx.protocol
    out: dict[str, Any] = {}
    if not ctx.curve_rows:
        return out
    ref = ctx.by_tier[p.shift_tier].strongest if p.shift_tier in ctx.by_tier else None
    shifts = {n: (s.what, s.unit, s.sizes) for n, s in p.shifts.items()}
    present = {c["family"] for c in ctx.curve_rows}
    for family in ("classical", "learned", "diagnostic"):
        if family in present:
            out[f"robustness_{family}.png"] = robustness_figure(
                family, ctx.curve_rows, ref, shifts, p.shift_tier
            )
    return out


def tier_figures(ctx) -> dict[str, Any]:
    """Per tier: ``intervals_<t>_<score>.png`` per score and ``profiles_<t>.png``."""
    out = {}
    for t, ts in ctx.by_tier.items():
        for score in stats.SCORES:
            out[f"intervals_{t}_{score}.png"] = interval_figure(ts, score)
        out[f"profiles_{t}.png"] = profile_figure(ts)
    return out


def improvement_figures(ctx) -> dict[str, Any]:
    """``improvement.png``, where there is an improvement probability."""
    fig = improvement_figure(ctx.by_tier)
    return {} if fig is None else {"improvement.png": fig}


#: The figure groups a layout may list, by name (each gives ``{file name: figure}``).
FIGURES: dict[str, Callable[[Any], dict[str, Any]]] = {
    "robustness": robustness_figures,
    "tiers": tier_figures,
    "improvement": improvement_figures,
}


def build(names: Sequence[str], ctx) -> dict[str, Any]:
    """Every figure of the groups ``names`` (:data:`FIGURES`), by file name, in order."""
    out: dict[str, Any] = {}
    for name in names:
        out.update(FIGURES[name](ctx))
    return out


__all__ = [
    "FIGURES",
    "build",
    "improvement_figure",
    "interval_figure",
    "profile_figure",
    "robustness_figure",
]
