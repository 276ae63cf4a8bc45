"""One table over episodes, the ``v1`` layout of :mod:`amr_gym.bench.report` (protocol
v1's leaderboard): per entry, the mean over episodes of lap completion, RMS
tracking error (pixels) and control effort (RMS dV, volts) with 95 % bootstrap confidence
intervals over episodes (percentile method, 2000 resamples, fixed generator seed), and the
effort relative to the paper's lead compensator; ``leaderboard.md``, ``leaderboard.csv``,
``leaderboard_episodes.csv`` and ``leaderboard.png``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.bench import scoring
from amr_gym.bench.entries import Failure
from amr_gym.bench.protocol import ENV_ID, Protocol

#: Columns of ``leaderboard_episodes.csv``.
EPISODE_FILE_COLUMNS: tuple[str, ...] = scoring.EPISODE_COLUMNS + (
    "source",
    "env_id",
    "package_version",
    "protocol",
    "protocol_version",
    "measurement_noise_px",
    "start_offset_px",
)

#: Columns of ``leaderboard.csv``.
SUMMARY_COLUMNS: tuple[str, ...] = (
    "policy",
    "episodes",
    "completed",
    "completed_lo",
    "completed_hi",
    "rms_error_px",
    "rms_error_px_lo",
    "rms_error_px_hi",
    "max_error_px",
    "rms_dv",
    "rms_dv_lo",
    "rms_dv_hi",
    "effort_vs_lead",
    "lap_time_s",
    "plant",
    "env_id",
    "package_version",
    "protocol",
    "protocol_version",
    "seeds",
    "tracks",
)

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


@dataclass
class Result:
    """Rows, summaries and failures of one leaderboard run."""

    protocol: Protocol
    rows: list[dict[str, Any]] = field(default_factory=list)
    summaries: list[dict[str, Any]] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    #: Captured stdout and stderr of isolated entries, by entry name.
    outputs: dict[str, str] = field(default_factory=dict)


def bootstrap_ci(
    values: Sequence[float],
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = 0.95,
) -> tuple[float, float, float]:
    """Mean and percentile bootstrap confidence interval of the mean.

    NaNs are dropped; an empty input gives NaNs; a single value gives a zero-width
    interval.
    """
    x = np.asarray([v for v in values if math.isfinite(float(v))], dtype=np.float64)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(x.mean()), float(lo), float(hi)


def summarise(
    policy: str, rows: Sequence[dict[str, Any]], protocol: Protocol, lead_rms_dv: float | None
) -> dict[str, Any]:
    """One leaderboard row from an entry's episodes."""
    out: dict[str, Any] = {"policy": policy, "episodes": len(rows)}
    for key in ("completed", "rms_error_px", "rms_dv"):
        mean, lo, hi = bootstrap_ci([r[key] for r in rows])
        out.update({key: mean, f"{key}_lo": lo, f"{key}_hi": hi})
    agg = scoring.aggregate(rows)
    out["max_error_px"] = agg["max_error_px"]
    out["lap_time_s"] = agg["lap_time_s"]
    out["effort_vs_lead"] = out["rms_dv"] / lead_rms_dv if lead_rms_dv else math.nan
    out.update(
        {
            "plant": protocol.plant,
            **{
                k: protocol.row_fields()[k]
                for k in ("env_id", "package_version", "protocol", "protocol_version")
            },
            "seeds": " ".join(str(s) for s in protocol.seeds),
            "tracks": " ".join(protocol.tracks),
        }
    )
    return out


def v1_result(done, protocol: Protocol | None = None) -> Result:
    """A runner's result (:class:`amr_gym.bench.runner.RunResult`) of a v1 protocol as
    the leaderboard's :class:`Result`, with one summary per entry that ran.
    """
    if protocol is None:
        (block,) = done.protocol.blocks[done.tiers[0]]
        protocol = block.protocol()
    per_entry: dict[str, list[dict[str, Any]]] = {}
    for r in done.rows:
        per_entry.setdefault(r["policy"], []).append(r)
    lead = per_entry.get("lead")
    lead_dv = float(np.mean([r["rms_dv"] for r in lead])) if lead else None
    result = Result(protocol, list(done.rows), failures=list(done.failures))
    result.summaries = [summarise(n, rows, protocol, lead_dv) for n, rows in per_entry.items()]
    result.outputs = dict(done.outputs)
    return result


def files(result: Result, extra_sections: Sequence[str] = ()) -> tuple[dict[str, str], dict]:
    """The v1 result set: its four files (name -> text, name -> figure)."""
    texts = {
        "leaderboard_episodes.csv": scoring.to_csv(result.rows, EPISODE_FILE_COLUMNS),
        "leaderboard.csv": scoring.to_csv(result.summaries, SUMMARY_COLUMNS),
        "leaderboard.md": markdown(result, extra_sections),
    }
    return texts, {"leaderboard.png": chart_figure(result)}


def _ci(row: dict[str, Any], key: str, fmt: str, scale: float = 1.0) -> str:
    mean, lo, hi = (row[key] * scale, row[f"{key}_lo"] * scale, row[f"{key}_hi"] * scale)
    if not math.isfinite(mean):
        return "-"
    return f"{mean:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _one_line(text: str) -> str:
    """``text`` on one line with ``|`` escaped (a user's message cannot add table rows)."""
    return " ".join(str(text).split()).replace("|", "\\|")


def markdown(result: Result, extra_sections: Sequence[str] = ()) -> str:
    """The leaderboard as a Markdown document."""
    p = result.protocol
    lines = [
        "# AMRTrack-v0 leaderboard",
        "",
        f"Protocol `{p.name}` v{p.version}, env `{ENV_ID}`, amr-gym "
        f"{p.row_fields()['package_version']}, plant `{p.plant}`.",
        f"Held-out tracks: {', '.join(f'`{t}`' for t in p.tracks)}; reset seeds "
        f"{', '.join(str(s) for s in p.seeds)}; measurement noise "
        f"{p.conditions.get('measurement_noise_px', 0.0)} px (std), start offset "
        f"+-{p.conditions.get('start_offset_px', 0.0)} px. One episode per track and seed "
        f"({len(p.episodes)} per entry), one lap each.",
        "",
        "Means over episodes with 95 % bootstrap confidence intervals. RMS error is over "
        "the steps an episode lasted (a lost line ends it early). Effort is RMS dV; "
        "`effort / lead` divides it by the lead compensator's.",
        "",
        "| entry | laps completed, % | RMS error, px | max error, px | RMS dV, V "
        "| effort / lead | lap time, s |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in sorted(result.summaries, key=lambda r: (-r["completed"], r["rms_error_px"])):
        lap = f"{row['lap_time_s']:.2f}" if math.isfinite(row["lap_time_s"]) else "-"
        ratio = row["effort_vs_lead"]
        ratio = f"{ratio:.2f}" if math.isfinite(ratio) else "- (no lead entry)"
        lines.append(
            f"| {row['policy']} | {_ci(row, 'completed', '.0f', 100.0)} "
            f"| {_ci(row, 'rms_error_px', '.2f')} | {row['max_error_px']:.1f} "
            f"| {_ci(row, 'rms_dv', '.3f')} | {ratio} | {lap} |"
        )
    if result.failures:
        lines += ["", "## Entries that failed", ""]
        lines += [f"- {_one_line(f.message)}" for f in result.failures]
    for section in extra_sections:
        lines += ["", section.rstrip()]
    lines += [
        "",
        "Per-episode rows: `leaderboard_episodes.csv`. Regenerate with `amr-gym leaderboard`.",
        "",
    ]
    return "\n".join(lines)


def chart_figure(result: Result):
    """Bar chart of RMS error and effort per entry with the CIs (a matplotlib figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result.summaries
    names = [r["policy"] for r in rows]
    x = np.arange(len(rows))
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6))
    for ax, key, label, scale in (
        (axes[0], "completed", "laps completed, %", 100.0),
        (axes[1], "rms_error_px", "RMS error, px", 1.0),
        (axes[2], "rms_dv", "RMS dV, V", 1.0),
    ):
        mean = np.array([r[key] for r in rows]) * scale
        err = (
            np.array([[r[key] - r[f"{key}_lo"], r[f"{key}_hi"] - r[key]] for r in rows]).T * scale
            if rows
            else None
        )
        ax.bar(x, mean, yerr=err, capsize=4, color=[f"C{i}" for i in range(len(rows))])
        ax.set_xticks(x, names, rotation=30, ha="right")
        ax.set_title(label)
        lead = next((r for r in rows if r["policy"] == "lead"), None)
        if key == "rms_dv" and lead is not None:
            ax.axhline(2.0 * lead["rms_dv"], color="k", ls="--", lw=1)
            ax.annotate(
                "2x lead", (x[-1], 2.0 * lead["rms_dv"]), va="bottom", ha="right", fontsize=8
            )
    fig.suptitle(
        f"{ENV_ID}, protocol {result.protocol.name} v{result.protocol.version}, "
        f"plant {result.protocol.plant} (95 % bootstrap CI)"
    )
    fig.tight_layout()
    return fig


def chart(result: Result, path: Path) -> Path:
    """:func:`chart_figure` written to ``path`` (atomically)."""
    import matplotlib.pyplot as plt

    from amr_gym.utils.atomic import save_figure

    fig = chart_figure(result)
    try:
        return save_figure(path, fig, dpi=90)
    finally:
        plt.close(fig)
