"""The leaderboard of protocol v1: every entry through the evaluation protocol, with
confidence intervals, as Markdown, CSV and a chart.

Each entry (a built-in, a user's ``file.py:callable`` or an SB3 zip; see
:mod:`amr_gym.baselines.loader`) drives one episode per (track, seed) of the protocol
(:mod:`amr_gym.bench.protocol`): :func:`run` is the one runner
(:func:`amr_gym.bench.runner.run`) on the protocol as data
(:func:`amr_gym.bench.protocols.from_v1`). The tables and chart are
:mod:`amr_gym.bench.report.summary`; one entry on a set of episodes is
:func:`amr_gym.bench.entries.run_entry`. Both are importable from here too.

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

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from amr_gym.bench.entries import Failure, check_names, run_entry  # noqa: F401
from amr_gym.bench.protocol import (  # noqa: F401  (re-exported)
    DEFAULT_ENTRIES,
    ENV_ID,
    RESULT_SET,
    Protocol,
    default_protocol,
)
from amr_gym.bench.report.summary import (  # noqa: F401  (re-exported)
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    EPISODE_FILE_COLUMNS,
    SUMMARY_COLUMNS,
    Result,
    bootstrap_ci,
    chart,
    chart_figure,
    files,
    markdown,
    summarise,
    v1_result,
)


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
