"""Deprecated (kept for the callers of 0.2's names: benchmarks, tests, notebooks): the
protocol v2 leaderboard is :func:`amr_gym.bench.runner.run` on
``protocol_by_name("v2")`` (every entry on every tier, block by block, reported in the
``v2`` layout of :mod:`amr_gym.bench.report`), and :func:`rewrite` is
:func:`amr_gym.bench.runner.rewrite` (``python -m amr_gym.bench.report v2``).

The result set ``out_dir/leaderboard_v2/`` is written all or nothing
(:func:`amr_gym.utils.atomic.result_set`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from amr_gym.bench.protocol_v2 import (  # noqa: F401  (re-exported)
    ENTRY_FAMILIES,
    RESULT_SET,
    TIERS,
    V2_ENTRIES,
    check_tiers,
    protocol_v2,
)
from amr_gym.bench.report import V2_EPISODE_COLUMNS as EPISODE_FILE_COLUMNS  # noqa: F401
from amr_gym.bench.runner import (  # noqa: F401  (re-exported)
    RunResult,
    _run_builtin,
    block_label,
    obs_mode_of,
)


def run(
    specs: Sequence[str] = V2_ENTRIES,
    tiers: Sequence[str] = tuple(TIERS),
    out_dir: str | Path | None = "results",
    **options: Any,
) -> RunResult:
    """Score every entry on every tier and write ``out_dir/leaderboard_v2/``
    (``out_dir=None``: write nothing). ``options`` are :func:`amr_gym.bench.runner.run`'s
    (``scale`` shrinks every tier's track count per family, and tier (e)'s ensemble).

    Raises:
        ValueError: an unknown tier, a bad scale, two entries of one name.
    """
    from amr_gym.bench import runner

    return runner.run(protocol_v2(), specs, check_tiers(tiers), out_dir, **options)


def write(result: RunResult, out_dir: Path, *, reps: int = 2000) -> list[Path]:
    """Every file of the result set, published together as ``out_dir/leaderboard_v2/``."""
    from amr_gym.bench import runner

    return runner.write(result, out_dir, reps=reps)


def rewrite(path: str | Path = "results/leaderboard_v2", *, reps: int = 2000) -> list[Path]:
    """Recompute the tables, statistics and figures of a result set from its
    ``episodes.csv`` (no episode is run again) and publish the set anew.
    """
    from amr_gym.bench import runner

    return runner.rewrite(protocol_v2(), path, reps=reps)
