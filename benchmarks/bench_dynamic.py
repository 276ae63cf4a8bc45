"""Step rate of ``plant="dynamic"`` against Gymnasium's CartPole-v1 and the kinematic
plant, measured in the same run, and a cProfile of where a dynamic step's time goes
(which share is pymunk's); writes its own section of ``results/benchmarks.md`` (between
the markers below), keeping the rest of the file.

Run: ``python benchmarks/bench_dynamic.py [--steps N] [--repeats R] [--out PATH]``.

Same method as ``bench_step.py``: every env made with ``gym.make``, AMRTrack driven by the
lead compensator, CartPole by a constant action, best of ``--repeats`` timed runs after a
warm-up step; the envs take turns within each repeat.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
from pathlib import Path

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _sections import markers, write_section  # noqa: E402
from bench_step import lead_policy, steps_per_second  # noqa: E402

import amr_gym  # noqa: E402,F401  (registers AMRTrack-v0)

#: The issue's target, as a ratio to CartPole-v1.
TARGET = 0.1
BEGIN, END = markers("bench_dynamic")


def rates(steps: int, repeats: int) -> dict[str, float]:
    """Steps per second of CartPole-v1, the kinematic and the dynamic plant: each repeat
    times every env once, in turn, so a change of load hits them alike; best per env.
    """
    envs = {"CartPole-v1": (gym.make("CartPole-v1"), lambda obs, info: 0)}
    for plant in ("kinematic", "dynamic"):
        envs[plant] = (gym.make("AMRTrack-v0", plant=plant), lead_policy())
    for env, policy in envs.values():  # warm-up: compile or load the kernels
        obs, info = env.reset(seed=0)
        env.step(policy(obs, info))
    best = dict.fromkeys(envs, 0.0)
    for _ in range(repeats):
        for name, (env, policy) in envs.items():
            best[name] = max(best[name], steps_per_second(env, policy, steps, 1))
    return best


def _group(filename: str, name: str) -> str:
    if "pymunk" in filename or "pymunk" in name:
        return "pymunk (its Python wrappers and the Chipmunk solver)"
    if filename.endswith(os.path.join("plants", "dynamic.py")):
        return "amr_gym/plants/dynamic.py (sub-step loop, motors)"
    if os.sep + "amr_gym" + os.sep in filename and (
        os.sep + "world" + os.sep in filename or "kinematic" in filename
    ):
        return "camera, track projection, frames (amr_gym/world, kinematic.py)"
    if os.sep + "amr_gym" + os.sep in filename:
        return "env, reward, lap counter, controller (rest of amr_gym)"
    if "gymnasium" in filename:
        return "gymnasium wrappers"
    return "other (math, numpy, builtins)"


def profile(steps: int) -> list[tuple[str, float]]:
    """Share of a dynamic step's time (cProfile's own time) by part."""
    env = gym.make("AMRTrack-v0", plant="dynamic")
    policy = lead_policy()

    def run() -> None:
        obs, info = env.reset(seed=0)
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            if terminated or truncated:
                obs, info = env.reset()

    prof = cProfile.Profile()
    prof.runcall(run)
    totals: dict[str, float] = {}
    for (filename, _, name), row in pstats.Stats(prof).stats.items():
        key = _group(filename, name)
        totals[key] = totals.get(key, 0.0) + row[2]
    whole = sum(totals.values())
    return sorted(((k, v / whole) for k, v in totals.items()), key=lambda kv: -kv[1])


def solver_microseconds(periods: int = 2000) -> float:
    """Time of pymunk's Chipmunk solve alone per control period (``substeps`` calls of
    ``Space.step`` on the plant's space, nothing else), microseconds, no profiler.
    """
    from amr_gym.plants.dynamic import RigidBodyDrive
    from amr_gym.world.geometry import Pose

    drive = RigidBodyDrive()
    drive.reset(Pose(0.0, 0.0, 0.0))
    space, dt, n = drive.space, drive.dt, drive.substeps
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(periods):
            for _ in range(n):
                space.step(dt)
        best = min(best, (time.perf_counter() - t0) / periods * 1e6)
    return best


def section(r: dict[str, float], shares: list[tuple[str, float]], steps: int, repeats: int):
    """The Markdown section."""
    cart = r["CartPole-v1"]
    ratio = r["dynamic"] / cart
    solver, whole = solver_microseconds(), 1e6 / r["dynamic"]
    met = "met" if ratio >= TARGET else "NOT met"
    lines = [
        BEGIN,
        "## The dynamic plant (`benchmarks/bench_dynamic.py`)",
        "",
        f"Same run, best of {repeats} x {steps} steps; load average at the end "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores.",
        "",
        "| env | steps/s | x CartPole-v1 | target |",
        "|---|---|---|---|",
        f"| CartPole-v1 | {cart:.0f} | 1.000 |  |",
        f"| kinematic fast | {r['kinematic']:.0f} | {r['kinematic'] / cart:.3f} |  |",
        f"| dynamic | {r['dynamic']:.0f} | {ratio:.3f} | >= {TARGET} x CartPole: {met} |",
        "",
        "Where a dynamic step's time goes (cProfile, own time per part; profiling slows "
        "Python code more than C, so pymunk's solver share is if anything understated):",
        "",
        "| part | share |",
        "|---|---|",
        *[f"| {k} | {v:.1%} |" for k, v in shares],
        "",
        f"Without the profiler: pymunk's solve alone (the plant's space, its sub-steps, "
        f"`Space.step` only) takes {solver:.0f} us of a {whole:.0f} us dynamic env step "
        f"({solver / whole:.0%}); the rest of pymunk's share is its Python accessors, "
        "which the sub-step loop calls on Chipmunk directly (`_substeps_cffi`).",
        END,
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and the profile, print and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    text = section(rates(args.steps, args.repeats), profile(args.steps), args.steps, args.repeats)
    print(text)
    print(f"wrote {write_section(args.out, 'bench_dynamic', text)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
