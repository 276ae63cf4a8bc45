"""One report for every protocol (:func:`build`): a protocol's result set is written in
the layout its :attr:`~amr_gym.bench.protocols.TieredProtocol.report` names, and a
:class:`Layout` is data: which README sections, per-tier parts, data files and figure
groups, in which order, which episode columns, and the layout's own words.

:data:`LAYOUTS`:

- ``v1``: one table over episodes (:mod:`~amr_gym.bench.report.summary`):
  ``leaderboard.md``, ``leaderboard.csv`` (one row per entry, bootstrap CIs over
  episodes), ``leaderboard_episodes.csv`` and ``leaderboard.png``;
- ``v2`` and ``tiered`` (v3): tiered result sets (:func:`~amr_gym.bench.report.sections.render`):
  ``README.md``, ``tier_<t>.md`` / ``.csv``, the robustness curves, the gap and the figures,
  with rliable's statistics over tasks (:mod:`~amr_gym.bench.report.tiers`). ``v2`` puts
  the verdict (with where each learned entry loses on the shift tier) last; ``tiered``
  puts it first, with each tier's leading pair, the power check, the feasibility
  screening and the worlds.

The package's modules: :mod:`~amr_gym.bench.report.tiers` (the statistics of a tier),
:mod:`~amr_gym.bench.report.sections` (Markdown sections and the tiered renderer),
:mod:`~amr_gym.bench.report.figures`, :mod:`~amr_gym.bench.report.summary` (v1's table
over episodes) and :mod:`~amr_gym.bench.report.statistics` (the rliable report of a set of
episodes, ``results/stats/``).

No file of a result set holds a wall-clock time (the runner logs it), so a rerun writes
the same bytes. Every file is computed from the episode rows as the episode file holds them
(:func:`as_written`: 6 significant digits), in a run as in a rendering from that file
(:func:`read_rows`, :func:`amr_gym.bench.runner.rewrite`), so both write the same bytes.

This package imports no gymnasium.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from amr_gym.bench import scoring
from amr_gym.bench.report import sections
from amr_gym.bench.report.summary import EPISODE_FILE_COLUMNS as V1_EPISODE_COLUMNS
from amr_gym.bench.report.summary import files as summary_files
from amr_gym.bench.report.summary import v1_result
from amr_gym.bench.report.tiers import curves, leading_pair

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
#: Columns of ``curves.csv``: per entry, shift and size, the means over tasks.
CURVE_COLUMNS: tuple[str, ...] = (
    "policy",
    "family",
    "shift",
    "shift_size",
    "episodes",
    "completed",
    "rms_error_px",
    "lap_error_px",
)
#: Figure options of every layout's ``savefig``.
_TIGHT: Mapping[str, Any] = {"dpi": 90, "bbox_inches": "tight"}


@dataclass(frozen=True)
class Layout:
    """How a result set is written, as data.

    Attributes:
        readme: the README's sections in order (keys of
            :data:`~amr_gym.bench.report.sections.README_SECTIONS`).
        tier_sections: the parts of each tier's section and ``tier_<t>.md`` (keys of
            :data:`~amr_gym.bench.report.sections.TIER_SECTIONS`).
        data_files: the CSV files (keys of
            :data:`~amr_gym.bench.report.sections.DATA_FILES`).
        figures: the figure groups (keys of :data:`~amr_gym.bench.report.figures.FIGURES`).
        episode_columns: the columns of the episode file.
        episode_file: the episode file's name.
        curve_columns: the columns of ``curves.csv``.
        feasibility_columns: the columns of ``feasibility.csv`` (empty: none written).
        words: the layout's wording: ``about`` (result -> the protocol line), ``scores``
            (what the scores are), ``files`` (the data files, before the figures' names).
        figure_options: the keyword arguments of every figure's ``savefig``.
        build: ``(result, layout, reps=..., workers=...) -> (texts, figures)``: the renderer
            (tiered result sets: :func:`~amr_gym.bench.report.sections.render`).
    """

    readme: tuple[str, ...] = ()
    tier_sections: tuple[str, ...] = ()
    data_files: tuple[str, ...] = ()
    figures: tuple[str, ...] = ()
    episode_columns: tuple[str, ...] = EPISODE_COLUMNS
    episode_file: str = "episodes.csv"
    curve_columns: tuple[str, ...] = CURVE_COLUMNS
    feasibility_columns: tuple[str, ...] = ()
    words: Mapping[str, Any] = field(default_factory=dict)
    figure_options: Mapping[str, Any] = field(default_factory=lambda: dict(_TIGHT))
    build: Callable[..., tuple[dict[str, str], dict[str, Any]]] = sections.render


def _v1(
    result, layout: Layout, *, reps: int = 2000, workers: int = 1
) -> tuple[dict[str, str], dict[str, Any]]:
    """v1's files (``reps`` is v1's fixed 2000; one process)."""
    return summary_files(v1_result(result), result.extra_sections)


def _v2_about(result) -> str:
    import amr_gym
    from amr_gym.bench.protocol_v2 import describe

    d = describe()
    return (
        f"Protocol v{d['protocol_version']}, env `{d['env_id']}`, amr-gym "
        f"{amr_gym.__version__}, calibration `{d['calibration_id']}`, scale {result.scale:g}. "
        f"Training families {', '.join(d['train_families'])} (track seeds "
        f"{d['train_seeds'][0]}-{d['train_seeds'][1]}); held-out families "
        f"{', '.join(d['heldout_families'])}; test seeds from {d['test_seed_base']}. "
        "`competition` and `pro-*` are calibration targets, not test tracks: tier (e) is "
        f"the paper's experiment. Rules and sizes: `{result.protocol.rules}`."
    )


def _tiered_about(result) -> str:
    import amr_gym

    p = result.protocol
    return f"Protocol v{p.version}, amr-gym {amr_gym.__version__}, scale {result.scale:g}. "


_V2_SCORES = (
    "Scores: laps completed; RMS error over the steps driven; the lap-equivalent error "
    "`e = sqrt(c rms^2 + (1 - c) 160^2)` (a lost line charged half the image for the rest "
    "of the lap); the tracking score `1 - e / 160` (IQM and optimality gap, rliable); the "
    "tier-level score 0 = P, 1 = the best classical entry. 95 % CIs from rliable's "
    "stratified bootstrap over tracks (and training seeds), never over episodes. "
    "P(X > Y): the probability that X's tracking score beats Y's on a random task."
)
_TIERED_SCORES = (
    "Scores: laps completed; RMS error over the steps driven; the lap-equivalent error "
    "`e = sqrt(c rms^2 + (1 - c) 160^2)` (a line lost after a fraction `c` of the lap "
    "is charged half the image for the rest: no reward for an early loss); the tracking "
    "score `1 - e / 160` (IQM, optimality gap, P(X > Y); rliable's stratified bootstrap "
    "over tasks, never over episodes)."
)

#: The report layouts by name (:attr:`~amr_gym.bench.protocols.TieredProtocol.report`).
LAYOUTS: dict[str, Layout] = {
    "v1": Layout(
        episode_columns=V1_EPISODE_COLUMNS,
        episode_file="leaderboard_episodes.csv",
        figure_options={"dpi": 90},
        build=_v1,
    ),
    "v2": Layout(
        readme=(
            "title",
            "about",
            "scores",
            "failures",
            "tiers",
            "gap",
            "verdict_by_shift",
            "files",
        ),
        tier_sections=("table", "ensemble", "poi", "half_widths"),
        data_files=("tiers", "gap", "curves"),
        figures=("robustness", "tiers", "improvement"),
        episode_columns=V2_EPISODE_COLUMNS,
        curve_columns=tuple(c for c in CURVE_COLUMNS if c != "rms_error_px"),
        words={
            "about": _v2_about,
            "scores": _V2_SCORES,
            "files": "`episodes.csv` (every episode), `tier_<t>.md` and `tier_<t>.csv` (per "
            "tier), `gap.csv`, `curves.csv`; figures: ",
        },
    ),  # fmt: skip
    "tiered": Layout(
        readme=(
            "title",
            "verdict_leading",
            "power",
            "about",
            "scores",
            "failures",
            "feasibility",
            "worlds",
            "tiers",
            "curves",
            "gap",
            "files",
        ),
        tier_sections=("table", "ensemble", "poi"),
        data_files=("tiers", "curves", "gap", "leading"),
        figures=("robustness", "tiers", "improvement"),
        feasibility_columns=FEASIBILITY_COLUMNS,
        words={
            "about": _tiered_about,
            "scores": _TIERED_SCORES,
            "files": "`episodes.csv` (every episode, with the world digest), `feasibility.csv` "
            "(every drawn task and the reference's outcome), `tier_<t>.md`, `tier_<t>.csv`, "
            "`leading.csv`, `curves.csv`, `gap.csv`; figures: ",
        },
    ),  # fmt: skip
}


def build(result, *, reps: int = 2000, workers: int = 1) -> tuple[dict[str, str], dict[str, Any]]:
    """The text files and figures of a run's result set in its protocol's layout (a
    tiered set's statistics on up to ``workers`` processes, the same files).
    """
    layout = LAYOUTS[result.protocol.report]
    return layout.build(result, layout, reps=reps, workers=workers)


#: The number columns of an episode file (read back as floats, empty = NaN).
_NUMBERS = tuple(c for c in scoring.EPISODE_COLUMNS if c not in ("policy", "track", "plant",
                 "seed", "steps", "end")) + ("measurement_noise_px", "start_offset_px")  # fmt: skip


def parse_rows(text: str) -> list[dict[str, Any]]:
    """Episode rows from the text of an episode file: the number columns as floats (empty:
    NaN), the others as written.
    """
    import csv
    import io

    rows = list(csv.DictReader(io.StringIO(text, newline="")))
    for r in rows:
        for key in _NUMBERS:
            if key in r:
                r[key] = float(r[key]) if r[key] != "" else math.nan
    return rows


def as_written(rows, report: str) -> list[dict[str, Any]]:
    """``rows`` as the episode file of layout ``report`` holds them and :func:`read_rows`
    reads them back (6 significant digits, :func:`amr_gym.bench.scoring.to_csv`): what a
    result set's tables, statistics and figures are computed from, in a run and in a
    rendering from the file alike, so that both write the same bytes.
    """
    return parse_rows(scoring.to_csv(rows, list(LAYOUTS[report].episode_columns)))


def read_rows(protocol, path: str | Path) -> list[dict[str, Any]]:
    """The rows of a result set of ``protocol`` (its layout's episode file), numbers as
    floats (empty: NaN), for :func:`amr_gym.bench.runner.write` to render the set again
    without running an episode (a tiered set: :func:`amr_gym.bench.runner.rewrite`).

    Raises:
        ValueError: a set with no episodes.
    """
    file = Path(path) / LAYOUTS[protocol.report].episode_file
    rows = parse_rows(file.read_text(encoding="utf-8"))
    if not rows:
        raise ValueError(f"{file} holds no episodes")
    return rows


__all__ = [
    "CURVE_COLUMNS",
    "EPISODE_COLUMNS",
    "FEASIBILITY_COLUMNS",
    "LAYOUTS",
    "V2_EPISODE_COLUMNS",
    "Layout",
    "as_written",
    "build",
    "curves",
    "leading_pair",
    "parse_rows",
    "read_rows",
]
