"""The figure ``results/disturbances.png``: with each preset of
:data:`~amr_gym.world.disturbances.DISTURBANCE_PRESETS`, the camera image and the top-down
view near the robot, the paper's lead compensator driving the ``competition`` road with the
raster centroid.

Run: ``python -m amr_gym.workflow.disturbance_figure [--out results/disturbances.png]``.

For each preset the frame shown is the one, of every fifth in the first 30 s, where the
camera image differs most from the nominal floor's (the nominal floor: the same step as
``"paper"``'s); seed 0. The top-down view outlines the shadows (a shadow on the dark floor
would be invisible there).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.baselines.classical import LeadCompensator
from amr_gym.envs.amr_track import AMRTrackEnv
from amr_gym.world.camera import TrackCamera
from amr_gym.world.disturbances import DISTURBANCE_PRESETS

#: Half-size of the top-down crop around the robot, metres.
VIEW_HALF_M = 1.2


def snapshot(preset: str, seed: int = 0, at_step: int | None = None, max_steps: int = 600):
    """Camera image, top-down crop, step and measurement: at ``at_step``, or at the step
    (every 5th from the 20th) where the camera image differs most from the nominal
    floor's at the same pose.
    """
    env: Any = AMRTrackEnv(centroid_method="raster", disturbances=preset, render_mode="rgb_array")
    obs, info = env.reset(seed=seed)
    lead = LeadCompensator()
    nominal = TrackCamera(env.track)
    best, best_step = -1, -1 if at_step is None else at_step
    poses = []
    for step in range(max_steps):
        obs, _, terminated, _, info = env.step(lead.act(np.array([info["centroid_px"]])))
        poses.append(env.sim.frame_pose)
        if terminated:
            break
        if at_step is None and step >= 20 and step % 5 == 0:
            diff = np.abs(env.sim.image().astype(int) - nominal.image(env.sim.frame_pose))
            if np.count_nonzero(diff > 30) > best:
                best, best_step = int(np.count_nonzero(diff > 30)), step
    # Replay to the chosen step (same seed, same rollout) and take the pictures there.
    obs, info = env.reset(seed=seed)
    lead.reset()
    for _ in range(best_step + 1):
        obs, _, _, _, info = env.step(lead.act(np.array([info["centroid_px"]])))
    frame = env.render()
    renderer = env._renderer
    u, v = renderer.to_pixels(np.array([env.sim.pose.x, env.sim.pose.y]))
    r = int(VIEW_HALF_M * renderer.scale)
    top = frame[: renderer.height][max(v - r, 0) : v + r, max(u - r, 0) : u + r]
    return env.sim.image(), top, best_step, env.sim.measurement


def make_figure(out: Path) -> Path:
    """Draw the figure and write it to ``out`` (all or nothing)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(DISTURBANCE_PRESETS)
    fig, axes = plt.subplots(len(presets), 2, figsize=(8.0, 2.6 * len(presets)))
    paper_step = None
    shots = {}
    for name in presets[::-1]:  # "none" last: it is shown where "paper" was
        at: int | None = paper_step if name == "none" else None
        shots[name] = snapshot(name, at_step=at)
        if name == "paper":
            paper_step = shots[name][2]
    for row, name in enumerate(presets):
        image, top, step, m = shots[name]
        ax_cam, ax_top = axes[row]
        ax_cam.imshow(image, cmap="gray", vmin=0, vmax=255)
        ax_cam.axvline(160, color="tab:blue", lw=0.8)
        if m.visible:
            ax_cam.plot(m.centroid_px, m.row_px, "r+", ms=12, mew=2)
        ax_cam.set_title(f"{name!r}: camera, step {step} (raster centroid +)", fontsize=9)
        ax_top.imshow(top)
        ax_top.set_title(f"{name!r}: from above ({2 * VIEW_HALF_M:.1f} m)", fontsize=9)
        for ax in (ax_cam, ax_top):
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=out.stem, suffix=".png")
    os.close(fd)
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, out)
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: write the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/disturbances.png"))
    args = parser.parse_args(argv)
    print(f"wrote {make_figure(args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
