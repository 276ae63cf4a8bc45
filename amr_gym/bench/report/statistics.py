"""The statistics report of a set of episodes (``results/stats/``): Markdown tables and
rliable's figures.

:func:`summarise` is the entry point (no CLI): per-episode rows in, ``README.md`` and
PNGs out. The rules (cells, scores, normalisation, bootstrap) are in
:mod:`amr_gym.bench.stats`. Every file is written all or nothing. This module imports no
gymnasium.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.bench.stats import (
    CLASSICAL,
    METRICS,
    SCORES,
    ScoreMatrices,
    ci_half_width,
    entry_of,
    improvement_probabilities,
    interval_estimates,
    load_episodes,
    performance_profiles,
    score_matrices,
    tasks_needed,
    variance_components,
)
from amr_gym.utils.atomic import save_figure as _save_figure
from amr_gym.utils.atomic import write_text as _write_text


def _save(fig, path: Path) -> Path:
    return _save_figure(path, fig, dpi=90, bbox_inches="tight")


def _fmt(value: float, lo: float, hi: float, digits: int) -> str:
    return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def resampling_comparison(
    episodes: Sequence[Mapping[str, Any]], entry: str = "P", *, reps: int = 2000, seed: int = 0
) -> str:
    """Markdown: the CI of an entry's laps completed under three resampling units.

    Episodes as independent units (protocol v1's leaderboard), evaluation seeds as runs
    with tasks resampled, and this module's cells (replicates averaged) with tasks
    resampled.
    """
    rows = [r for r in episodes if entry_of(r) == entry]
    if not rows:
        raise ValueError(f"no episodes of entry {entry!r}")
    units = {
        "episodes (every episode one unit, tasks ignored)": np.array(
            [[float(r["completed"])] for r in rows]
        ),
        "evaluation seeds as runs, tasks resampled": score_matrices(
            rows, run_key="seed", normalisation="bounded"
        ).scores["completion"][entry],
        "cells (replicates averaged), tasks resampled": score_matrices(
            rows, normalisation="bounded"
        ).scores["completion"][entry],
    }
    from amr_gym.bench.report.summary import bootstrap_ci  # protocol v1's own bootstrap

    v1 = 100.0 * np.array(bootstrap_ci([float(r["completed"]) for r in rows]))
    lines = [
        f"| resampled unit ({entry}, laps completed) | matrix | mean, % [95 % CI] |",
        "|---|---|---|",
        f"| episodes, protocol v1's `leaderboard.bootstrap_ci` | {len(rows)} x 1 | "
        f"{_fmt(v1[0], v1[1], v1[2], 0)} |",
    ]
    for label, m in units.items():
        p, ci = interval_estimates({entry: m}, func=_mean, reps=reps, seed=seed)
        pct = 100.0 * np.array([p[entry][0], *ci[entry][:, 0]])
        lines.append(
            f"| {label} | {m.shape[0]} x {m.shape[1]} | {_fmt(pct[0], pct[1], pct[2], 0)} |"
        )
    return "\n".join(lines)


def _mean(scores: np.ndarray) -> np.ndarray:
    return np.array([float(np.mean(scores))])


def _estimates(sm: ScoreMatrices, reps: int, seed: int) -> dict[str, tuple]:
    mats = {**sm.scores, "error, px": sm.error_px}
    return {k: interval_estimates(m, reps=reps, seed=seed) for k, m in mats.items()}


def _improvements(sm: ScoreMatrices, reps: int, seed: int) -> dict[str, tuple]:
    return {s: improvement_probabilities(sm.scores[s], reps=reps, seed=seed) for s in SCORES}


def _estimate_rows(sm: ScoreMatrices, est: dict[str, tuple]) -> list[str]:
    lines = ["| entry | score | metric | estimate | 95 % CI |", "|---|---|---|---|---|"]
    for score, (point, ci) in est.items():
        metric_names, digits = (METRICS, 3) if score in SCORES else (METRICS[:3], 1)
        for entry in sm.entries:
            for k, metric in enumerate(metric_names):
                lo, hi = ci[entry][:, k]
                lines.append(
                    f"| {entry} | {score} | {metric} | {point[entry][k]:.{digits}f} | "
                    f"[{lo:.{digits}f}, {hi:.{digits}f}] |"
                )
    return lines


def _poi_rows(poi: dict[str, tuple]) -> list[str]:
    lines = [
        "| X | Y | score | P(X > Y) | 95 % CI | resampled |",
        "|---|---|---|---|---|---|",
    ]
    for score, (point, ci, tasks) in poi.items():
        for key, p in point.items():
            x, y = key.split(",")
            unit = "tasks and runs" if tasks[key] else "runs only"
            lines.append(f"| {x} | {y} | {score} | {p:.2f} | [{ci[key][0]:.2f}, {ci[key][1]:.2f}] "
                         f"| {unit} |")  # fmt: skip
    return lines


def _power_rows(
    sm: ScoreMatrices,
    classical: Sequence[str],
    run_var_px2: float | None,
    widths: Sequence[float] = (1.0, 2.0, 3.0),
    seeds: Sequence[int] = (1, 5, 10, 20),
) -> list[str]:
    learned = [e for e in sm.entries if e not in classical]
    pairs = [(a, b) for a in learned for b in sm.entries if b in classical]
    head = " | ".join(f"T for +-{w:g} px, S = {'/'.join(map(str, seeds))}" for w in widths)
    lines = [
        f"| pair | var_task | var_run | var_cell | half-width now, px | {head} |",
        "|---|---|---|---|---|" + "---|" * len(widths),
    ]
    for a, b in pairs:
        x, y = sm.error_px[a], sm.error_px[b]
        vt, vr, vc = variance_components(x, y)
        assumed = run_var_px2 is not None and len(x) == 1
        vr += run_var_px2 if assumed and run_var_px2 is not None else 0.0
        now = ci_half_width(vt, vr, vc, len(sm.tasks), max(len(x), len(y)))
        need = ["/".join(str(tasks_needed(vt, vr, vc, w, s) or "-") for s in seeds) for w in widths]
        vr_text = f"{vr:.1f}" + (" (assumed)" if assumed else "")
        lines.append(
            f"| {a} - {b} | {vt:.1f} | {vr_text} | {vc:.2f} | {now:.1f} | "
            + " | ".join(need)
            + " |"
        )
    return lines


def _figures(
    sm: ScoreMatrices,
    out_dir: Path,
    est: dict[str, tuple],
    poi: dict[str, tuple],
    classical: Sequence[str],
    reps: int,
    seed: int,
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    files = []
    for score in SCORES:
        point, ci = est[score]
        fig, _ = plot_utils.plot_interval_estimates(
            point, ci, metric_names=list(METRICS), algorithms=list(sm.entries),
            xlabel=f"{score} score", xlabel_y_coordinate=-0.35,
        )  # fmt: skip
        files.append(_save(fig, out_dir / f"intervals_{score}.png"))
        plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, score in zip(axes, SCORES, strict=True):
        values = np.concatenate([m.ravel() for m in sm.scores[score].values()])
        taus = np.linspace(min(0.0, values.min()), max(1.0, values.max()), 81)
        prof, prof_ci = performance_profiles(sm.scores[score], taus, reps=reps, seed=seed)
        plot_utils.plot_performance_profiles(
            prof, taus, performance_profile_cis=prof_ci, ax=ax,
            xlabel=rf"{score} score ($\tau$)", ylabel=r"fraction of runs x tracks $> \tau$",
        )  # fmt: skip
        ax.legend(ax.get_lines()[: len(sm.entries)], list(sm.entries), fontsize=8)
    files.append(_save(fig, out_dir / "profiles.png"))
    plt.close(fig)
    point, ci, _ = poi["tracking"]
    keys = [k for k in point if k.split(",")[0] not in classical and k.split(",")[1] in classical]
    point = {k: point[k] for k in keys or point}  # learned over classical, if any
    fig = plt.figure(figsize=(5, 0.35 * len(point) + 1))
    plot_utils.plot_probability_of_improvement(
        {k: np.array([v]) for k, v in point.items()},
        {k: ci[k].reshape(2, 1) for k in point}, ax=fig.gca(),
        xlabel="P(X > Y), tracking score",
    )  # fmt: skip
    files.append(_save(fig, out_dir / "improvement_tracking.png"))
    plt.close(fig)
    return files


def summarise(
    episodes: str | os.PathLike | Iterable[Mapping[str, Any]],
    out_dir: str | os.PathLike,
    *,
    reps: int = 2000,
    seed: int = 0,
    run_key: str = "train_seed",
    normalisation: str = "reference",
    reference: str = "P",
    classical: Sequence[str] = CLASSICAL,
    run_var_px2: float | None = None,
    title: str = "Statistics of the leaderboard",
    extra_sections: Sequence[str] = (),
) -> Path:
    """Write ``README.md`` (estimates, probabilities of improvement, power) and the
    rliable figures for a set of per-episode rows into ``out_dir``.

    Args:
        episodes: rows, or a CSV file of them (e.g.
            ``results/leaderboard/leaderboard_episodes.csv``).
        out_dir: directory of the report.
        reps: bootstrap resamples of every interval.
        seed: seed of every bootstrap (same seed, same intervals).
        run_key: column naming an episode's run (see :func:`~amr_gym.bench.stats.score_matrices`).
        normalisation: ``"reference"`` or ``"bounded"`` tracking score.
        reference: entry with tracking score 0.
        classical: entries whose best error per track has tracking score 1.
        run_var_px2: variance of the run (training seed) effect on the error, px^2, for
            the power calculation of a learned entry with one run in ``episodes`` (which
            cannot show it); None = 0.
        title: heading of the report.
        extra_sections: Markdown appended to the report.

    Returns:
        The path of ``README.md``.
    """
    rows = load_episodes(episodes)
    sm = score_matrices(
        rows, run_key=run_key, normalisation=normalisation, reference=reference,
        classical=classical,
    )  # fmt: skip
    out_dir = Path(out_dir)
    est, poi = _estimates(sm, reps, seed), _improvements(sm, reps, seed)
    figures = _figures(sm, out_dir, est, poi, classical, reps, seed)
    shapes = ", ".join(f"{e} {len(r)} x {len(sm.tasks)}" for e, r in sm.runs.items())
    norm = (
        f"0 = {reference}, 1 = best of {', '.join(c for c in classical if c in sm.runs)} per track"
        if normalisation == "reference"
        else "1 - e / 160 px"
    )
    text = [
        f"# {title}",
        "",
        f"{len(rows)} episodes; tasks = tracks ({', '.join(sm.tasks)}); runs = column "
        f"`{run_key}` (none = one run). Matrices (runs x tracks): {shapes}. A cell is the "
        "mean over its replicate episodes. Scores: completion = laps completed; tracking = "
        f"lap-equivalent error normalised ({norm}); error, px = the lap-equivalent error "
        "itself (lost line charged 160 px for the rest of the lap). Rules: "
        "`amr_gym/bench/stats.py`.",
        "",
        f"Stratified bootstrap over tracks and runs (rliable, percentile, {reps} resamples, "
        f"seed {seed}), 95 % CIs.",
        "",
        "## Aggregate scores",
        "",
        *_estimate_rows(sm, est),
        "",
        "## Probability of improvement",
        "",
        "P(X > Y): the probability that X scores higher than Y on a random track, averaged "
        "over tracks (a tie counts one half).",
        "",
        *_poi_rows(poi),
        "",
        "## How many tracks and seeds",
        "",
        "Half-width of the 95 % CI of the mean paired difference of the lap-equivalent "
        "error of two entries, normal approximation, for T tracks and S runs (training seeds) "
        "per entry and track: `h = 1.96 sqrt(var_task / T + var_run / S + var_cell / (T S))`; "
        "so T needed = `ceil((var_task + var_cell / S) / ((h / 1.96)^2 - var_run / S))`, and "
        "`-` where S seeds cannot reach h with any T (the run term does not shrink with more "
        "tracks: a training seed's policy is better or worse on every track). var_task = "
        "variance over tracks of the per-track difference; var_run = variance of the run "
        "effect, var_cell = residual cell noise (two-way ANOVA of each entry's matrix, summed "
        "over both; 0 for an entry with one run unless assumed); all px^2. Assumes tracks "
        "drawn independently from the family of these, independent runs, the same tracks "
        "for both entries, and these variance estimates being the true ones (9 tracks give a "
        "rough estimate: the true T may be half or twice this).",
        "",
        *_power_rows(sm, classical, run_var_px2),
        "",
        "## Figures",
        "",
        *[f"- `{p.name}`" for p in figures],
        *[s for section in extra_sections for s in ("", section)],
        "",
    ]
    return Path(_write_text(out_dir / "README.md", "\n".join(text)))


#: RMS error, px, of PPO's five training seeds on protocol v1 (``results/leaderboard.md``,
#: "PPO across 5 training seeds"): the run effect the episodes of one shipped model lack.
V1_PPO_SEED_RMS_PX: tuple[float, ...] = (15.48, 10.01, 13.57, 10.95, 13.75)


def v1_report(
    episodes: str | os.PathLike = "results/leaderboard/leaderboard_episodes.csv",
    out_dir: str | os.PathLike = "results/stats",
    *,
    reps: int = 2000,
) -> Path:
    """The report of protocol v1's committed episodes (``results/stats/``): the run
    variance of the power calculation is that of :data:`V1_PPO_SEED_RMS_PX`, and P's
    laps completed are compared under three resampling units.
    """
    rows = load_episodes(episodes)
    run_var = float(np.var(V1_PPO_SEED_RMS_PX, ddof=1))
    note = (
        "## Episodes or tracks: what is resampled\n\n"
        + resampling_comparison(rows, "P", reps=reps)
        + "\n\nP completes a track in every replicate or in none, so its 45 episodes are 9 "
        "observations: 4 completed tracks of 9. Resampling episodes as independent units "
        "treats the 5 replicates as 5 draws and narrows the interval by about sqrt(5); "
        "resampling tracks (with their replicates averaged, or their seeds as runs) gives "
        "the interval of the question asked, the completion on a new track. The v1 and "
        "rliable episode-level intervals differ by their random draws only.\n\n"
        f"Power: the run variance {run_var:.1f} px^2 (marked assumed) is the variance of "
        "the 5 training seeds' mean RMS error (`V1_PPO_SEED_RMS_PX`, from "
        "`results/leaderboard.md`), taken as the seed effect of every learned entry; the "
        "committed episodes hold one shipped model, which cannot show it."
    )
    return summarise(
        rows, out_dir, reps=reps, run_var_px2=run_var, extra_sections=[note],
        title="Statistics of the protocol v1 leaderboard (rliable)",
    )  # fmt: skip


if __name__ == "__main__":
    print(v1_report())
