"""``amr-gym record-video``: one lap of a classical controller on the kinematic plant,
recorded with Gymnasium's ``RecordVideo`` (top-down view, camera footprint and trail, the
camera image with its centroid and reference as an inset).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from amr_gym.cli import _options

NAME = "record-video"
HELP = (
    "Record one lap of the lead compensator (or P) on the kinematic plant to an MP4 "
    "with Gymnasium's RecordVideo (needs moviepy)."
)

CONTROLLERS = ("lead", "P")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``amr-gym record-video``."""
    parser.add_argument("--controller", choices=CONTROLLERS, default="lead")
    parser.add_argument("--track", default="competition", help="track name")
    parser.add_argument("--plant", default="kinematic", help="plant model")
    _options.add_out(parser, "videos", "folder of the video (default: videos)", checked=False)
    parser.add_argument(
        "--name", default=None, help="file name prefix (default: <controller>-<track>)"
    )
    parser.add_argument(
        "--max-steps", type=int, default=None, help="stop after this many steps (default: the lap)"
    )


def record(
    controller: str = "lead",
    track: str = "competition",
    plant: str = "kinematic",
    out: Path = Path("videos"),
    name: str | None = None,
    max_steps: int | None = None,
) -> tuple[Path, dict]:
    """Record one episode; returns (video path, last info)."""
    import gymnasium as gym
    from gymnasium.wrappers import RecordVideo

    import amr_gym  # noqa: F401  (registers the env)
    from amr_gym.baselines.classical import LeadCompensator, PController

    policy = LeadCompensator() if controller == "lead" else PController()
    prefix = name or f"{controller}-{track}"
    kwargs: dict[str, Any] = {"max_episode_steps": max_steps} if max_steps else {}
    env = gym.make("AMRTrack-v0", plant=plant, track=track, render_mode="rgb_array", **kwargs)
    env = RecordVideo(env, str(out), episode_trigger=lambda k: k == 0, name_prefix=prefix)
    policy.reset()
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
    env.close()
    return out / f"{prefix}-episode-0.mp4", info


def run(args: argparse.Namespace) -> int:
    """Record and print where the video went."""
    path, info = record(
        args.controller, args.track, args.plant, args.out, args.name, args.max_steps
    )
    print(
        f"wrote {path}: laps completed {info['laps_completed']}, "
        f"line visible at the end {info['line_visible']}"
    )
    return 0
