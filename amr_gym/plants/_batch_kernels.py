"""Compiled kernels that step a batch of robots in one call (the native vector env,
:mod:`amr_gym.envs.amr_track_vector`).

Each kernel is a ``numba.prange`` loop over robots whose body calls the scalar kernels
the single-robot plants use (:func:`amr_gym.plants._kernels.drive_substeps`,
:func:`amr_gym.world._kernels.polyline_project`, :func:`~amr_gym.world._kernels.polyline_sample`,
:func:`~amr_gym.world._kernels.line_centroid`), and spells out the few lines of plain Python
around them (the motors' steady state, the lap counter, the reward terms) with the same
floating-point operations in the same order; no fast-math. So robot ``i`` of a batch
follows the trajectory of the scalar env bit for bit (``tests/test_vector_env.py``).

Squares are ``math.pow(x, two)`` with ``two = 2.0`` passed in at run time: CPython's
``x ** 2`` calls the C library's ``pow``, which is not always ``x * x`` in the last bit,
and a literal exponent would let the compiler turn ``pow`` into a product.

The tracks of a batch are packed: the per-track tables of :class:`~amr_gym.world.geometry.Polyline`
and :class:`~amr_gym.world.camera.TrackCamera` concatenated along their first axis, with
offset arrays (``off[t]:off[t + 1]`` is track ``t``'s rows), so that tracks of different
point counts share one call. Each robot has a track index.

The arguments are a few named records (:class:`typing.NamedTuple` of arrays, as Brax
passes its ``State``): the packed tables of the tracks (:class:`Tracks`, :class:`Cameras`),
the robots' rows set at their resets (:class:`KinematicRobots`; the identified plant's is
one (N, 4) array of ``IP_*``), their state (:class:`KinematicState`; the identified
plant's one (N, 9) array), their lap counters (:class:`Laps`) and the batch's constants
(:class:`KinematicConstants`, :class:`IdentifiedConstants`). A new field is one line of a
record. They cross into a kernel as plain tuples (:func:`as_arguments`: numba types a
NamedTuple argument more slowly) and the kernel names them again. Each batch kernel is one
Python function compiled twice (:func:`_compiled_twice`): ``kinematic_step`` on numba's
threads and ``kinematic_step_serial`` in one thread, the same numbers.

Robot state layout (one row per robot):

- kinematic ``state``: ``x, y, theta, v_right, v_left, s, lateral, heading_error``; its
  ``frames`` ``(N, depth, 6)`` hold ``x, y, theta, s, centroid, arrival`` of the frames
  taken (``centroid`` NaN when the line was out of view, which the caller fills in with
  :meth:`TrackCamera.measure`; slot 0 is the frame the controller gets), ``visible``
  ``(N, depth)``; each robot's parameters (its drawn world's: ``RP_*``, ``FS_*``) and
  camera rows;
- identified ``state``: ``s_line, y, dy, x, y, theta, s, lateral, heading_error``;
- lap counter ``Laps.state``: ``steps, s, progress, lap_start``, with ``n_laps`` and
  lap ``times`` ``(N, laps)``.

Threads: the ``prange`` loops run on numba's ``workqueue`` threading layer unless
``NUMBA_THREADING_LAYER`` says otherwise. Its OpenMP layer keeps worker threads that
fight torch's own OpenMP runtime: after one parallel call, a 64 x 64 ``torch.tanh`` took
540 us instead of 4 us here, which made PPO 30 times slower. (Set before the first
parallel call of the process; the layer is process-wide.)

This module imports no gymnasium.
"""

from __future__ import annotations

import math
import os
import types
from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from amr_gym.plants._kernels import drive_substeps
from amr_gym.world._kernels import (
    _py_max,
    _py_min,
    _wrap_angle,
    _wrap_s,
    line_centroid,
    njit,
    polyline_project,
    polyline_sample,
)

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"  # type: ignore[attr-defined]

#: Columns of the kinematic state.
KX, KY, KTHETA, KVR, KVL, KS, KLAT, KHE = range(8)
#: Columns of the identified state.
IS_LINE, IY, IDY, IX, IPY, ITHETA, IS, ILAT, IHE = range(9)
#: Columns of the kinematic robots' parameters (one row per robot, set at its reset).
(
    RP_DEAD_ZONE, RP_GAIN, RP_WHEEL_BASE, RP_DECAY, RP_MEAN_GAP, RP_LEVEL0, RP_SAG,
    RP_GAIN_R, RP_GAIN_L, RP_DROP, RP_LATE, RP_MIN_PIXELS, RP_RADIUS, RP_TIME,
) = range(14)  # fmt: skip
#: Columns of the kinematic robots' frame bookkeeping (integers).
FS_LATENCY, FS_IDEAL, FS_STEP, FS_PENDING, FS_UPOS = range(5)
#: Columns of a frame: pose, arc length, centroid (NaN: out of view), arrival step.
FRAME_COLUMNS = 6
#: Identified robots' parameters: wheel base, ``V_nominal - dead_zone``, metres per pixel,
#: arc length of a step.
IP_WHEEL_BASE, IP_HEADROOM, IP_MPP, IP_STEP_LENGTH = range(4)
#: Columns of the lap-counter state.
LTIME, LS, LPROGRESS, LSTART = range(4)


class Tracks(NamedTuple):
    """The polyline tables of a batch's tracks, packed (track ``t``'s rows are
    ``vertices[vertex_off[t] : vertex_off[t + 1]]``, and so for ``segments``), and each
    track's ``closed``, ``length`` and ``lap_length``.
    """

    vertices: np.ndarray
    segments: np.ndarray
    vertex_off: np.ndarray
    segment_off: np.ndarray
    closed: np.ndarray
    length: np.ndarray
    lap_length: np.ndarray


class Cameras(NamedTuple):
    """Each track's tables of :func:`~amr_gym.world._kernels.line_centroid`, packed as
    :class:`Tracks` (``frame_off``), and its scalars.
    """

    edges: np.ndarray
    frames: np.ndarray
    frame_off: np.ndarray
    s0: np.ndarray
    ds: np.ndarray
    max_curvature: np.ndarray
    margin: np.ndarray


class Laps(NamedTuple):
    """Each robot's lap counter: ``state`` (N, 4) ``LTIME, LS, LPROGRESS, LSTART``,
    ``n_laps`` (N,), lap ``times`` (N, laps) and the signed progress of its last step,
    ``advance`` (N,) metres.
    """

    state: np.ndarray
    n_laps: np.ndarray
    times: np.ndarray
    advance: np.ndarray


class KinematicRobots(NamedTuple):
    """Each kinematic robot's rows, set at its reset: ``params`` (N, 14) ``RP_*``,
    ``frame_state`` (N, 5) ``FS_*`` (integers), ``uniforms`` (N, block) the draws that
    decide late or lost frames, and its camera's ``footprints`` (N, 4, 2), ``planes``
    (N, 4, 3) and ``homographies`` (N, 3, 3).
    """

    params: np.ndarray
    frame_state: np.ndarray
    uniforms: np.ndarray
    footprints: np.ndarray
    planes: np.ndarray
    homographies: np.ndarray


class KinematicState(NamedTuple):
    """The kinematic robots' state: ``state`` (N, 8) ``KX...KHE``, ``frames``
    (N, depth, 6) and ``visible`` (N, depth), and the ground truth of each pose now,
    ``true_centroid`` (N,) and ``true_visible`` (N,).
    """

    state: np.ndarray
    frames: np.ndarray
    visible: np.ndarray
    true_centroid: np.ndarray
    true_visible: np.ndarray


class KinematicConstants(NamedTuple):
    """The motors' ``v_nominal`` and ``v_max``, the physics' ``dt`` and ``substeps``, the
    local projection's ``half_window`` and ``max_shifts``, the period ``ts`` and ``laps``.
    (Scalars only: numba's ``prange`` takes no tuple inside a record.)
    """

    v_nominal: float
    v_max: float
    dt: float
    substeps: int
    half_window: int
    max_shifts: int
    ts: float
    laps: int


class IdentifiedConstants(NamedTuple):
    """The model ``x' = A x + B u`` (``a11, a12, a21, a22, b1, b2``), ``half_window``,
    ``max_shifts``, ``ts`` and ``laps`` as :class:`KinematicConstants`'.
    """

    a11: float
    a12: float
    a21: float
    a22: float
    b1: float
    b2: float
    half_window: int
    max_shifts: int
    ts: float
    laps: int


@njit
def wheel_speed_target(voltage: float, v_max: float, dead_zone: float, gain: float) -> float:
    """:func:`amr_gym.plants.kinematic.wheel_speed_target`."""
    v = _py_min(_py_max(voltage, -v_max), v_max)
    excess = abs(v) - dead_zone
    if excess <= 0.0:
        return 0.0
    return math.copysign(excess * gain, v)


@njit
def lap_update(
    i: int,
    s: float,
    closed: bool,
    length: float,
    lap_length: float,
    n_max: int,
    laps: Laps,
    ts: float,
) -> float:
    """:meth:`amr_gym.world.track.LapCounter.update` of robot ``i`` after
    ``laps.state[i, LTIME]`` steps (the time is that count times ``ts``, as the scalar
    env's, so lap times carry no accumulated rounding), up to ``n_max`` laps; returns the
    signed progress, metres.
    """
    lap, n_laps, lap_times = laps.state, laps.n_laps, laps.times
    d = s - lap[i, LS]
    if closed:
        d = (d + 0.5 * length) % length - 0.5 * length
    lap[i, LS] = s
    lap[i, LPROGRESS] += d
    time = lap[i, LTIME] * ts
    while n_laps[i] < n_max and lap[i, LPROGRESS] >= (n_laps[i] + 1) * lap_length - 1e-9:
        lap_times[i, n_laps[i]] = time - lap[i, LSTART]
        lap[i, LSTART] = time
        n_laps[i] += 1
    return d


def as_arguments(*records) -> tuple:
    """The records (and arrays) as a batch kernel takes them: each record as a plain tuple.

    numba types each argument at every call; a NamedTuple takes it about 1.5 us longer
    than a plain tuple of the same values, a few percent of a call on 32 robots. So the
    records cross into the kernel as plain tuples (the caller converts them once and
    again only when a record changes), and the kernel names them again first thing.
    """
    return tuple(tuple(r) if isinstance(r, tuple) else r for r in records)


def _compiled_twice(func):
    """``func`` compiled with ``parallel=True`` (``prange`` on numba's threads) and without
    (``prange`` runs as ``range``: the same numbers, bit for bit, without the thread pool's
    launch, about 0.2 ms a call; for a vector env of one kernel thread).

    The serial one compiles a copy of ``func`` named ``<name>_serial``: numba's on-disk
    cache keys an entry on the function's name, line and signature, not on ``parallel``,
    so two compilations of one function would load each other's machine code.
    """
    serial = types.FunctionType(
        func.__code__, func.__globals__, f"{func.__name__}_serial", func.__defaults__
    )
    serial.__qualname__ = f"{func.__qualname__}_serial"
    serial.__doc__ = func.__doc__
    return njit(parallel=True)(func), njit(serial)


@njit
def _push_frame(frames, visible, i, slot, x, y, theta, s, centroid, seen, arrival):
    """Write a frame into ``frames[i, slot]``."""
    frames[i, slot, 0], frames[i, slot, 1], frames[i, slot, 2] = x, y, theta
    frames[i, slot, 3], frames[i, slot, 4], frames[i, slot, 5] = s, centroid, arrival
    visible[i, slot] = seen


@njit
def _copy_frame(frames, visible, i, dst, src):
    for c in range(frames.shape[2]):
        frames[i, dst, c] = frames[i, src, c]
    visible[i, dst] = visible[i, src]


@njit
def _kinematic_step_robot(i, dv, t, tracks, cameras, robots, state, laps, constants):
    """Robot ``i`` (on track ``t``) of :func:`kinematic_step`."""
    v_nominal, v_max, ts = constants.v_nominal, constants.v_max, constants.ts
    half_window, max_shifts = constants.half_window, constants.max_shifts
    st = state.state
    frames, visible = state.frames, state.visible
    vt = tracks.vertices[tracks.vertex_off[t] : tracks.vertex_off[t + 1]]
    sg = tracks.segments[tracks.segment_off[t] : tracks.segment_off[t + 1]]
    closed, length = tracks.closed[t], tracks.length[t]
    rp = robots.params[i]
    dead_zone, gain = rp[RP_DEAD_ZONE], rp[RP_GAIN]
    level = _py_max(rp[RP_LEVEL0] - rp[RP_SAG] * rp[RP_TIME] / 60.0, 0.0)
    target_r = wheel_speed_target(level * (v_nominal + dv[i]), v_max, dead_zone, gain)
    target_l = wheel_speed_target(level * (v_nominal - dv[i]), v_max, dead_zone, gain)
    target_r, target_l = target_r * rp[RP_GAIN_R], target_l * rp[RP_GAIN_L]
    x, y, theta, vr, vl = drive_substeps(
        st[i, KX], st[i, KY], st[i, KTHETA], st[i, KVR], st[i, KVL],
        target_r, target_l, rp[RP_WHEEL_BASE], constants.dt, rp[RP_DECAY], rp[RP_MEAN_GAP],
        constants.substeps,
    )  # fmt: skip
    rp[RP_TIME] += ts
    theta = _wrap_angle(theta)
    s, lateral, heading_error, _ = polyline_project(
        vt, sg, closed, length, x, y, theta, st[i, KS], half_window, max_shifts
    )
    st[i, KX], st[i, KY], st[i, KTHETA] = x, y, theta
    st[i, KVR], st[i, KVL] = vr, vl
    st[i, KS], st[i, KLAT], st[i, KHE] = s, lateral, heading_error
    fs = robots.frame_state[i]
    latency = fs[FS_LATENCY]
    arrival = -1
    if fs[FS_IDEAL]:
        take = True
    else:
        fs[FS_STEP] += 1
        u = robots.uniforms[i, fs[FS_UPOS]]
        fs[FS_UPOS] += 1
        take = u >= rp[RP_DROP]
        arrival = fs[FS_STEP] + latency + (1 if u < rp[RP_LATE] else 0)
    # The frame of the pose now: the ground truth (AMRTrack-v1), and the frame taken.
    lo, hi = cameras.frame_off[t], cameras.frame_off[t + 1]
    area, cu, _ = line_centroid(
        cameras.edges[lo:hi], cameras.frames[lo:hi], closed, cameras.s0[t], cameras.ds[t],
        robots.footprints[i], robots.planes[i], robots.homographies[i],
        cameras.max_curvature[t], cameras.margin[t], rp[RP_RADIUS], x, y, theta, s,
    )  # fmt: skip
    seen = area >= rp[RP_MIN_PIXELS]
    centroid = cu if seen else math.nan
    state.true_centroid[i], state.true_visible[i] = centroid, seen
    if take:
        if fs[FS_IDEAL]:
            for k in range(latency):
                _copy_frame(frames, visible, i, k, k + 1)
            _push_frame(frames, visible, i, latency, x, y, theta, s, centroid, seen, -1.0)
        else:
            fs[FS_PENDING] += 1
            slot = fs[FS_PENDING]
            _push_frame(frames, visible, i, slot, x, y, theta, s, centroid, seen, arrival)
    if not fs[FS_IDEAL]:
        # Arrivals keep capture order; the controller keeps the newest arrived.
        while fs[FS_PENDING] > 0 and frames[i, 1, 5] <= fs[FS_STEP]:
            _copy_frame(frames, visible, i, 0, 1)
            for k in range(1, fs[FS_PENDING]):
                _copy_frame(frames, visible, i, k, k + 1)
            fs[FS_PENDING] -= 1
    laps.state[i, LTIME] += 1.0
    laps.advance[i] = lap_update(
        i, s, closed, length, tracks.lap_length[t], constants.laps, laps, ts
    )


def _kinematic_step(active, dv, track_id, tracks, cameras, robots, state, laps, constants):
    """One control period of every ``active`` robot on the kinematic plant (the records
    as plain tuples: :func:`as_arguments`).

    ``tracks`` (:class:`Tracks`) and ``cameras`` (:class:`Cameras`) are the packed tables
    of the batch's tracks, ``track_id`` each robot's; ``robots`` (:class:`KinematicRobots`)
    each robot's parameters and camera rows. Updates ``state`` (:class:`KinematicState`)
    and ``laps`` (:class:`Laps`): the pose, the frames, the lap counter, each robot's
    signed progress (``laps.advance``) and the ground truth of its pose now (the fast
    centroid of the frame of this pose, taken or dropped; NaN out of view:
    ``state.true_centroid`` and ``state.true_visible``).

    Motors (:meth:`KinematicRobot._wheel_targets`): the targets of the battery's level
    and the motors' asymmetry (level and gains 1.0 for a nominal robot, which leave the
    target as it is, bit for bit). Frames (:meth:`KinematicRobot._step_world`): an ideal
    robot keeps ``latency + 1`` frames, oldest first in slot 0; any other keeps the frame
    the controller has in slot 0 and those in flight after it, each with its arrival step,
    one uniform draw of ``robots.uniforms`` per step deciding late or lost.
    """
    tracks, cameras, laps = Tracks(*tracks), Cameras(*cameras), Laps(*laps)
    robots, state = KinematicRobots(*robots), KinematicState(*state)
    constants = KinematicConstants(*constants)
    for i in prange(active.shape[0]):
        if active[i]:
            _kinematic_step_robot(
                i, dv, track_id[i], tracks, cameras, robots, state, laps, constants
            )


#: :func:`_kinematic_step` on numba's threads, and in one thread (:func:`_compiled_twice`).
kinematic_step, kinematic_step_serial = _compiled_twice(_kinematic_step)


@njit
def _identified_step_robot(i, dv, t, tracks, robots, state, laps, constants):
    """Robot ``i`` (on track ``t``) of :func:`identified_step`."""
    c = constants
    a11, a12, a21, a22, b1, b2 = c.a11, c.a12, c.a21, c.a22, c.b1, c.b2
    half_window, max_shifts = c.half_window, c.max_shifts
    vt = tracks.vertices[tracks.vertex_off[t] : tracks.vertex_off[t + 1]]
    sg = tracks.segments[tracks.segment_off[t] : tracks.segment_off[t + 1]]
    closed_t, length_t = tracks.closed[t], tracks.length[t]
    wheel_base, headroom = robots[i, IP_WHEEL_BASE], robots[i, IP_HEADROOM]
    metres_per_pixel, step_length = robots[i, IP_MPP], robots[i, IP_STEP_LENGTH]
    s_line, before, dy = state[i, IS_LINE], state[i, IY], state[i, IDY]
    curvature = polyline_sample(vt, sg, closed_t, length_t, s_line)[3]
    u = dv[i] - 0.5 * curvature * wheel_base * headroom
    after = a11 * before + a12 * dy + b1 * u
    state[i, IDY] = a21 * before + a22 * dy + b2 * u
    state[i, IY] = after
    s_line = _wrap_s(s_line + step_length, length_t, closed_t)
    state[i, IS_LINE] = s_line
    heading_error = math.atan((after - before) * metres_per_pixel / step_length)
    px, py, heading, _ = polyline_sample(vt, sg, closed_t, length_t, s_line)
    lateral = after * metres_per_pixel
    x = px - lateral * math.sin(heading)
    y = py + lateral * math.cos(heading)
    theta = _wrap_angle(heading + heading_error)
    state[i, IX], state[i, IPY], state[i, ITHETA] = x, y, theta
    s, lat, he, _ = polyline_project(
        vt, sg, closed_t, length_t, x, y, theta, state[i, IS], half_window, max_shifts
    )
    state[i, IS], state[i, ILAT], state[i, IHE] = s, lat, he
    laps.state[i, LTIME] += 1.0
    laps.advance[i] = lap_update(
        i, s, closed_t, length_t, tracks.lap_length[t], constants.laps, laps, constants.ts
    )


def _identified_step(active, dv, track_id, tracks, robots, state, laps, constants):
    """One control period of every ``active`` robot on the identified plant
    (:meth:`amr_gym.plants.identified.IdentifiedRobot.step`, then its ``local``; the
    records as plain tuples: :func:`as_arguments`).

    ``robots`` (N, 4) holds each robot's ``IP_*`` parameters, ``state`` (N, 9) its
    ``IS_LINE...IHE`` columns; ``tracks``, ``laps`` and ``constants`` as
    :func:`kinematic_step`'s (:class:`IdentifiedConstants`).
    """
    tracks, laps, constants = Tracks(*tracks), Laps(*laps), IdentifiedConstants(*constants)
    for i in prange(active.shape[0]):
        if active[i]:
            _identified_step_robot(i, dv, track_id[i], tracks, robots, state, laps, constants)


#: :func:`_identified_step` on numba's threads, and in one thread (:func:`_compiled_twice`).
identified_step, identified_step_serial = _compiled_twice(_identified_step)


@njit
def finish_step(
    active, advance, step_length, centroid, dv, visible, constants, two,
    noise_mode, noise, env_normals, env_pos, episode_normals, episode_left, width,
    n_laps, laps, elapsed, max_steps, sensor, detected, hold,
    terms, reward, dv_out, measured, terminated, truncated,
):  # fmt: skip
    """The rest of ``AMRTrackEnv.step`` for every active robot, after the plant's step:
    the four reward terms and their sum, the noisy clipped observation, termination and
    the time limit (inactive robots: reward 0, neither terminated nor truncated).

    ``step_length`` (N,) is each robot's nominal step length, ``constants``
    ``(reference_px, half_width_px, effort_weight, dv_max, failure_reward)``; ``terms``
    (N, 4) gets progress, tracking, effort and failure. Noise (``noise_mode``): 0 none;
    1 the next of the robot's block of normals of the env's std (``env_normals``, read at
    ``env_pos``, which advances); 2 ``noise`` times the next of its episode's standard
    normals (``episode_normals``, taken from the end: ``episode_left`` counts down).
    The caller refills a spent block first. ``max_steps`` <= 0: no time limit.

    ``centroid`` and ``visible`` score and end the episode; the observation is ``sensor``
    plus noise, clipped (v0 passes its centroid and visibility for both). ``hold``
    (AMRTrack-v1): a robot whose frame did not detect the line (``detected`` False) keeps
    its last observation (its noise is drawn all the same).
    """
    reference, half_width, effort_weight, dv_max, failure_reward = constants
    for i in range(active.shape[0]):
        if not active[i]:
            reward[i], terminated[i], truncated[i] = 0.0, False, False
            continue
        progress = advance[i] / step_length[i]
        error = centroid[i] - reference
        tracking = -_py_min(math.pow(error / half_width, two), 1.0)
        effort = -effort_weight * math.pow(dv[i] / dv_max, two)
        failure = 0.0 if visible[i] else failure_reward
        terms[i, 0], terms[i, 1], terms[i, 2], terms[i, 3] = progress, tracking, effort, failure
        reward[i] = progress + tracking + effort + failure
        dv_out[i] = dv[i]
        m = sensor[i]
        if noise_mode[i] == 1:
            m = m + env_normals[i, env_pos[i]]
            env_pos[i] += 1
        elif noise_mode[i] == 2:
            episode_left[i] -= 1
            m = m + noise[i] * episode_normals[i, episode_left[i]]
        if detected[i] or not hold:
            measured[i] = _py_min(_py_max(m, 0.0), width)
        terminated[i] = n_laps[i] >= laps or not visible[i]
        elapsed[i] += 1
        truncated[i] = max_steps > 0 and elapsed[i] >= max_steps
