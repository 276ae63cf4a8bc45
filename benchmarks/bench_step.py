"""Steps per second of AMRTrack-v0's plants against Gymnasium's CartPole-v1, measured in
the same run on one core; writes ``results/benchmarks.md``.

Run: ``python benchmarks/bench_step.py [--steps N] [--out results/benchmarks.md]``.

Every env is made with ``gym.make`` (so each has the same wrappers: order enforcing,
passive checker, time limit). CartPole is stepped with a constant action; AMRTrack with the
paper's lead compensator acting on the observation (the line stays in view, as in
training; the controller's own cost, about 1 us, is included). An episode end resets.
Each figure is the best of ``--repeats`` timed runs (the least disturbed by the OS), after
a warm-up step (the first call of a compiled kernel compiles it, or loads it from numba's
cache: not part of a step's cost).
The track-size rows drive the same oval resampled with 100 and 100,000 centre-line
points: the step time must not grow with the number of points.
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
from amr_gym.world.geometry import Polyline
from amr_gym.world.painted import sample_line
from amr_gym.world.track import Track
from amr_gym.world.tracks import oval_track

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sections import markers, write_section  # noqa: E402

#: Targets of the issue, as ratios to CartPole-v1 (or absolute steps/s for the raster).
TARGETS = {"identified": 0.5, "kinematic fast": 0.2}
RASTER_TARGET = 3000.0


def steps_per_second(env: gym.Env, policy, steps: int, repeats: int) -> float:
    """Best-of-``repeats`` steps per second of ``env`` driven by ``policy(obs, info)``."""
    best = 0.0
    for r in range(repeats):
        obs, info = env.reset(seed=r)
        t0 = time.perf_counter()
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            if terminated or truncated:
                obs, info = env.reset()
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def lead_policy():
    """The paper's lead compensator on ``info["centroid_px"]`` (works for image obs)."""
    from amr_gym.baselines.classical import LeadCompensator

    lead = LeadCompensator()

    def act(obs, info):
        return lead.act(np.array([info["centroid_px"]]))

    return act


def resampled_oval(points: int) -> Track:
    """The built-in oval with its centre line resampled to ``points`` vertices."""
    base = oval_track()
    s = np.linspace(0.0, base.centre.length, points, endpoint=False)
    xy, heading = sample_line(base.centre, s)
    kappa = np.interp(s, base.centre.s, base.centre.curvature)
    centre = Polyline(xy, closed=True, heading=heading, curvature=kappa)
    return Track(f"oval-{points}", centre, start_s=base.start_s)


def breakdown(kinematic_rate: float, calls: int = 3000) -> dict[str, float]:
    """Per-call cost of the parts of a kinematic step, microseconds, at a pose on the
    ``competition`` track reached by the lead compensator.
    """
    env = gym.make("AMRTrack-v0")
    policy = lead_policy()
    obs, info = env.reset(seed=0)
    for _ in range(300):
        obs, _, _, _, info = env.step(policy(obs, info))
    sim = env.unwrapped.sim
    pose, local = sim.pose, sim.local
    track, cam = env.unwrapped.track, sim.camera

    def per_call(fn) -> float:
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        return (time.perf_counter() - t0) / calls * 1e6

    fast_step = {
        "Track.local_coordinates (geometry.py, compiled search)": per_call(
            lambda: track.local_coordinates(pose, near_s=local.s)
        ),
        "camera fast path (compiled)": per_call(lambda: cam.measure(pose, local.s, local.lateral)),
        f"{sim.drive.substeps} physics sub-steps (compiled)": per_call(lambda: sim.drive.step(0.0)),
    }
    parts = {
        **fast_step,
        "camera raster path": per_call(lambda: cam.measure(pose, local.s, local.lateral, "raster")),
        "camera image (80 x 60)": per_call(lambda: cam.image(pose, (80, 60))),
    }
    whole = 1e6 / kinematic_rate
    parts["the rest: action check, reward, lap counter, info, wrappers, controller"] = whole - sum(
        fast_step.values()
    )
    parts["whole env.step, fast path (from the table)"] = whole
    return parts


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    cases = [
        ("CartPole-v1", gym.make("CartPole-v1"), lambda obs, info: 0),
        ("identified", gym.make("AMRTrack-v0", plant="identified"), lead_policy()),
        ("kinematic fast", gym.make("AMRTrack-v0"), lead_policy()),
        ("kinematic raster", gym.make("AMRTrack-v0", centroid_method="raster"), lead_policy()),
        ("kinematic image obs", gym.make("AMRTrack-v0", obs_mode="image"), lead_policy()),
    ]
    for n in (100, 100_000):
        cases.append(
            (
                f"kinematic fast, oval of {n} points",
                gym.make("AMRTrack-v0", track=resampled_oval(n)),
                lead_policy(),
            )
        )
        cases.append(
            (
                f"identified, oval of {n} points",
                gym.make("AMRTrack-v0", plant="identified", track=resampled_oval(n)),
                lead_policy(),
            )
        )
    results = {}
    for name, env, policy in cases:
        obs, info = env.reset(seed=0)
        env.step(policy(obs, info))  # warm-up
        results[name] = steps_per_second(env, policy, args.steps, args.repeats)
        print(f"{name:40s} {results[name]:10.0f} steps/s", flush=True)
    cart = results["CartPole-v1"]
    begin, end = markers("bench_step")
    lines = [
        begin,
        "# Step rate of AMRTrack-v0",
        "",
        "Regenerate with `python benchmarks/bench_step.py` (one core, lead compensator, best "
        f"of {args.repeats} x {args.steps} steps, `gym.make` wrappers on every env). "
        f"Machine: {platform.processor() or platform.machine()}, Python "
        f"{platform.python_version()}; load average at the end "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (other jobs slow every row "
        "alike, so the ratios are the figures to compare).",
        "",
        "| env | steps/s | x CartPole-v1 | target |",
        "|---|---|---|---|",
    ]
    for name, rate in results.items():
        target = ""
        if name in TARGETS:
            ok = rate / cart >= TARGETS[name]
            target = f">= {TARGETS[name]} x CartPole: {'met' if ok else 'NOT met'}"
        elif name == "kinematic raster":
            ok = rate >= RASTER_TARGET
            target = f">= {RASTER_TARGET:.0f} steps/s: {'met' if ok else 'NOT met'}"
        lines.append(f"| {name} | {rate:.0f} | {rate / cart:.3f} | {target} |")
    lines += [
        "",
        "Where a kinematic step goes (microseconds per call, same run):",
        "",
        "| part | us |",
        "|---|---|",
    ]
    for part, us in breakdown(results["kinematic fast"]).items():
        lines.append(f"| {part} | {us:.1f} |")
    small = results["kinematic fast, oval of 100 points"]
    big = results["kinematic fast, oval of 100000 points"]
    lines += [
        "",
        f"Track size: the kinematic step on an oval of 100,000 points runs at "
        f"{big / small:.2f} x the rate on 100 points (the camera takes a fixed window of "
        "its own resampled line and a grid of markings; the projection onto the track is a "
        "local search).",
        end,
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    print(f"wrote {write_section(args.out, 'bench_step', chr(10).join(lines))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
