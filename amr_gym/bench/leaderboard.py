"""The leaderboard of protocol v1: every entry through the evaluation protocol, with
confidence intervals, as Markdown, CSV and a chart; and the helpers every protocol's
runner (:mod:`amr_gym.bench.runner`) uses: :func:`run_entry` (one loaded entry on one set
of episodes), :func:`check_names`, :class:`Failure`.

:func:`run` is the one runner on a v1 protocol
(:func:`amr_gym.bench.protocols.from_v1`); this module holds v1's tables and chart
(:func:`files`, the ``v1`` layout of :mod:`amr_gym.bench.report`).

Each entry (a built-in, a user's ``file.py:callable`` or an SB3 zip; see
:mod:`amr_gym.baselines.loader`) drives one episode per (track, seed) of the protocol
(:mod:`amr_gym.bench.protocol`). Per entry the summary reports the mean over episodes of lap
completion, RMS tracking error (pixels) and control effort (RMS dV, volts) with 95 %
bootstrap confidence intervals over episodes (percentile method, 2000 resamples, fixed
generator seed), and the effort relative to the paper's lead compensator.

A user's entry runs in a process of its own with a timeout and its output captured
(:mod:`amr_gym.bench.isolation`). An entry that cannot be loaded, whose policy raises,
exits, hangs or returns a NaN, a non-number or an action of the wrong shape is reported
dead with a message naming the entry (and the episode); the other entries' results are
still written. Entry names must be unique and free of ``|`` and line breaks.

Files: the result set ``out_dir/leaderboard/`` (written all or nothing, with
``MANIFEST.json``; :mod:`amr_gym.utils.atomic`) holds ``leaderboard.md``,
``leaderboard.csv`` (one row per entry, with CIs), ``leaderboard_episodes.csv`` (one row
per episode) and ``leaderboard.png``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.bench import scoring
from amr_gym.bench.protocol import (  # noqa: F401  (DEFAULT_ENTRIES, RESULT_SET: re-exported)
    DEFAULT_ENTRIES,
    ENV_ID,
    RESULT_SET,
    Protocol,
    default_protocol,
)

_log = logging.getLogger(__name__)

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
class Failure:
    """An entry that could not be scored."""

    policy: str
    message: str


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


def run_entry(
    entry,
    protocol: Protocol,
    *,
    tick: Callable[[], None] | None = None,
    batched: bool = True,
    label: str | None = None,
) -> list[dict[str, Any]]:
    """Every episode of the protocol for one loaded entry, in this process; raises
    ``PolicyError``.

    With ``batched`` (the default), an entry that can act on a batch
    (:func:`amr_gym.bench.batched.can_batch`: P, lead, PID, LQG, feedforward, PPO, PPO-DR,
    RPPO, on the settings the vector env batches) runs all its episodes together in the
    native vector env (:func:`amr_gym.bench.batched.run_batched`): the same rows as the
    scalar loop, bit for bit for the classical entries; a network sums a batch in
    another order than one observation, so PPO's and RPPO's scores agree to about 1e-6
    relative (same steps, ends and laps). ``batched=False`` is the scalar loop. The
    logger ``amr_gym.bench.leaderboard`` says which path ran and why, one line (INFO)
    per call: ``"PPO-CNN on tier c: scalar loop (image observations are not batched)"``,
    the block named by ``label`` (default: the protocol's name).
    """
    from amr_gym.baselines.ppo import torch_threads
    from amr_gym.bench.batched import run_batched, scalar_reason
    from amr_gym.bench.evaluation import run_episodes, trained_on_warning

    message = trained_on_warning(entry.controller, str(protocol.plant), entry.name)
    if message is not None:
        import warnings

        warnings.warn(message, stacklevel=2)
    fields = {"source": entry.source, **protocol.row_fields()}
    env_id = getattr(protocol, "env_id", ENV_ID)
    reason = scalar_reason(entry.controller, protocol.env_kwargs) if batched else "batched=False"
    if reason is None and not _has_vector_env(env_id):
        reason = f"{env_id} has no native vector env"
    where = label or f"protocol {protocol.name}"
    n = len(protocol.episodes)
    if reason is None:
        _log.info("%s on %s: vector env (%d episodes batched)", entry.name, where, n)
    else:
        _log.info("%s on %s: scalar loop (%s)", entry.name, where, reason)
    with torch_threads(1):
        if reason is None:
            kwargs = {} if env_id == ENV_ID else {"env_id": env_id}
            episodes = run_batched(
                entry.controller,
                protocol.episodes,
                name=entry.name,
                env_kwargs=protocol.env_kwargs,
                **kwargs,
            )
            rows = [{**episode.row, **fields} for episode in episodes]
            for _ in rows:
                if tick is not None:
                    tick()
            return rows
        return run_episodes(
            entry.controller,
            protocol.episodes,
            name=entry.name,
            env_id=env_id,
            env_kwargs=protocol.env_kwargs,
            row_fields=fields,
            tick=tick,
        )


def _has_vector_env(env_id: str) -> bool:
    """Whether ``env_id`` is registered with a native vector env."""
    import gymnasium as gym

    import amr_gym  # noqa: F401  (registers the envs)

    return getattr(gym.spec(env_id), "vector_entry_point", None) is not None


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


def check_names(specs: Sequence[str]) -> list[str]:
    """The entries' names; raises ``EntryError`` for a name that would break the tables
    and ``ValueError`` for two entries of one name.
    """
    from amr_gym.baselines.loader import entry_name

    names = [entry_name(spec) for spec in specs]
    seen: dict[str, str] = {}
    for spec, name in zip(specs, names, strict=True):
        if name in seen:
            raise ValueError(
                f"two entries are named {name!r} ({seen[name]!r} and {spec!r}); "
                "rename one with NAME=SPEC"
            )
        seen[name] = spec
    return names


def run(
    specs: Sequence[str] = DEFAULT_ENTRIES,
    protocol: Protocol | None = None,
    out_dir: str | Path | None = "results",
    **options: Any,
) -> Result:
    """Score every entry and write the result set ``out_dir/leaderboard/``
    (``out_dir=None``: write nothing): :func:`amr_gym.bench.runner.run` on the v1
    ``protocol`` (default: :func:`default_protocol`).

    ``options`` are the runner's: ``progress``, ``isolate`` (each user entry, a file or
    a zip, in a process of its own with a timeout and its output captured; the rows are
    the same either way), ``timeout_s``, ``unsafe_load``, ``batched`` (the built-in
    entries' episodes together, :func:`run_entry`), ``ray_address`` (the entries as Ray
    tasks, the same rows and files), ``extra_sections`` (Markdown appended to
    ``leaderboard.md``).

    Raises:
        ValueError: two entries of one name, or a name with ``|`` or a line break, or a
            malformed ``ray_address``.
        amr_gym.utils.engine.EngineError: no Ray installed, or no cluster at the address.
    """
    from amr_gym.bench import runner
    from amr_gym.bench.protocols import from_v1

    protocol = protocol or default_protocol()
    done = runner.run(from_v1(protocol), specs, None, out_dir, **options)
    result = v1_result(done, protocol)
    result.files = done.files
    return result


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


def write(result: Result, out_dir: Path, extra_sections: Sequence[str] = ()) -> list[Path]:
    """The four result files, published together as ``out_dir/leaderboard/``
    (:func:`amr_gym.utils.atomic.result_set`, with ``MANIFEST.json``).
    """
    import matplotlib.pyplot as plt

    from amr_gym.utils.atomic import result_set

    texts, figures = files(result, extra_sections)
    try:
        with result_set(Path(out_dir) / RESULT_SET) as rs:
            out = [rs.write_text(n, t) for n, t in texts.items()]
            out += [rs.save_figure(n, f, dpi=90) for n, f in figures.items()]
    finally:
        for fig in figures.values():
            plt.close(fig)
    return out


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
