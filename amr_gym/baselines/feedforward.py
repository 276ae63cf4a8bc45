"""A sanity floor: a feed-forward controller that never reads the observation.

It steers from the public track geometry alone. At step ``k`` the nominal robot would be
at arc length ``s_k = start_s + k v Ts`` (``v`` the robot's ``nominal_speed``) and needs
the curve's voltage :meth:`~amr_gym.plants.base.RobotParameters.curvature_voltage` of the
line there to stay on it; the controller applies that voltage for the curvature at the
middle of the coming period, ``kappa(s_k + v Ts / 2)``.

On the nominal robot with no start offset this may complete a lap (the audit of
issue 14 found it passing the beat-the-lead assignment): a benchmark on which it does
well measures little feedback. Its errors never shrink: a start offset, a robot that is
a little faster, a motor asymmetry or a battery that sags all accumulate into a drift
off the line. It is a diagnostic entry, the floor a controller with feedback must beat
under the randomised and shifted conditions of protocol v2 (tiers (c) and (d)).

The track: given at construction, or by :meth:`set_track`, which the evaluation loop
(:func:`amr_gym.bench.evaluation.run_episode`) calls with each episode's track before
``reset()``: for this class exactly, never for another controller (nor a subclass: the
grader's hidden tracks stay hidden).

This module imports no gymnasium.
"""

from __future__ import annotations

import numpy as np

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.world.track import Track
from amr_gym.world.tracks import make_track


class FeedforwardController:
    """``dV_k = curvature_voltage(kappa(s_k + v Ts / 2))`` (module doc); ``obs`` unused.

    Args:
        track: the track (a :class:`~amr_gym.world.track.Track` or a name of
            :func:`~amr_gym.world.tracks.make_track`), or None to be given one by
            :meth:`set_track`.
        robot: the robot it assumes (speed and curve voltage); None is the nominal one.
        ts: control period, seconds.
    """

    name = "feedforward"

    def __init__(
        self,
        track: Track | str | None = None,
        robot: RobotParameters | None = None,
        ts: float = paper.TS,
    ) -> None:
        if robot is not None and not isinstance(robot, RobotParameters):
            raise TypeError(f"robot must be a RobotParameters or None, got {type(robot).__name__}")
        if not (isinstance(ts, (int, float)) and np.isfinite(ts) and ts > 0):
            raise ValueError(f"ts must be a positive finite number, got {ts!r}")
        self.robot = robot or RobotParameters()
        self.ts = float(ts)
        self.track: Track | None = None
        if track is not None:
            self.set_track(track)
        self.reset()

    def set_track(self, track: Track | str) -> None:
        """Steer along ``track`` from the next ``reset()`` on."""
        if isinstance(track, str):
            track = make_track(track)
        elif not isinstance(track, Track):
            raise TypeError(f"track must be a Track or a track name, got {type(track).__name__}")
        self.track = track

    def reset(self) -> None:
        """Back to the start line."""
        self._k = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The curve's voltage at the nominal robot's position now; ``obs`` is ignored."""
        if self.track is None:
            raise RuntimeError(
                "FeedforwardController has no track: pass track= at construction or call "
                "set_track(track) before reset()"
            )
        step = self.robot.nominal_speed * self.ts
        reference = self.track.reference
        s = reference.wrap_s(self.track.start_s + (self._k + 0.5) * step)
        self._k += 1
        dv = self.robot.curvature_voltage(reference.curvature_at(s))
        return np.array([min(max(dv, -paper.DV_MAX), paper.DV_MAX)], dtype=np.float32)
