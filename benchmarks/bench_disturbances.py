"""Steps per second of AMRTrack-v0 with the raster centroid, on the nominal floor and with
each floor-disturbance preset, measured in the same run on one core; writes its own
section of ``results/benchmarks.md`` (the rest of the file is kept).

Run: ``python benchmarks/bench_disturbances.py [--steps N] [--out results/benchmarks.md]``.

Every env is made with ``gym.make`` and driven by the paper's lead compensator on
``info["centroid_px"]``, as in ``bench_step.py``; an episode end resets (and a reset draws
a new floor, so its cost is included). Each figure is the best of ``--repeats`` timed
runs after a warm-up step. The target (issue 11) is absolute: >= 3,000 steps/s with the
raster centroid and disturbances on; the ratio to the nominal raster row of the same run
is the figure to compare on a loaded machine.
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
from amr_gym.world.disturbances import DISTURBANCE_PRESETS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sections import markers, write_section  # noqa: E402
from bench_step import lead_policy, steps_per_second  # noqa: E402

TARGET = 3000.0
HEADING = "## Step rate with floor disturbances"


def camera_breakdown(preset: str, calls: int = 2000) -> dict[str, float]:
    """Microseconds per raster centroid at poses along the ``competition`` line, nominal
    floor and ``preset`` (one drawn floor).
    """
    env = gym.make("AMRTrack-v0", centroid_method="raster", disturbances=preset)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    cam, track = sim.camera, env.unwrapped.track
    poses = [(track.reference.pose_at(s, 0.02, 0.05), s) for s in np.linspace(0, 38.0, 200)]
    floor = cam.floor
    out = {}
    for name, f in (("nominal floor", None), (f"{preset!r} floor", floor)):
        cam.set_floor(f)
        t0 = time.perf_counter()
        for k in range(calls):
            pose, s = poses[k % len(poses)]
            cam.measure(pose, s, 0.02, "raster", frame=k)
        out[f"camera raster centroid, {name}"] = (time.perf_counter() - t0) / calls * 1e6
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table and write its section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    cases = [("raster, nominal floor", None)]
    cases += [(f"raster, disturbances={name!r}", name) for name in DISTURBANCE_PRESETS]
    results, episodes = {}, {}
    for name, preset in cases:
        env = gym.make("AMRTrack-v0", centroid_method="raster", disturbances=preset)
        policy = lead_policy()
        obs, info = env.reset(seed=0)
        env.step(policy(obs, info))  # warm-up
        results[name] = steps_per_second(env, policy, args.steps, args.repeats)
        episodes[name] = _mean_episode_length(preset)
        print(f"{name:40s} {results[name]:10.0f} steps/s", flush=True)
    nominal = results["raster, nominal floor"]
    quiet = _bench_step_raster(args.out)
    lines = [
        HEADING,
        "",
        "Regenerate with `python benchmarks/bench_disturbances.py` (one core, lead "
        f"compensator, best of {args.repeats} x {args.steps} steps, `gym.make` wrappers, "
        f"`centroid_method='raster'`, track `competition`). Machine: "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
        f"load average at the end {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores. "
        "An episode end resets and draws a new floor (included); the mean episode length "
        "(lead, seeds 0-4) says how often. The last column scales the ratio by the "
        "`kinematic raster` rate of `bench_step.py` in the table above "
        f"({quiet or 'absent'} steps/s): an estimate, for when this run was disturbed.",
        "",
        "| env | steps/s | x nominal raster | mean episode, steps | target | x bench_step raster |",
        "|---|---|---|---|---|---|",
    ]
    for name, rate in results.items():
        target = ""
        if "disturbances" in name and name != "raster, disturbances='none'":
            target = f">= {TARGET:.0f} steps/s: {'met' if rate >= TARGET else 'NOT met'}"
        scaled = f"{rate / nominal * quiet:.0f}" if quiet else ""
        lines.append(
            f"| {name} | {rate:.0f} | {rate / nominal:.2f} | {episodes[name]:.0f} | {target} "
            f"| {scaled} |"
        )
    lines += ["", "The camera alone (microseconds per call, same run):", "", "| part | us |"]
    lines.append("|---|---|")
    for part, us in camera_breakdown("paper").items():
        lines.append(f"| {part} | {us:.1f} |")
    lines.append("")
    begin, end = markers("bench_disturbances")
    text = "\n".join([begin, *lines]).rstrip() + "\n" + end
    write_section(args.out, "bench_disturbances", text)
    print(f"wrote its section of {args.out}")
    return 0


def _bench_step_raster(path: Path) -> int | None:
    """The ``kinematic raster`` steps/s of ``bench_step.py``'s table in ``path``, if any."""
    if not path.exists():
        return None
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) > 1 and cells[0] == "kinematic raster" and cells[1].isdigit():
            return int(cells[1])
    return None


def _mean_episode_length(preset, seeds: int = 5, limit: int = 2000) -> float:
    env = gym.make("AMRTrack-v0", centroid_method="raster", disturbances=preset)
    policy = lead_policy()
    total = 0
    for seed in range(seeds):
        obs, info = env.reset(seed=seed)
        for _ in range(limit):
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            total += 1
            if terminated or truncated:
                break
    return total / seeds


if __name__ == "__main__":
    raise SystemExit(main())
