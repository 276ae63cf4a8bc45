"""P against lead on ``competition`` on the dynamic plant with a slippery patch on a curve
(issue 12: "a slippery floor patch (a condition) makes the robot skid"), for the section
of ``results/dynamic/README.md`` that :mod:`amr_gym.workflow.dynamic_report` writes.

One patch (:class:`~amr_gym.world.friction.FrictionPatch`), 3 m along the line and 1.5 m
wide, centred on the reference line in the first curve (radius 3.2 m) or in the tight
loop (1.75 m), at a range of friction factors; one lap from the start line, seed 0, no
noise. Nothing is fitted to these laps.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import amr_gym  # noqa: F401  (registers the env)
from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.conditions import World
from amr_gym.plants.drivetrain import GRAVITY, DynamicParameters
from amr_gym.world.friction import patch_on_track
from amr_gym.world.tracks import make_track

#: Where the patch lies: (label, arc length of its centre on the reference line, m).
PLACES: tuple[tuple[str, float], ...] = (("first curve", 8.0), ("tight loop", 28.0))
#: Friction factors on the patch (and a run without one).
MU_SCALES: tuple[float, ...] = (0.5, 0.2, 0.1, 0.07, 0.05, 0.03)
PATCH_LENGTH, PATCH_WIDTH = 3.0, 1.5


def slip_episode(controller, s: float, mu_scale: float) -> dict:
    """One lap of ``competition`` on the dynamic plant with the patch at ``s``."""
    track = make_track("competition")
    kwargs: dict[str, Any] = {}
    if mu_scale < 1.0:
        patch = patch_on_track(track, s, PATCH_LENGTH, PATCH_WIDTH, mu_scale)
        kwargs["conditions"] = World(RobotParameters(), friction_patches=(patch,))
    env = gym.make("AMRTrack-v0", plant="dynamic", **kwargs)
    obs, info = env.reset(seed=0)
    controller.reset()
    drive = env.unwrapped.sim.drive  # type: ignore[attr-defined]
    errors, slide, done = [], 0.0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(controller.act(obs))
        errors.append(info["tracking_error_px"])
        slide = max(slide, abs(drive.lateral_speed))
        done = terminated or truncated
    return {
        "end": "lap" if info["laps_completed"] else "line_lost",
        "completion": info["lap_progress"],
        "rms_px": float(np.sqrt(np.mean(np.square(errors)))),
        "slide": slide,
    }


def slip_rows() -> list[str]:
    """The markdown table: P and lead for each place and friction factor."""
    from amr_gym.baselines.classical import LeadCompensator, PController

    mu = DynamicParameters().friction
    lines = [
        "| patch on | mu_scale | mu on the patch | P: end, completion, RMS px | "
        "lead: end, completion, RMS px | max sideways slide P / lead [m/s] |",
        "|---|---|---|---|---|---|",
    ]
    cases = [("none", 0.0, 1.0)]
    cases += [(label, s, scale) for label, s in PLACES for scale in MU_SCALES if scale < 1.0]
    for label, s, scale in cases:
        cells, slides = [], []
        for controller in (PController(), LeadCompensator()):
            ep = slip_episode(controller, s, scale)
            cells.append(f"{ep['end']}, {ep['completion']:.3f}, {ep['rms_px']:.1f}")
            slides.append(f"{ep['slide']:.3f}")
        where = label if scale == 1.0 else f"{label} (s = {s:g} m)"
        lines.append(
            f"| {where} | {scale:g} | {scale * mu:.3f} | {cells[0]} | {cells[1]} | "
            f"{' / '.join(slides)} |"
        )
    return lines


def demand_g(radius: float) -> float:
    """Lateral acceleration of the nominal speed on a circle of ``radius``, in g."""
    v = DynamicParameters().steady_speed(paper.V_NOMINAL)
    return v * v / radius / GRAVITY


if __name__ == "__main__":  # pragma: no cover
    print("\n".join(slip_rows()))
