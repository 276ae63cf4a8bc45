"""Where PPO-CNN's time goes on protocol v3 tier (c): the image render, the raster
centroid, the rest of the vector env's step, the frame stack and the network, per
robot-step, in one run; writes its section of ``results/benchmarks.md``.

Run: ``python benchmarks/bench_cnn_profile.py [--episodes 8] [--steps 150]``.

PPO-CNN runs as the leaderboard runs it there: the native vector env of AMRTrack-v1 on
the first ``--episodes`` tasks of tier (c)'s first block (a world per task, the raster
centroid, ``obs_mode="image"``), the entry per episode
(:class:`~amr_gym.baselines.batched.PerEpisode`), torch on one thread. Timers wrap the
vector env's per-robot camera calls (``FrameCameras.draw``: the 80 x 60 images;
``FrameCameras.measure``: the compiled raster centroid), ``env.step`` as a whole, the
controllers' ``act`` and the model's ``predict``. The network is timed twice, through
the exact per-row forward (:mod:`amr_gym.baselines.forward`, what the leaderboard runs)
and through SB3's own ``predict`` (the forward switched off), on the same episodes.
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

from amr_gym.baselines.batched import PerEpisode  # noqa: E402
from amr_gym.baselines.learned import shipped_cnn  # noqa: E402
from amr_gym.baselines.ppo import torch_threads  # noqa: E402
from amr_gym.bench.batched import _vector_env  # noqa: E402
from amr_gym.bench.protocols import protocol_by_name  # noqa: E402

NAME = "bench_cnn_profile"


class Timer:
    """Wraps ``obj.name`` (an instance attribute shadows the method) and sums its time."""

    def __init__(self, obj, name: str) -> None:
        self.seconds, self.calls = 0.0, 0
        inner = getattr(obj, name)

        def timed(*args, **kwargs):
            began = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - began
                self.calls += 1

        setattr(obj, name, timed)


def profile(episodes: int, steps: int, exact: bool) -> dict[str, float]:
    """Seconds by component over ``episodes`` x at most ``steps`` steps, and robot-steps."""
    block = protocol_by_name("v3").tier_blocks("c", scale=1.0)[0]
    pairs = list(block.episodes[:episodes])
    kwargs = {**block.env_kwargs, "obs_mode": "image"}
    env = _vector_env([t for t, _ in pairs], kwargs, steps, block.env_id)
    venv = env.unwrapped
    scalar = shipped_cnn()
    if not exact:
        scalar.model._forward = None  # SB3's own predict
    cams = venv._frame_cameras
    draw, measure = Timer(cams, "draw"), Timer(cams, "measure")
    predict = Timer(scalar.model, "predict")
    batch = PerEpisode(scalar)
    batch.reset(len(pairs))
    obs, _ = env.reset(seed=[s for _, s in pairs])
    running = np.ones(len(pairs), dtype=np.bool_)
    step_s = act_s = 0.0
    robot_steps = 0
    with torch_threads(1):
        while running.any():
            began = time.perf_counter()
            action = batch.act(obs)
            act_s += time.perf_counter() - began
            began = time.perf_counter()
            obs, _, terminated, truncated, _ = env.step(action)
            step_s += time.perf_counter() - began
            robot_steps += int(running.sum())
            done = running & (terminated | truncated)
            if done.any():
                venv.hold(done)
            running &= ~done
    env.close()
    return {
        "render": draw.seconds,
        "raster": measure.seconds,
        "env": step_s - draw.seconds - measure.seconds,
        "network": predict.seconds,
        "features": act_s - predict.seconds,
        "robot_steps": robot_steps,
    }


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    profile(1, 5, True)  # compile numba's kernels, load the model
    fast = profile(args.episodes, args.steps, True)
    slow = profile(args.episodes, args.steps, False)
    n = fast["robot_steps"]
    assert n == slow["robot_steps"], "the two runs drove different episodes"
    parts = ("render", "raster", "env", "features", "network")
    labels = {
        "render": "image render (`FrameCameras.draw`, one `TrackCamera.image` per robot)",
        "raster": "raster centroid (`FrameCameras.measure`, compiled)",
        "env": "rest of the vector env's step (kinematics, conditions, bookkeeping)",
        "features": "frame stack and action bookkeeping (`CNNPolicy.act` minus predict)",
        "network": "network (`predict`)",
    }
    total_f = sum(fast[p] for p in parts)
    total_s = sum(slow[p] for p in parts)
    load = os.getloadavg()[0]
    begin, end = markers(NAME)
    lines = [
        begin,
        "## PPO-CNN's step on protocol v3 tier (c) (`benchmarks/bench_cnn_profile.py`)",
        "",
        f"Same run; the first {args.episodes} tasks of tier (c)'s first block on the "
        f"native vector env (AMRTrack-v1, a world per task, raster centroid, "
        f"`obs_mode='image'`), at most {args.steps} steps, {n} robot-steps; PPO-CNN per "
        "episode (`PerEpisode`), torch on one thread; load average at the end "
        f"{load:.1f} on {os.cpu_count()} cores. Milliseconds per robot-step, with the "
        "exact per-row forward (what the leaderboard runs) and with SB3's `predict` "
        "(the same actions, bit for bit).",
        "",
        "| part | exact forward, ms | share | SB3 predict, ms | share |",
        "|---|---|---|---|---|",
    ]
    for p in parts:
        lines.append(
            f"| {labels[p]} | {1e3 * fast[p] / n:.2f} | {100 * fast[p] / total_f:.0f} % | "
            f"{1e3 * slow[p] / n:.2f} | {100 * slow[p] / total_s:.0f} % |"
        )
    lines.append(
        f"| total | {1e3 * total_f / n:.2f} | | {1e3 * total_s / n:.2f} | |",
    )
    lines += [
        "",
        f"The network through the forward: {slow['network'] / fast['network']:.2f} x "
        f"faster than `predict`; the whole step {total_s / total_f:.2f} x.",
        end,
    ]
    text = "\n".join(lines)
    print(text)
    write_section(args.out, NAME, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
