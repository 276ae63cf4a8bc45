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

Robot state layout (one row per robot):

- kinematic ``state``: ``x, y, theta, v_right, v_left, s, lateral, heading_error``; its
  ``frames`` ``(N, depth, 6)`` hold ``x, y, theta, s, centroid, arrival`` of the frames
  taken (``centroid`` NaN when the line was out of view, which the caller fills in with
  :meth:`TrackCamera.measure`; slot 0 is the frame the controller gets), ``visible``
  ``(N, depth)``; each robot's parameters (its drawn world's: ``RP_*``, ``FS_*``) and
  camera rows;
- identified ``state``: ``s_line, y, dy, x, y, theta, s, lateral, heading_error``;
- lap counter ``laps``: ``steps, s, progress, lap_start``, with ``n_laps`` and
  ``lap_times`` ``(N, laps)``.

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
    numba.config.THREADING_LAYER = "workqueue"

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
    laps: int,
    lap: np.ndarray,
    n_laps: np.ndarray,
    lap_times: np.ndarray,
    ts: float,
) -> float:
    """:meth:`amr_gym.world.track.LapCounter.update` of robot ``i`` after
    ``lap[i, LTIME]`` steps (the time is that count times ``ts``, as the scalar env's, so
    lap times carry no accumulated rounding); returns the signed progress, metres.
    """
    d = s - lap[i, LS]
    if closed:
        d = (d + 0.5 * length) % length - 0.5 * length
    lap[i, LS] = s
    lap[i, LPROGRESS] += d
    time = lap[i, LTIME] * ts
    while n_laps[i] < laps and lap[i, LPROGRESS] >= (n_laps[i] + 1) * lap_length - 1e-9:
        lap_times[i, n_laps[i]] = time - lap[i, LSTART]
        lap[i, LSTART] = time
        n_laps[i] += 1
    return d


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
def _kinematic_step_robot(
    i, active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    edges, frames_table, frame_off, s0, ds, max_curvature, margin,
    footprints, planes, homographies, robots, frame_state, uniforms,
    motor, dt, substeps, search, ts, laps,
    state, frames, visible, lap, n_laps, lap_times, advance, true_centroid, true_visible,
):  # fmt: skip
    """Robot ``i`` of :func:`kinematic_step`."""
    v_nominal, v_max = motor
    half_window, max_shifts = search
    if not active[i]:
        return
    t = track_id[i]
    vt = vertices[vertex_off[t] : vertex_off[t + 1]]
    sg = segments[segment_off[t] : segment_off[t + 1]]
    rp = robots[i]
    dead_zone, gain = rp[RP_DEAD_ZONE], rp[RP_GAIN]
    level = _py_max(rp[RP_LEVEL0] - rp[RP_SAG] * rp[RP_TIME] / 60.0, 0.0)
    target_r = wheel_speed_target(level * (v_nominal + dv[i]), v_max, dead_zone, gain)
    target_l = wheel_speed_target(level * (v_nominal - dv[i]), v_max, dead_zone, gain)
    target_r, target_l = target_r * rp[RP_GAIN_R], target_l * rp[RP_GAIN_L]
    x, y, theta, vr, vl = drive_substeps(
        state[i, KX], state[i, KY], state[i, KTHETA], state[i, KVR], state[i, KVL],
        target_r, target_l, rp[RP_WHEEL_BASE], dt, rp[RP_DECAY], rp[RP_MEAN_GAP],
        substeps,
    )  # fmt: skip
    rp[RP_TIME] += ts
    theta = _wrap_angle(theta)
    s, lateral, heading_error, _ = polyline_project(
        vt, sg, closed[t], length[t], x, y, theta, state[i, KS], half_window, max_shifts
    )
    state[i, KX], state[i, KY], state[i, KTHETA] = x, y, theta
    state[i, KVR], state[i, KVL] = vr, vl
    state[i, KS], state[i, KLAT], state[i, KHE] = s, lateral, heading_error
    fs = frame_state[i]
    latency = fs[FS_LATENCY]
    arrival = -1
    if fs[FS_IDEAL]:
        take = True
    else:
        fs[FS_STEP] += 1
        u = uniforms[i, fs[FS_UPOS]]
        fs[FS_UPOS] += 1
        take = u >= rp[RP_DROP]
        arrival = fs[FS_STEP] + latency + (1 if u < rp[RP_LATE] else 0)
    # The frame of the pose now: the ground truth (AMRTrack-v1), and the frame taken.
    area, cu, _ = line_centroid(
        edges[frame_off[t] : frame_off[t + 1]],
        frames_table[frame_off[t] : frame_off[t + 1]],
        closed[t], s0[t], ds[t], footprints[i], planes[i], homographies[i],
        max_curvature[t], margin[t], rp[RP_RADIUS], x, y, theta, s,
    )  # fmt: skip
    seen = area >= rp[RP_MIN_PIXELS]
    centroid = cu if seen else math.nan
    true_centroid[i], true_visible[i] = centroid, seen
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
    lap[i, LTIME] += 1.0
    advance[i] = lap_update(
        i, s, closed[t], length[t], lap_length[t], laps, lap, n_laps, lap_times, ts
    )


@njit(parallel=True)
def kinematic_step(
    active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    edges, frames_table, frame_off, s0, ds, max_curvature, margin,
    footprints, planes, homographies, robots, frame_state, uniforms,
    motor, dt, substeps, search, ts, laps,
    state, frames, visible, lap, n_laps, lap_times, advance, true_centroid, true_visible,
):  # fmt: skip
    """One control period of every ``active`` robot on the kinematic plant.

    ``motor`` is ``(v_nominal, v_max)``, ``search`` the local projection's
    ``(half_window, max_shifts)``; each robot's own parameters are its rows of ``robots``
    (``RP_*`` columns), ``frame_state`` (``FS_*``) and of its camera's ``footprints``,
    ``planes`` and ``homographies``. Updates ``state``, ``frames``, ``visible``, the lap
    counter, and writes each robot's signed progress into ``advance`` and the ground truth
    of its pose now (the fast centroid of the frame of this pose, taken or dropped; NaN
    out of view) into ``true_centroid`` and ``true_visible``.

    Motors (:meth:`KinematicRobot._wheel_targets`): the targets of the battery's level
    and the motors' asymmetry (level and gains 1.0 for a nominal robot, which leave the
    target as it is, bit for bit). Frames (:meth:`KinematicRobot._step_world`): an ideal
    robot keeps ``latency + 1`` frames, oldest first in slot 0; any other keeps the frame
    the controller has in slot 0 and those in flight after it, each with its arrival step,
    one uniform draw of ``uniforms`` per step deciding late or lost.
    """
    for i in prange(active.shape[0]):
        _kinematic_step_robot(
            i,
            active,
            dv,
            track_id,
            vertices,
            segments,
            vertex_off,
            segment_off,
            closed,
            length,
            lap_length,
            edges,
            frames_table,
            frame_off,
            s0,
            ds,
            max_curvature,
            margin,
            footprints,
            planes,
            homographies,
            robots,
            frame_state,
            uniforms,
            motor,
            dt,
            substeps,
            search,
            ts,
            laps,
            state,
            frames,
            visible,
            lap,
            n_laps,
            lap_times,
            advance,
            true_centroid,
            true_visible,
        )


@njit
def kinematic_step_serial(
    active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    edges, frames_table, frame_off, s0, ds, max_curvature, margin,
    footprints, planes, homographies, robots, frame_state, uniforms,
    motor, dt, substeps, search, ts, laps,
    state, frames, visible, lap, n_laps, lap_times, advance, true_centroid, true_visible,
):  # fmt: skip
    """:func:`kinematic_step` in one thread, robot after robot: the same numbers, bit for bit,
    without the thread pool's launch (about 0.2 ms a call), for a vector env of one kernel
    thread.
    """
    for i in range(active.shape[0]):
        _kinematic_step_robot(
            i,
            active,
            dv,
            track_id,
            vertices,
            segments,
            vertex_off,
            segment_off,
            closed,
            length,
            lap_length,
            edges,
            frames_table,
            frame_off,
            s0,
            ds,
            max_curvature,
            margin,
            footprints,
            planes,
            homographies,
            robots,
            frame_state,
            uniforms,
            motor,
            dt,
            substeps,
            search,
            ts,
            laps,
            state,
            frames,
            visible,
            lap,
            n_laps,
            lap_times,
            advance,
            true_centroid,
            true_visible,
        )


@njit
def _identified_step_robot(
    i, active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    model, robots, search, ts, laps, state, lap, n_laps, lap_times, advance,
):  # fmt: skip
    """Robot ``i`` of :func:`identified_step`."""
    a11, a12, a21, a22, b1, b2 = model
    half_window, max_shifts = search
    if not active[i]:
        return
    t = track_id[i]
    vt = vertices[vertex_off[t] : vertex_off[t + 1]]
    sg = segments[segment_off[t] : segment_off[t + 1]]
    closed_t, length_t = closed[t], length[t]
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
    lap[i, LTIME] += 1.0
    advance[i] = lap_update(
        i, s, closed_t, length_t, lap_length[t], laps, lap, n_laps, lap_times, ts
    )


@njit(parallel=True)
def identified_step(
    active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    model, robots, search, ts, laps, state, lap, n_laps, lap_times, advance,
):  # fmt: skip
    """One control period of every ``active`` robot on the identified plant
    (:meth:`amr_gym.plants.identified.IdentifiedRobot.step`, then its ``local``).

    ``model`` is ``(a11, a12, a21, a22, b1, b2)``; each robot's row of ``robots`` its
    ``IP_*`` parameters.
    """
    for i in prange(active.shape[0]):
        _identified_step_robot(
            i,
            active,
            dv,
            track_id,
            vertices,
            segments,
            vertex_off,
            segment_off,
            closed,
            length,
            lap_length,
            model,
            robots,
            search,
            ts,
            laps,
            state,
            lap,
            n_laps,
            lap_times,
            advance,
        )


@njit
def identified_step_serial(
    active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    model, robots, search, ts, laps, state, lap, n_laps, lap_times, advance,
):  # fmt: skip
    """:func:`identified_step` in one thread, robot after robot: the same numbers, bit for bit,
    without the thread pool's launch (about 0.2 ms a call), for a vector env of one kernel
    thread.
    """
    for i in range(active.shape[0]):
        _identified_step_robot(
            i,
            active,
            dv,
            track_id,
            vertices,
            segments,
            vertex_off,
            segment_off,
            closed,
            length,
            lap_length,
            model,
            robots,
            search,
            ts,
            laps,
            state,
            lap,
            n_laps,
            lap_times,
            advance,
        )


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
