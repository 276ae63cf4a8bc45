"""The vector env's image paths (raster centroid, image observations) against the scalar
env, steps per second at N robots, in one run; writes its section of
``results/benchmarks.md``.

Run: ``python benchmarks/bench_vector_images.py [--n 64] [--steps 60]``.

Rows (AMRTrack-v0 and v1, ``conditions="randomized"``, the lead compensator acting on
the reported centroid, the same N tracks): the scalar env stepped N times a step (what
the scalar loop does) and the vector env stepped once with N robots, for

- *raster*: ``centroid_method="raster"`` (protocol v3 tier (c)'s settings);
- *image*: ``obs_mode="image"`` with the fast centroid (PPO-CNN's observation);
- *image + raster*: both.

The vector env's image paths are its per-robot fallback (one ``TrackCamera.measure`` /
``TrackCamera.image`` per robot, everything else compiled): the ratio is what batching
the rest saves. The best of ``REPEATS`` interleaved timings is reported.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import amr_gym  # noqa: F401  (registers the envs)
from amr_gym.baselines.classical import LeadCompensator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sections import markers, write_section  # noqa: E402

NAME = "bench_vector_images"
TRACKS = ["competition", "oval"]
REPEATS = 2
MODES = {
    "raster": {"centroid_method": "raster"},
    "image": {"obs_mode": "image"},
    "image + raster": {"obs_mode": "image", "centroid_method": "raster"},
}


def _actions(leads, centroids) -> np.ndarray:
    return np.stack([lead.act(np.array([c])) for lead, c in zip(leads, centroids, strict=True)])


def scalar_rate(env_id: str, kwargs: dict, n: int, steps: int) -> float:
    """Robot-steps per second of N scalar envs stepped one after the other."""
    envs = [gym.make(env_id, track=TRACKS[i % len(TRACKS)], **kwargs) for i in range(n)]
    leads = [LeadCompensator() for _ in range(n)]
    centroids = [env.reset(seed=i)[1]["centroid_px"] for i, env in enumerate(envs)]
    start = time.perf_counter()
    for _ in range(steps):
        actions = _actions(leads, centroids)
        for i, env in enumerate(envs):
            _, _, term, trunc, info = env.step(actions[i].astype(np.float32))
            centroids[i] = info["centroid_px"]
            if term or trunc:
                centroids[i] = env.reset()[1]["centroid_px"]
    return n * steps / (time.perf_counter() - start)


def vector_rate(env_id: str, kwargs: dict, n: int, steps: int) -> float:
    """Robot-steps per second of the vector env of N robots."""
    env = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", track=TRACKS, **kwargs
    )
    leads = [LeadCompensator() for _ in range(n)]
    _, info = env.reset(seed=list(range(n)))
    centroids = info["centroid_px"]
    start = time.perf_counter()
    for _ in range(steps):
        _, _, _, _, info = env.step(_actions(leads, centroids).astype(np.float32))
        centroids = info["centroid_px"]
    return n * steps / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    """Measure every row, print and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=64, help="robots")
    parser.add_argument("--steps", type=int, default=60, help="timed steps")
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    lines = []
    for env_id in ("AMRTrack-v0", "AMRTrack-v1"):
        for mode, extra in MODES.items():
            kwargs = {"conditions": "randomized", **extra}
            vector_rate(env_id, kwargs, 2, 2), scalar_rate(env_id, kwargs, 2, 2)  # warm up
            best_s = best_v = 0.0
            for _ in range(REPEATS):
                best_s = max(best_s, scalar_rate(env_id, kwargs, args.n, args.steps))
                best_v = max(best_v, vector_rate(env_id, kwargs, args.n, args.steps))
            line = f"| {env_id} | {mode} | {best_s:,.0f} | {best_v:,.0f} | {best_v / best_s:.2f} |"
            print(line, flush=True)
            lines.append(line)
    begin, end = markers(NAME)
    text = "\n".join(
        [
            begin,
            "## The vector env's image paths against the scalar env "
            "(`benchmarks/bench_vector_images.py`)",
            "",
            f'Same run; N = {args.n} robots, {args.steps} steps, `conditions="randomized"`, '
            f"the lead on the reported centroid; load average at the end "
            f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores. Robot-steps per second: "
            "N scalar envs stepped in turn (the scalar loop) and one vector env of N robots "
            "(`amr_gym/envs/_vector_camera.py`): its raster centroid is the compiled batch "
            "(`amr_gym/world/raster_batch.py`), its images are drawn per robot by the "
            "scalar env's own renderer (each image's polygon geometry and a disturbed "
            "floor's light and noise compiled, `amr_gym/world/_image_kernels.py`, then "
            "OpenCV's anti-aliased fill per polygon and the floor's flaws and shadows drawn "
            "with OpenCV), so an image step costs the renderer on both sides and the ratio "
            "is the scalar env's own per-step overhead: a renderer that draws many robots' "
            "images in one call is what would raise it.",
            "",
            "| env | mode | scalar steps/s | vector steps/s | ratio |",
            "|---|---|---|---|---|",
            *lines,
            end,
        ]
    )
    print(f"wrote {write_section(args.out, NAME, text)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
