"""Robot-frames per second of the raster centroid: the scalar loop of
``TrackCamera.measure(..., method="raster")`` against one call of
:class:`~amr_gym.world.raster_batch.CompiledRasterCameras` per step, at N = 1, 64 and 120
robots, on the nominal floor and on randomised worlds, measured in the same run (the
batch on one thread and on numba's threads); writes its own section of
``results/benchmarks.md`` (the rest of the file is kept).

Run: ``python benchmarks/bench_raster.py [--frames N] [--repeats R] [--out FILE]``.

The workload is v3's tier (c): robot ``i`` follows a track of the protocol's families
(``generated-<i>``) with a camera drawn by ``conditions="randomized"`` (a robot of the
ensemble) and, on the randomised rows, that world's ``"paper"`` floor (shadows, flaws,
gaps, graded light, pixel noise). Poses are along the line with the offsets a tracking
controller leaves (lateral ~ N(0, 3 cm), heading ~ N(0, 0.1 rad)), a frame index per step.
Both paths measure the same poses; the batch's results are checked equal to the scalar's
(bit for bit). Each figure is the best of ``--repeats`` timed runs after a warm-up (numba's
compilation excluded). Target (issue 21): >= 10x per robot-frame on the randomised floors.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

from amr_gym.plants.conditions import resolve_conditions
from amr_gym.world.camera import TrackCamera
from amr_gym.world.disturbances import DISTURBANCE_PRESETS
from amr_gym.world.geometry import Pose
from amr_gym.world.raster_batch import CompiledRasterCameras
from amr_gym.world.tracks import make_track

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sections import markers, write_section  # noqa: E402

TARGET = 10.0
HEADING = "## Raster centroid, batched (compiled) vs scalar"
SIZES = (1, 64, 120)


def cameras(n: int, floors: bool) -> list[TrackCamera]:
    """``n`` cameras of tier (c)'s kind (see the module docstring)."""
    rng = np.random.default_rng(2026)
    out = []
    for i in range(n):
        track = make_track(f"generated-{i}")
        world = resolve_conditions("randomized").draw(rng, None, None, track)
        cam = TrackCamera(track, world.camera)
        if floors:
            cam.set_floor(DISTURBANCE_PRESETS["paper"].from_seed(world.disturbance_seed, track))
        out.append(cam)
    return out


def poses(cams: list[TrackCamera], steps: int) -> np.ndarray:
    """(steps, n, 5) x, y, theta, s, lateral along each robot's line."""
    rng = np.random.default_rng(7)
    out = np.zeros((steps, len(cams), 5))
    for i, cam in enumerate(cams):
        ref = cam.track.reference
        start = rng.uniform(0, ref.length)
        for k in range(steps):
            s = (start + 0.01 * k) % ref.length
            pose = ref.pose_at(s, rng.normal(0, 0.03), rng.normal(0, 0.1))
            local = ref.local_coordinates(pose)
            out[k, i] = pose.x, pose.y, pose.theta, local.s, local.lateral
    return out


def scalar_rate(cams, table, repeats: int) -> tuple[float, float, list]:
    """Robot-frames per second of the scalar loop (wall, CPU), and its results."""
    best, best_cpu, results = 0.0, 0.0, []
    frames = table.shape[0] * table.shape[1]
    for _ in range(repeats):
        results = []
        t0, c0 = time.perf_counter(), time.process_time()
        for k, step in enumerate(table):
            for cam, (x, y, theta, s, lateral) in zip(cams, step, strict=True):
                m = cam.measure(Pose(x, y, theta), s, lateral, method="raster", frame=k)
                results.append((m.centroid_px, m.area_px, m.visible))
        best = max(best, frames / (time.perf_counter() - t0))
        best_cpu = max(best_cpu, frames / max(time.process_time() - c0, 1e-9))
    return best, best_cpu, results


def batch_rate(cams, table, repeats: int, parallel: bool) -> tuple[float, float, list]:
    """Robot-frames per second of one CompiledRasterCameras call per step (wall, CPU;
    the CPU time of every thread), and its results.
    """
    n = len(cams)
    batch = CompiledRasterCameras(n, parallel=parallel)
    for i, cam in enumerate(cams):
        batch.set(i, cam)
    active = np.ones(n, bool)
    batch.measure(*table[0].T, np.zeros(n, np.int64), active)  # warm-up (compilation)
    best, best_cpu, results = 0.0, 0.0, []
    for _ in range(repeats):
        results = []
        t0, c0 = time.perf_counter(), time.process_time()
        for k, step in enumerate(table):
            c, a, v = batch.measure(*step.T, np.full(n, k, np.int64), active)
            results += list(zip(c.tolist(), a.tolist(), v.tolist(), strict=True))
        best = max(best, table.shape[0] * n / (time.perf_counter() - t0))
        best_cpu = max(best_cpu, table.shape[0] * n / max(time.process_time() - c0, 1e-9))
    return best, best_cpu, results


def _same(a: list, b: list) -> bool:
    return all(
        (x == y) or (x != x and y != y)
        for p, q in zip(a, b, strict=True)
        for x, y in zip(p, q, strict=True)
    )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table and write its section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2400, help="robot-frames per case")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    parser.add_argument(
        "--no-threads", action="store_true", help="skip the batch on numba's threads"
    )
    args = parser.parse_args(argv)
    threads = numba.get_num_threads()
    rows = []
    for floors in (False, True):
        for n in SIZES:
            cams = cameras(n, floors)
            table = poses(cams, max(args.frames // n, 10))
            scalar, scalar_cpu, expected = scalar_rate(cams, table, args.repeats)
            serial, serial_cpu, got = batch_rate(cams, table, args.repeats, parallel=False)
            same = _same(expected, got)
            parallel = math.nan
            if not args.no_threads:
                parallel, _, got = batch_rate(cams, table, args.repeats, parallel=True)
                same = same and _same(expected, got)
            cpu = serial_cpu / scalar_cpu
            name = "randomized, 'paper' floors" if floors else "nominal floor"
            rows.append((name, n, scalar, serial, parallel, cpu, same))
            print(f"{name:28s} N={n:4d} scalar {scalar:8.0f}/s batched {serial:8.0f}/s "
                  f"(x{serial / scalar:4.1f}; CPU time x{cpu:4.1f}), {threads} threads "
                  f"{parallel:8.0f}/s (x{parallel / scalar:4.1f}) same={same}",
                  flush=True)  # fmt: skip
    on_threads = "not on threads (--no-threads)" if args.no_threads else f"on numba's {threads}"
    lines = [
        HEADING,
        "",
        "Regenerate with `python benchmarks/bench_raster.py` (robot-frames per second, best "
        f"of {args.repeats}; {args.frames} robot-frames per case; the scalar loop on one "
        f"thread, the batch on one thread and {on_threads}; tier (c)'s "
        "robots: `generated-<i>` tracks, cameras drawn by `conditions='randomized'`, on the "
        "randomised rows that world's 'paper' floor). Machine: "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
        f"load average at the end {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores. "
        "'same' checks the batch's (centroid, area, visible) against the scalar's, bit for "
        "bit. 'x scalar, CPU' is the same ratio in CPU seconds of the process (the batch on "
        "one thread against the scalar loop): on a shared machine it is the steadier figure.",
        "",
        "| floor | N | scalar frames/s | batched, 1 thread | x scalar | x scalar, CPU | "
        f"batched, {threads} threads | x scalar | same | target (best of the wall ratios) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, n, scalar, serial, parallel, cpu, same in rows:
        ratio = max(serial, 0.0 if math.isnan(parallel) else parallel) / scalar
        target = ""
        if name.startswith("randomized"):
            target = f">= {TARGET:.0f}x: {'met' if ratio >= TARGET else 'NOT met'}"
        threaded = "- | - | "
        if not math.isnan(parallel):
            threaded = f"{parallel:.0f} | {parallel / scalar:.1f} | "
        lines.append(
            f"| {name} | {n} | {scalar:.0f} | {serial:.0f} | {serial / scalar:.1f} | {cpu:.1f} | "
            + threaded
            + f"{'yes' if same else 'NO'} | {target} |"
        )
    lines.append("")
    begin, end = markers("bench_raster")
    text = "\n".join([begin, *lines]).rstrip() + "\n" + end
    write_section(args.out, "bench_raster", text)
    print(f"wrote its section of {args.out}")
    return 0 if all(r[-1] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
