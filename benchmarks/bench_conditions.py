"""Step rate of AMRTrack-v0 under conditions against the nominal robot, measured in the
same run on one core; writes its section of ``results/benchmarks.md``.

Run: ``python benchmarks/bench_conditions.py [--steps N] [--repeats R]``.

Every env is ``gym.make("AMRTrack-v0", conditions=...)`` on ``competition``, driven by
the paper's lead compensator on ``info["centroid_px"]``; an episode end resets (so the
world drawn at each reset, a robot of the ensemble with its camera, is part of the cost).
Each figure is the best of ``--repeats`` timed runs after a warm-up episode. The target
(issue 11): ``"randomized"`` with the fast centroid at >= 0.8 x the nominal rate.

The image disturbances a preset names are not applied until ``amr_gym.world.disturbances``
is wired to the env: the rows say so.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import amr_gym  # noqa: F401  (registers AMRTrack-v0)
from amr_gym.baselines.classical import LeadCompensator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sections import markers, write_section  # noqa: E402

#: Heading of this script's section in results/benchmarks.md.
HEADING = "## Step rate under conditions (benchmarks/bench_conditions.py)"
#: The issue's target: randomized (fast centroid) at this fraction of nominal, or more.
TARGET_RATIO = 0.8
CASES = (
    ("nominal, fast centroid", dict(conditions="nominal")),
    ("randomized, fast centroid", dict(conditions="randomized")),
    ("shifted, fast centroid", dict(conditions="shifted")),
    ("nominal, raster centroid", dict(conditions="nominal", centroid_method="raster")),
    ("randomized, raster centroid", dict(conditions="randomized", centroid_method="raster")),
)


def steps_per_second(env: gym.Env, steps: int, repeats: int) -> tuple[float, int]:
    """Best-of-``repeats`` steps per second and the resets of the best run."""
    lead = LeadCompensator()
    best, best_resets = 0.0, 0
    for r in range(repeats + 1):
        obs, info = env.reset(seed=r)
        lead.reset()
        resets = 0
        t0 = time.perf_counter()
        for _ in range(steps if r else 200):  # r = 0: warm-up
            obs, _, terminated, truncated, info = env.step(
                lead.act(np.array([info["centroid_px"]]))
            )
            if terminated or truncated:
                obs, info = env.reset()
                lead.reset()
                resets += 1
        rate = (steps if r else 200) / (time.perf_counter() - t0)
        if r and rate > best:
            best, best_resets = rate, resets
    return best, best_resets


def section(rows: list[tuple[str, float, int]], steps: int, repeats: int) -> str:
    """The Markdown of this script's section."""
    nominal = rows[0][1]
    lines = [
        HEADING,
        "",
        f"Regenerate with `python benchmarks/bench_conditions.py` (competition, lead "
        f"compensator, best of {repeats} x {steps} steps, resets included). Machine: "
        f"{platform.machine()}, Python {platform.python_version()}; load average at the "
        f"end {os.getloadavg()[0]:.1f} (compare the ratios).",
        "",
        "| env | steps/s | x nominal | resets | target |",
        "|---|---|---|---|---|",
    ]
    for name, rate, resets in rows:
        target = ""
        if name == "randomized, fast centroid":
            met = "met" if rate >= TARGET_RATIO * nominal else "NOT met"
            target = f">= {TARGET_RATIO} x nominal: {met}"
        lines.append(f"| {name} | {rate:.0f} | {rate / nominal:.3f} | {resets} | {target} |")
    lines += [
        "",
        'The presets\' image disturbances (`randomized`: "paper", `shifted`: "strong") '
        'are named in `info["conditions"]` but not yet drawn into the image by these '
        "rows (see the script's docstring).",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Measure every case and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    rows = []
    for name, kwargs in CASES:
        env = gym.make("AMRTrack-v0", track="competition", **kwargs)
        rate, resets = steps_per_second(env, args.steps, args.repeats)
        rows.append((name, rate, resets))
        print(f"{name}: {rate:.0f} steps/s ({resets} resets)")
    text = section(rows, args.steps, args.repeats)
    begin, end = markers("bench_conditions")
    write_section(args.out, "bench_conditions", f"{begin}\n{text.rstrip()}\n{end}")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
