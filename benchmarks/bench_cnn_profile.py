"""Where PPO-CNN's time goes on protocol v3 tier (c): the image render, the raster
centroid, the rest of the vector env's step, the frame stack and the network, per
robot-step, in one run, for the three ways the entry can act on the vector env; writes
its section of ``results/benchmarks.md``.

Run: ``python benchmarks/bench_cnn_profile.py [--episodes 8] [--steps 150]``.

PPO-CNN runs as the leaderboard runs it there: the native vector env of AMRTrack-v1 on
the first ``--episodes`` tasks of tier (c)'s first block (a world per task, the raster
centroid, ``obs_mode="image"``), torch on one thread, three times on the same episodes:
every layer in its exact batch form (:class:`~amr_gym.baselines.exact_batch.ExactBatchCNN`,
what the leaderboard runs), and per episode
(:class:`~amr_gym.baselines.batched.PerEpisode`) through the exact per-row forward
(:mod:`amr_gym.baselines.forward`) and through SB3's own ``predict`` (the forward
switched off). All three give the same actions, bit for bit (the run checks the
trajectories). Timers wrap the vector env's per-robot camera calls
(``FrameCameras.draw``: the 80 x 60 images; ``FrameCameras.measure``: the compiled raster
centroid), ``env.step`` as a whole, the controllers' ``act`` and the network (``predict``
per episode; the batch twin's ``act`` less its frame stacks).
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
from amr_gym.baselines.exact_batch import ExactBatchCNN  # noqa: E402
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


#: The ways PPO-CNN acts, as the table's columns name them.
MODES = {
    "batch": "exact batch forms",
    "exact": "per episode, exact forward",
    "predict": "per episode, SB3 predict",
}


def profile(episodes: int, steps: int, mode: str) -> dict:
    """Seconds by component over ``episodes`` x at most ``steps`` steps (``mode``: a key
    of :data:`MODES`), the robot-steps and the actions taken.
    """
    block = protocol_by_name("v3").tier_blocks("c", scale=1.0)[0]
    pairs = list(block.episodes[:episodes])
    kwargs = {**block.env_kwargs, "obs_mode": "image"}
    env = _vector_env([t for t, _ in pairs], kwargs, steps, block.env_id)
    venv = env.unwrapped
    scalar = shipped_cnn()
    if mode == "predict":
        scalar.model._forward = None  # SB3's own predict
    cams = venv._frame_cameras
    draw, measure = Timer(cams, "draw"), Timer(cams, "measure")
    if mode == "batch":
        batch = ExactBatchCNN(scalar)
        network = Timer(batch, "observe")  # subtracted from act below
    else:
        network = Timer(scalar.model, "predict")
        batch = PerEpisode(scalar)
    batch.reset(len(pairs))
    obs, _ = env.reset(seed=[s for _, s in pairs])
    running = np.ones(len(pairs), dtype=np.bool_)
    step_s = act_s = 0.0
    robot_steps = 0
    actions = []
    with torch_threads(1):
        while running.any():
            began = time.perf_counter()
            action = batch.act(obs)
            act_s += time.perf_counter() - began
            actions.append(action.copy())
            began = time.perf_counter()
            obs, _, terminated, truncated, _ = env.step(action)
            step_s += time.perf_counter() - began
            robot_steps += int(running.sum())
            done = running & (terminated | truncated)
            if done.any():
                venv.hold(done)
            running &= ~done
    env.close()
    net = act_s - network.seconds if mode == "batch" else network.seconds
    return {
        "render": draw.seconds,
        "raster": measure.seconds,
        "env": step_s - draw.seconds - measure.seconds,
        "network": net,
        "features": act_s - net,
        "robot_steps": robot_steps,
        "actions": np.concatenate(actions),
    }


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    profile(1, 5, "exact")  # compile numba's kernels, load the model
    runs = {mode: profile(args.episodes, args.steps, mode) for mode in MODES}
    n = runs["batch"]["robot_steps"]
    for mode, run in runs.items():
        assert np.array_equal(run["actions"], runs["batch"]["actions"]), mode
    parts = ("render", "raster", "env", "features", "network")
    labels = {
        "render": "image render (`FrameCameras.draw`, one `TrackCamera.image` per robot)",
        "raster": "raster centroid (`FrameCameras.measure`, compiled)",
        "env": "rest of the vector env's step (kinematics, conditions, bookkeeping)",
        "features": "frame stacks and action bookkeeping (`act` minus the network)",
        "network": "network",
    }
    totals = {mode: sum(run[p] for p in parts) for mode, run in runs.items()}
    load = os.getloadavg()[0]
    begin, end = markers(NAME)
    lines = [
        begin,
        "## PPO-CNN's step on protocol v3 tier (c) (`benchmarks/bench_cnn_profile.py`)",
        "",
        f"Same run; the first {args.episodes} tasks of tier (c)'s first block on the "
        f"native vector env (AMRTrack-v1, a world per task, raster centroid, "
        f"`obs_mode='image'`), at most {args.steps} steps, {n} robot-steps, torch on one "
        f"thread; load average at the end {load:.1f} on {os.cpu_count()} cores. "
        "Milliseconds per robot-step (and share of the step) for the three ways PPO-CNN "
        "can act there, the same actions bit for bit (checked): each layer in its exact "
        "batch form (`ExactBatchCNN`, what the leaderboard runs), and per episode "
        "(`PerEpisode`) through the exact per-row forward or SB3's `predict`.",
        "",
        "| part | " + " | ".join(MODES.values()) + " |",
        "|---|" + "---|" * len(MODES),
    ]
    for p in parts:
        cells = [
            f"{1e3 * runs[m][p] / n:.2f} ({100 * runs[m][p] / totals[m]:.0f} %)" for m in MODES
        ]
        lines.append(f"| {labels[p]} | " + " | ".join(cells) + " |")
    lines.append("| total | " + " | ".join(f"{1e3 * totals[m] / n:.2f}" for m in MODES) + " |")
    lines += [
        "",
        "The network on the batch: "
        f"{runs['exact']['network'] / runs['batch']['network']:.2f} x faster than per "
        f"episode through the forward, {runs['predict']['network'] / runs['batch']['network']:.2f}"
        f" x faster than `predict`; the whole step {totals['exact'] / totals['batch']:.2f} x "
        f"and {totals['predict'] / totals['batch']:.2f} x.",
        end,
    ]
    text = "\n".join(lines)
    print(text)
    write_section(args.out, NAME, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
