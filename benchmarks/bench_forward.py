"""Every shipped zip's action on one observation: SB3's ``predict`` against the exact
per-row forward (:mod:`amr_gym.baselines.forward`), on one and two torch threads, in one
run; writes its section of ``results/benchmarks.md``.

Run: ``python benchmarks/bench_forward.py [--calls 300]``.

Per zip and thread count: microseconds per call (best of ``REPEATS`` interleaved
timings of ``--calls`` calls each, on random observations in the model's box), and
whether every action of the forward equals ``predict``'s bit for bit.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sections import markers, write_section  # noqa: E402

from amr_gym.baselines.learned import SHIPPED  # noqa: E402
from amr_gym.baselines.ppo import SHIPPED_MODEL, load_model, torch_threads  # noqa: E402

NAME = "bench_forward"
REPEATS = 3


def _observations(model, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    space = model.observation_space
    if space.dtype == np.uint8:
        return [rng.integers(0, 256, size=space.shape, dtype=np.uint8) for _ in range(n)]
    return list(rng.uniform(-1.0, 1.0, size=(n, *space.shape)).astype(np.float32))


def _time(call, obs: list[np.ndarray]) -> float:
    state = None
    began = time.perf_counter()
    for o in obs:
        _, state = call(o, state, None, True)
    return (time.perf_counter() - began) / len(obs)


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    zips = {"PPO": SHIPPED_MODEL, **SHIPPED}
    table = []
    for name, path in zips.items():
        model = load_model(path)
        obs = _observations(model, args.calls)
        for threads in (1, 2):
            with torch_threads(threads):
                same = all(
                    np.array_equal(
                        model.predict(o, None, None, True)[0],
                        model.policy.predict(o, None, None, True)[0],
                    )
                    for o in obs[:50]
                )
                slow = fast = float("inf")
                for _ in range(REPEATS):
                    slow = min(slow, _time(model.policy.predict, obs))
                    fast = min(fast, _time(model.predict, obs))
            table.append((name, model.kind, threads, slow, fast, same))
    load = os.getloadavg()[0]
    begin, end = markers(NAME)
    lines = [
        begin,
        "## One observation through a shipped zip: `predict` and the exact forward "
        "(`benchmarks/bench_forward.py`)",
        "",
        f"Same run; {args.calls} random observations per zip, best of {REPEATS}; load "
        f"average at the end {load:.1f} on {os.cpu_count()} cores. Microseconds per call "
        "(the recurrent one carries its LSTM state); 'same': the first 50 actions equal "
        "bit for bit.",
        "",
        "| zip | kind | torch threads | SB3 predict, us | exact forward, us | x | same |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, kind, threads, slow, fast, same in table:
        lines.append(
            f"| {name} | {kind} | {threads} | {1e6 * slow:.0f} | {1e6 * fast:.0f} | "
            f"{slow / fast:.1f} | {'yes' if same else 'NO'} |"
        )
    lines.append(end)
    text = "\n".join(lines)
    print(text)
    write_section(args.out, NAME, text)
    return 0 if all(row[-1] for row in table) else 1


if __name__ == "__main__":
    raise SystemExit(main())
