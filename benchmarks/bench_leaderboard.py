"""The full leaderboard, scored by the scalar loop and by the batched one (the native
vector env), in one run; writes its section of ``results/benchmarks.md``.

Run: ``python benchmarks/bench_leaderboard.py [--out results/benchmarks.md]``.

Both runs score the default entries (P, lead, PID, PPO) on the default protocol with
nothing written (``out_dir=None``), after one warm-up episode of each path so that numba's
compilation is not timed. The rows are compared: equal for the classical entries, and for
PPO equal in steps, ends and laps with scores within 1e-5 relative (its network sums a
batch in another order).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _sections import markers, write_section  # noqa: E402

from amr_gym.bench import leaderboard  # noqa: E402
from amr_gym.bench.protocol import default_protocol, tiny_protocol  # noqa: E402

NAME = "bench_leaderboard"


def timed(batched: bool, protocol) -> tuple[float, list[dict]]:
    """Wall-clock seconds of one leaderboard, and its rows."""
    start = time.perf_counter()
    result = leaderboard.run(protocol=protocol, out_dir=None, progress=False, batched=batched)
    return time.perf_counter() - start, result.rows


def compare(scalar: list[dict], batched: list[dict]) -> tuple[int, int, float]:
    """(rows equal, rows with the same steps, ends and completion, largest relative difference
    of a score among the rest).
    """
    equal, same_shape, worst = 0, 0, 0.0
    for a, b in zip(scalar, batched, strict=True):
        if a == b:
            equal += 1
            continue
        if (a["steps"], a["end"], a["completed"]) == (b["steps"], b["end"], b["completed"]):
            same_shape += 1
        for key, value in a.items():
            other = b[key]
            if isinstance(value, float) and math.isfinite(value) and value != other:
                worst = max(worst, abs(value - other) / max(abs(value), 1e-12))
    return equal, same_shape, worst


def main(argv: list[str] | None = None) -> int:
    """Time both paths, compare their rows, print and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    for batched in (False, True):  # warm-up: compile the kernels, load the model
        timed(batched, tiny_protocol())
    protocol = default_protocol()
    t_scalar, rows_scalar = timed(False, protocol)
    t_batched, rows_batched = timed(True, protocol)
    equal, same_shape, worst = compare(rows_scalar, rows_batched)
    begin, end = markers(NAME)
    text = "\n".join(
        [
            begin,
            "## The leaderboard, scalar and batched (`benchmarks/bench_leaderboard.py`)",
            "",
            f"Same run; default entries and protocol ({len(protocol.episodes)} episodes each), "
            f"nothing written; load average at the end {os.getloadavg()[0]:.1f} on "
            f"{os.cpu_count()} cores.",
            "",
            "| scoring loop | wall s | speed-up | target |",
            "|---|---|---|---|",
            f"| scalar (one env per episode) | {t_scalar:.2f} | 1.00 |  |",
            f"| batched (native vector env) | {t_batched:.2f} | {t_scalar / t_batched:.2f} | "
            f">= 5 x: {'met' if t_scalar / t_batched >= 5 else 'NOT met'} |",
            "",
            f"Rows: {equal} of {len(rows_scalar)} identical; the other {len(rows_scalar) - equal} "
            f"(PPO) have the same steps, ends and laps in {same_shape} cases, scores within "
            f"{worst:.1e} relative.",
            end,
        ]
    )
    print(text)
    print(f"wrote {write_section(args.out, NAME, text)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
