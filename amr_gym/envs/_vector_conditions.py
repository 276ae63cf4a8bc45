"""The conditions of the vector env's sub-envs (:mod:`amr_gym.plants.conditions`): which
values it takes, and each robot's row of parameters after a reset.

Each sub-env draws its :class:`~amr_gym.plants.conditions.World` at each of its resets as
the scalar env does (:meth:`Conditions.draw` on a child generator spawned from its
``np_random``), and the scalar plant's own ``reset(offset, world)`` places the robot; the
rows below are what the batch kernels (:mod:`amr_gym.plants._batch_kernels`) need of that
plant afterwards: motors, drive, battery, asymmetry, frames and camera.

The effects the kernels apply are those of the fields in :data:`WORLD_FIELDS` and
:data:`CONDITIONS_FIELDS`; a field added later (one the kernels do not know) raises unless
it keeps its default.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import MISSING, fields

import numpy as np

from amr_gym import paper
from amr_gym.plants import _batch_kernels as bk
from amr_gym.plants.conditions import Conditions, World, resolve_conditions

#: The World fields whose effects the batch kernels apply.
WORLD_FIELDS = frozenset(
    ("robot", "camera", "member", "asymmetry", "battery_start", "battery_sag_per_min")
    + ("latency_jitter", "frame_drop", "measurement_noise_px", "disturbances", "seed")
    + ("disturbance_seed",)
)
#: The Conditions fields the vector env draws from.
CONDITIONS_FIELDS = frozenset(
    ("robots", "speed_scale", "motor_lag_scale", "wheel_base_scale", "extra_latency_frames")
    + ("asymmetry", "battery_start", "battery_sag_per_min", "latency_jitter", "frame_drop")
    + ("measurement_noise_px", "disturbances")
)
#: Uniform draws of a world's frame generator buffered per sub-env (the scalar plant
#: draws them 256 at a time too).
UNIFORM_BLOCK = 256
#: Standard normals the scalar env draws at once under conditions (popped from the end).
NORMAL_BLOCK = 256


def check_known(value: Conditions | World | None) -> None:
    """Raise if ``value`` sets a field whose effect the batch kernels do not apply.

    Raises:
        ValueError: a field not in :data:`WORLD_FIELDS` / :data:`CONDITIONS_FIELDS` with
            a value other than its default.
    """
    if value is None:
        return
    known = WORLD_FIELDS if isinstance(value, World) else CONDITIONS_FIELDS
    for field in fields(value):
        if field.name in known:
            continue
        if field.default is MISSING or getattr(value, field.name) != field.default:
            kind = type(value).__name__
            raise ValueError(
                f"{kind} field {field.name!r} is not batched yet (the vector env's kernels "
                f"apply {', '.join(sorted(known))}): use vectorization_mode='sync'"
            )


def conditions_list(conditions, num_envs: int) -> list[Conditions | World | None]:
    """Sub-env ``i``'s conditions (None: nominal): one value for all, or a list cycled
    over the sub-envs like ``track``; each value as the scalar env's ``conditions=``.
    """
    if isinstance(conditions, Sequence) and not isinstance(conditions, str):
        items = list(conditions)
        if not items:
            raise ValueError("conditions list is empty: give one value per sub-env")
    else:
        items = [conditions]
    resolved = [resolve_conditions(c) for c in items]
    for value in resolved:
        check_known(value)
    return [resolved[i % len(resolved)] for i in range(num_envs)]


def distinct(values: list) -> list:
    """The distinct values of ``values``, in order of first appearance (by ``==``)."""
    out: list = []
    for v in values:
        if not any(v == u for u in out):
            out.append(v)
    return out


def noise_px(env_noise: float, world: World | None) -> float:
    """The std of the centroid noise of an episode (``AMRTrackEnv._draw_world``)."""
    if world is None:
        return env_noise
    return math.hypot(env_noise, world.measurement_noise_px)


def kinematic_row(sim, world: World | None) -> tuple[list[float], list[int]]:
    """The ``RP_*`` and ``FS_*`` rows of a kinematic plant just reset with ``world``."""
    robot, drive, camera = sim.robot, sim.drive, sim.camera
    level0, sag, asymmetry, drop, late, ideal = 1.0, 0.0, 0.0, 0.0, 0.0, True
    if world is not None:
        level0, sag = world.battery_start, world.battery_sag_per_min
        asymmetry, ideal = world.asymmetry, world.frames_ideal
        drop, late = world.frame_drop, world.frame_drop + world.latency_jitter
    gain_r, gain_l = (1.0, 1.0) if world is None else (1.0 + 0.5 * asymmetry, 1.0 - 0.5 * asymmetry)
    row = [0.0] * 14
    row[bk.RP_DEAD_ZONE], row[bk.RP_GAIN] = robot.dead_zone, robot.motor_gain
    row[bk.RP_WHEEL_BASE], row[bk.RP_DECAY] = drive._wheel_base, drive._decay
    row[bk.RP_MEAN_GAP], row[bk.RP_LEVEL0], row[bk.RP_SAG] = drive._mean_gap, level0, sag
    row[bk.RP_GAIN_R], row[bk.RP_GAIN_L] = gain_r, gain_l
    row[bk.RP_DROP], row[bk.RP_LATE] = drop, late
    row[bk.RP_MIN_PIXELS] = float(camera.params.min_line_pixels)
    row[bk.RP_RADIUS], row[bk.RP_TIME] = float(camera._kernel_args[10]), 0.0
    frame = [0] * 5
    frame[bk.FS_LATENCY], frame[bk.FS_IDEAL] = int(robot.latency_frames), int(ideal)
    return row, frame


def identified_row(sim) -> list[float]:
    """The ``IP_*`` row of an identified plant just reset (with its world's robot)."""
    robot = sim.robot
    row = [0.0] * 4
    row[bk.IP_WHEEL_BASE] = robot.wheel_base
    row[bk.IP_HEADROOM] = paper.V_NOMINAL - robot.dead_zone
    row[bk.IP_MPP] = robot.metres_per_pixel
    row[bk.IP_STEP_LENGTH] = robot.nominal_speed * sim.ts
    return row


class EpisodeNormals:
    """The centroid noise under conditions, as the scalar env draws it: standard normals
    in blocks of :data:`NORMAL_BLOCK` from the sub-env's generator, taken from the end of
    the block; a new episode starts with no block (the rest of the last one is dropped).
    """

    def __init__(self, n: int) -> None:
        self.block = np.zeros((n, NORMAL_BLOCK))
        self.left = np.zeros(n, dtype=np.int64)

    def start(self, i: int) -> None:
        """Forget sub-env ``i``'s block (its episode starts)."""
        self.left[i] = 0

    def refill_spent(self, mask: np.ndarray, generators: list) -> None:
        """Draw a block for each sub-env of ``mask`` that has none left (the compiled step,
        :func:`amr_gym.plants._batch_kernels.finish_step`, counts ``left`` down).
        """
        for i in np.flatnonzero(mask & (self.left == 0)):
            self.block[i] = generators[i].standard_normal(NORMAL_BLOCK)
            self.left[i] = NORMAL_BLOCK

    def take(self, idx: np.ndarray, generators: list) -> np.ndarray:
        """The next standard normal of each sub-env in ``idx``."""
        for i in idx[self.left[idx] == 0]:
            self.block[i] = generators[i].standard_normal(NORMAL_BLOCK)
            self.left[i] = NORMAL_BLOCK
        self.left[idx] -= 1
        return self.block[idx, self.left[idx]]
