"""Protocol v2 (or v3) tier by tier: every entry's wall time in the scalar loop and
batched (the native vector env), in one run; writes its section of
``results/benchmarks.md`` (``bench_tiers``, or ``bench_tiers_v3`` with ``--protocol v3``).

Run: ``python benchmarks/bench_tiers.py [--protocol v3] [--scale 0.05] [--max-steps N]
[--entries P,LQG]``.

Per tier and entry, :func:`amr_gym.bench.leaderboard.run_entry` runs the tier's blocks
with ``batched=False`` and then ``batched=True`` (the leaderboard's path); both are timed
and their rows compared (equal for the classical entries; for the networks the same
steps, ends and laps, scores within 1e-5 relative on the fast centroid; on the raster
centroid and images they act through their exact batch twins,
:func:`~amr_gym.baselines.exact_batch.exact_twin`, so their rows are equal there too).
The raster tier (c) and the image entry (PPO-CNN, ``obs_mode="image"``) run batched on
the vector env's per-robot camera path.
Where the vector env cannot serve an entry (``amr_gym.bench.batched.scalar_reason``),
both paths are the scalar loop: the table gives the reason and times it once. Protocol
v3's blocks run on AMRTrack-v1 as its leaderboard's do (unscreened tasks: the timing does
not need the feasibility screen's replacements).
Each entry's batched run builds its vector envs afresh (the leaderboard shares one per
block among the entries, so it is a little faster than this). Before timing, a short
episode of each entry on each path compiles numba's kernels and loads the models.
``--scale`` shrinks the tiers' track counts (at least one track per family) and
``--max-steps`` caps the episodes, for a run of a few minutes on a shared machine.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _sections import markers, write_section  # noqa: E402

from amr_gym.baselines.loader import load_entry  # noqa: E402
from amr_gym.baselines.ppo import torch_threads  # noqa: E402
from amr_gym.bench import batched as bench_batched  # noqa: E402
from amr_gym.bench import protocol_v2 as pv  # noqa: E402
from amr_gym.bench.leaderboard import run_entry  # noqa: E402
from amr_gym.bench.leaderboard_v2 import V2_ENTRIES, obs_mode_of  # noqa: E402
from amr_gym.bench.protocols import protocol_by_name  # noqa: E402

NAME = "bench_tiers"


#: The protocol the tiers come from (``--protocol``).
PROTOCOL = ["v2"]


def tier_blocks(tier: str, scale: float) -> tuple:
    """``tier``'s blocks of the protocol of :data:`PROTOCOL`."""
    if PROTOCOL[0] == "v3":
        return protocol_by_name("v3").tier_blocks(tier, scale=scale)
    return pv.tier_blocks(tier, scale=scale)


def protocols(tier: str, scale: float, max_steps: int | None, image: bool) -> list:
    """The v1 protocols of ``tier``'s blocks (image observations for an image entry)."""
    out = []
    for block in tier_blocks(tier, scale):
        conditions = dict(block.env_kwargs)
        if max_steps is not None:
            conditions["max_episode_steps"] = max_steps
        if image:
            conditions["obs_mode"] = "image"
        out.append(replace(block.protocol(), conditions=conditions))
    return out


def timed(entry, blocks: list, batched: bool) -> tuple[float, list[dict]]:
    """Wall-clock seconds of ``entry`` on every block, and its rows."""
    bench_batched._LAST_ENV.clear()
    start = time.perf_counter()
    rows = [r for p in blocks for r in run_entry(entry, p, batched=batched)]
    return time.perf_counter() - start, rows


def agreement(scalar: list[dict], batched: list[dict]) -> str:
    """``"identical"``, or the largest relative score difference among rows with the same
    steps, ends and laps, or what differs.
    """
    if scalar == batched:
        return "identical"
    worst = 0.0
    for a, b in zip(scalar, batched, strict=True):
        if (a["steps"], a["end"], a["completed"]) != (b["steps"], b["end"], b["completed"]):
            return f"DIFFERENT episode ({a['track']}, seed {a['seed']})"
        for key, value in a.items():
            if isinstance(value, float) and math.isfinite(value) and value != b[key]:
                worst = max(worst, abs(value - b[key]) / max(abs(value), 1e-12))
    return f"same episodes, scores within {worst:.1e}"


def tier_line(tier: str, spec: str, entry, args, totals: dict[str, float]) -> str:
    """One table row: ``entry`` on ``tier``, its batchable blocks timed both ways and the
    others once; adds the seconds to ``totals``.
    """
    blocks = protocols(tier, args.scale, args.max_steps, obs_mode_of(entry) == "image")
    reasons = [bench_batched.scalar_reason(entry.controller, p.env_kwargs) for p in blocks]
    fast = [p for p, r in zip(blocks, reasons, strict=True) if r is None]
    slow = [p for p, r in zip(blocks, reasons, strict=True) if r is not None]
    cells = ["", "-", "-", "-", "-"]
    if fast:
        t_scalar, rows_scalar = timed(entry, fast, False)
        t_batched, rows_batched = timed(entry, fast, True)
        totals["scalar"] += t_scalar
        totals["batched"] += t_batched
        cells = [
            str(sum(len(p.episodes) for p in fast)),
            f"{t_scalar:.2f}",
            f"{t_batched:.2f}",
            f"{t_scalar / t_batched:.1f}",
            agreement(rows_scalar, rows_batched),
        ]
    last = "-"
    if slow:
        t, _ = timed(entry, slow, False)
        totals["scalar"] += t
        totals["batched"] += t
        why = "; ".join(sorted({r for r in reasons if r is not None}))
        last = f"{sum(len(p.episodes) for p in slow)} episodes, {t:.2f} s ({why})"
    return f"| {tier} | {spec} | {' | '.join(cells)} | {last} |"


def main(argv: list[str] | None = None) -> int:
    """Time both paths per tier and entry, print and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    parser.add_argument("--protocol", choices=("v2", "v3"), default="v2")
    parser.add_argument("--scale", type=float, default=0.05, help="tier scale (default 0.05)")
    parser.add_argument("--max-steps", type=int, default=None, help="cap on episode steps")
    parser.add_argument("--tiers", default="a,b,c,d,e")
    parser.add_argument("--entries", default=",".join(V2_ENTRIES))
    parser.add_argument(
        "--skip",
        default="",
        help="ENTRY or ENTRY:TIER pairs not timed (comma-separated), e.g. PPO-CNN,RPPO:d",
    )
    args = parser.parse_args(argv)
    skip = {s for s in args.skip.split(",") if s}
    PROTOCOL[0] = args.protocol
    if args.protocol == "v3":
        tiers = protocol_by_name("v3").check_tiers(args.tiers)
    else:
        tiers = pv.check_tiers(args.tiers)
    specs = args.entries.split(",")
    entries = {spec: load_entry(spec) for spec in specs}
    lines = []
    totals = {"scalar": 0.0, "batched": 0.0}
    with torch_threads(1):
        for entry in entries.values():  # warm-up: numba, the models, both paths
            image = obs_mode_of(entry) == "image"
            warm = protocols("a", 0.01, 5, image)[:1]
            timed(entry, warm, False), timed(entry, warm, True)
        for tier in tiers:
            for spec, entry in entries.items():
                if spec in skip or f"{spec}:{tier}" in skip:
                    lines.append(f"| {tier} | {spec} | | | | | | not timed (--skip) |")
                    continue
                line = tier_line(tier, spec, entry, args, totals)
                lines.append(line)
                print(line, flush=True)
    name = NAME if args.protocol == "v2" else f"{NAME}_v3"
    begin, end = markers(name)
    steps = f", episodes capped at {args.max_steps} steps" if args.max_steps else ""
    text = "\n".join(
        [
            begin,
            f"## Protocol {args.protocol} tier by tier, scalar and batched "
            f"(`benchmarks/bench_tiers.py{'' if args.protocol == 'v2' else ' --protocol v3'}`)",
            "",
            f"Same run; tiers at scale {args.scale} (at least one track per family){steps}; "
            f"load average at the end {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores. "
            "Wall seconds of `run_entry` over the tier's blocks the vector env serves, in the "
            "scalar loop and batched (vector envs built afresh for each entry); the blocks it "
            "cannot serve run the scalar loop on both paths (last column: episodes, seconds "
            "timed once, and why).",
            "",
            "| tier | entry | episodes batched | scalar s | batched s | speed-up | rows "
            "| scalar on both paths |",
            "|---|---|---|---|---|---|---|---|",
            *lines,
            "",
            f"All tiers and entries timed: scalar {totals['scalar']:.1f} s, as the leaderboard "
            f"runs them {totals['batched']:.1f} s ({totals['scalar'] / totals['batched']:.1f} x).",
            end,
        ]
    )
    print(text)
    print(f"wrote {write_section(args.out, name, text)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
