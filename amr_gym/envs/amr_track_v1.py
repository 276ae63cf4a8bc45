"""The Gymnasium environment ``AMRTrack-v1``: ``AMRTrack-v0`` scored and ended on ground
truth, with a blind camera frame an observation and a world per (track, seed).
"""

from __future__ import annotations

import math

import numpy as np

from amr_gym import paper
from amr_gym.envs._task_random import task_generator
from amr_gym.envs.amr_track import (
    _HALF_WIDTH,
    _IMAGE_WIDTH,
    _TS,
    DV_MAX,
    EFFORT_WEIGHT,
    FAILURE_REWARD,
    IMAGE_OBS_SIZE,
    AMRTrackEnv,
)
from amr_gym.plants.conditions import Conditions, World

_REFERENCE = float(paper.REFERENCE_PX)


class AMRTrackV1Env(AMRTrackEnv):
    r"""``AMRTrack-v0``'s robot, camera, plants and arguments, ended and scored on ground
    truth.

    ## Description
    The robot, its camera, its plants and every keyword argument are ``AMRTrack-v0``'s
    (:class:`~amr_gym.envs.amr_track.AMRTrackEnv`: the same defaults, the same checks).
    Three things differ: the episode ends when the line has *really* left the camera's
    view, not when one frame missed it; the reward and the scores read that ground truth;
    and a drawn world (``conditions``, ``disturbances``) depends on the track as well as
    the seed.

    **Ground truth** (kinematic and dynamic plants, which share the camera): the fast
    centroid of the robot's *true current pose*: the exact polygon moments of the painted
    followed line clipped to the footprint of the episode's camera
    (:attr:`~amr_gym.plants.kinematic.KinematicRobot.true_measurement`,
    :func:`amr_gym.world._kernels.line_centroid`), with no latency, no noise, no floor
    disturbance and no dropped frame. The line is in view while at least
    ``CameraParameters.min_line_pixels`` (20) square pixels of it are. With the default
    camera (0.4 m high, optical axis 62.7 degrees below the horizontal) the footprint is a
    trapezoid from 0.107 m to 0.473 m ahead of the axle, 0.178 m to 0.256 m half-wide; at
    the optical axis' depth (0.257 m) its half-width is 0.210 m, i.e. 160 px of the
    robot's 1.30 mm/px. On a straight, robot parallel to the line, the line (5 cm, about
    38 px wide there) is lost once its centre is about 0.28 m (about 215 px) to the side:
    then less than 20 px of it remain, in a far corner of the footprint (measured: 51 px
    at 210 px, 3 px at 215 px).
    Identified plant (no camera): ground truth is its true centroid state, lost when it
    leaves ``[0, 320]`` (as in v0).

    **Leaving the floor** needs no rule of its own: the floor is the unbounded plane the
    track is painted on, and while ground truth sees the line the robot is within the
    footprint's radius (0.54 m) plus half the line's width of the paint, so the episode
    ends before the robot is 0.6 m from the line (a floor edge must lie farther than that
    from the line for the robot to reach it, and no track has one nearer).

    **Blind frames.** A frame in which the camera does not detect the line (a shadow,
    glare, worn paint or a gap in the tape under ``centroid_method="raster"`` or
    ``"threshold"``; a frame lost to latency or drops) does not end the episode: the
    observation holds the last detected measured (noisy, clipped) centroid, ``160``
    before the first detection of an episode, and ``info["line_detected"]`` is False. No
    count of undetected frames is needed: the robot may coast blind for as many frames
    as ground truth keeps the line in the footprint, bounded by the time limit (6000
    steps).

    ## Action Space
    ``Box(-3.5, 3.5, (1,), float32)``: ``dV`` in volts, as v0.

    >>> env = AMRTrackV1Env()
    >>> env.action_space
    Box(-3.5, 3.5, (1,), float32)

    ## Observation Space
    As v0: ``Box(0, 320, (1,), float32)`` (the measured centroid, held over blind frames),
    or the camera image (``obs_mode="image"``).

    >>> env.observation_space
    Box(0.0, 320.0, (1,), float32)

    ## Rewards
    v0's four terms, on ground truth: ``tracking`` is ``-min((e / 160)^2, 1)`` with ``e``
    the ground-truth centroid minus 160, ``failure`` is ``-10`` on the step ground truth
    loses the line; ``progress`` and ``effort`` as v0.

    ## Starting State
    As v0.

    ## Episode End
    Termination: the lap count is reached, or ground truth loses the line (above).
    Truncation: the time limit, ``max_episode_steps=6000``. The lifecycle errors are v0's.

    ## Info
    v0's keys, every step, with ``centroid_px``, ``tracking_error_px`` and
    ``line_visible`` the ground truth at the current pose (so the evaluation loops score
    ground truth), plus ``sensor_centroid_px`` (the centroid the camera delivered to the
    controller, before noise; outside ``[0, 320]`` in a blind frame) and
    ``line_detected`` (whether that frame detected the line). Identified plant: the
    sensor is the true centroid.

    ## Arguments
    v0's (:class:`~amr_gym.envs.amr_track.AMRTrackEnv`), the same defaults.

    **A world per task.** Under ``conditions`` other than ``"nominal"``, and for a
    ``disturbances=`` floor, the generator of the draw is the next child of ``np_random``
    (v0's) mixed with a SHA-256 digest of the track's name and geometry
    (:func:`amr_gym.envs._task_random.task_generator`): (track, seed) pairs give distinct
    worlds, the same pair the same world in any process, scalar or vector env. The start
    offset and noise draws are v0's.

    ## Version History
    - v1 (amr-gym 0.2): from an audit of protocol v2's randomised tier. (1) v0 ended an
      episode on the first frame without the line: under a shadow, one missed frame
      ended episodes with the robot on the line (15 of 60 tier-(c) episodes, lost by
      every entry at the same step). v1 ends on ground truth at the current pose, and a
      blind frame holds the last detected centroid (``info["line_detected"]``). (2) v0
      scored and rewarded the centroid the controller received (100 ms late); v1 scores
      the ground truth at the current pose and adds ``info["sensor_centroid_px"]``.
      (3) v0 drew one world per seed (20 tracks at one seed shared one robot, motors,
      frames and floor); v1 draws one per (track, seed).
    - v0 (amr-gym 0.1): see :class:`~amr_gym.envs.amr_track.AMRTrackEnv`; unchanged.
    """

    # ---------------------------------------------------------------- a world per task
    def _draw_floor(self) -> None:
        """This episode's floor, from the task's generator (the seed and the track)."""
        assert self.disturbances is not None  # called only with disturbances=
        self._floor = self.disturbances.draw(task_generator(self.np_random, self.track), self.track)
        self.sim.set_floor(self._floor)

    def _draw_world(self) -> World | None:
        """This episode's world (None when nominal), from the task's generator."""
        if self.conditions is None:
            return None
        world = self.conditions
        if isinstance(world, Conditions):
            rng = task_generator(self.np_random, self.track)
            world = world.draw(rng, self.robot, self._camera_params, self.track)
        self._noise_px = math.hypot(self.measurement_noise_px, world.measurement_noise_px)
        self._normals: list[float] = []
        self._nominal_step_length = world.robot.nominal_speed * paper.TS
        return world

    # ---------------------------------------------------------------- ground truth
    def _reset_state(self) -> None:
        super()._reset_state()
        #: The last detected measured centroid (None: none yet this episode).
        self._held: float | None = None

    def _truth(self) -> tuple[float, bool]:
        """The ground truth now: the centroid and whether the line is in view."""
        sim = self.sim
        if self._has_camera:
            m = sim.true_measurement
            return m.centroid_px, m.visible
        return sim.centroid_px, bool(sim.line_visible)

    def step(self, action):
        """Apply ``dV = action[0]`` volts for one period of 0.05 s."""
        if self._phase != "running":
            self._refuse("step")
        dv = self._validate_action(action)
        sim = self.sim
        sim.step(dv)
        self._steps += 1
        self.time = self._steps * _TS
        local = sim.local
        self._s = local.s
        advance = self.lap_counter.update(local.s, self.time)
        centroid, visible = self._truth()
        error = centroid - _REFERENCE
        progress = advance / self._nominal_step_length
        tracking = -min((error / _HALF_WIDTH) ** 2, 1.0)
        effort = -EFFORT_WEIGHT * (dv / DV_MAX) ** 2
        failure = 0.0 if visible else FAILURE_REWARD
        terms = {"progress": progress, "tracking": tracking, "effort": effort, "failure": failure}
        detected, sensor = bool(sim.line_visible), sim.centroid_px
        obs, info = self._observe(local, dv, terms, detected, sensor, (centroid, visible))
        terminated = self.lap_counter.done or not visible
        if terminated:
            self._phase = "ended"
        return obs, progress + tracking + effort + failure, terminated, False, info

    def _observe(
        self, local, dv: float, terms: dict[str, float], detected: bool, sensor: float, truth=None
    ):
        """The observation and info now: ``detected`` and ``sensor`` are what the camera
        delivered (the plant's ``line_visible`` and ``centroid_px``); the ground truth
        comes from :meth:`_truth`.
        """
        centroid, visible = self._truth() if truth is None else truth  # step passes its own
        measured = sensor
        if self._noise_px > 0.0:  # drawn every step, detected or not (v0's stream)
            if self.conditions is None:
                measured += float(self.np_random.normal(0.0, self._noise_px))
            else:
                if not self._normals:
                    self._normals = self.np_random.standard_normal(256).tolist()
                measured += self._noise_px * self._normals.pop()
        if detected:
            self._held = min(max(measured, 0.0), _IMAGE_WIDTH)
        elif self._held is None:
            self._held = _REFERENCE
        held = self._held
        if self.render_mode is not None:
            pose = self.sim.pose
            self._trail.append((pose.x, pose.y))
            self._centroids.append(held)
        if self.obs_mode == "image":
            obs = self.sim.image(IMAGE_OBS_SIZE)[:, :, None]
        else:
            obs = np.array([held], dtype=np.float32)
        laps = self.lap_counter
        info = {
            "centroid_px": centroid,
            "tracking_error_px": centroid - _REFERENCE,
            "lateral_error_m": local.lateral,
            "heading_error_rad": local.heading_error,
            "s_m": local.s,
            "line_visible": visible,
            "lap_progress": laps.lap_progress,
            "total_progress": laps.total_progress,
            "laps_completed": len(laps.lap_times),
            "lap_times": self._lap_times(),
            "dv": dv,
            "reward_terms": terms,
            "sensor_centroid_px": sensor,
            "line_detected": detected,
        }
        return obs, info
