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
  ``frames`` ``(N, latency + 1, 5)`` hold ``x, y, theta, s, centroid`` of the frames
  taken (oldest first; ``centroid`` NaN when the line was out of view, which the caller
  fills in with :meth:`TrackCamera.measure`), ``visible`` ``(N, latency + 1)``;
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


@njit(parallel=True)
def kinematic_step(
    active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    edges, frames_table, frame_off, s0, ds, max_curvature, margin,
    footprint, planes, homography, footprint_radius, min_line_pixels,
    motor, drive, substeps, search, ts, laps,
    state, frames, visible, lap, n_laps, lap_times, advance,
):  # fmt: skip
    """One control period of every ``active`` robot on the kinematic plant.

    ``motor`` is ``(v_nominal, v_max, dead_zone, motor_gain)``, ``drive`` is
    ``(wheel_base, dt, decay, mean_gap)``, ``search`` the local projection's
    ``(half_window, max_shifts)``. Updates ``state``, ``frames``, ``visible``, the lap
    counter, and writes each robot's signed progress into ``advance``.
    """
    v_nominal, v_max, dead_zone, gain = motor
    wheel_base, dt, decay, mean_gap = drive
    half_window, max_shifts = search
    depth = frames.shape[1]
    for i in prange(active.shape[0]):
        if not active[i]:
            continue
        t = track_id[i]
        vt = vertices[vertex_off[t] : vertex_off[t + 1]]
        sg = segments[segment_off[t] : segment_off[t + 1]]
        target_r = wheel_speed_target(v_nominal + dv[i], v_max, dead_zone, gain)
        target_l = wheel_speed_target(v_nominal - dv[i], v_max, dead_zone, gain)
        x, y, theta, vr, vl = drive_substeps(
            state[i, KX], state[i, KY], state[i, KTHETA], state[i, KVR], state[i, KVL],
            target_r, target_l, wheel_base, dt, decay, mean_gap, substeps,
        )  # fmt: skip
        theta = _wrap_angle(theta)
        s, lateral, heading_error, _ = polyline_project(
            vt, sg, closed[t], length[t], x, y, theta, state[i, KS], half_window, max_shifts
        )
        state[i, KX], state[i, KY], state[i, KTHETA] = x, y, theta
        state[i, KVR], state[i, KVL] = vr, vl
        state[i, KS], state[i, KLAT], state[i, KHE] = s, lateral, heading_error
        area, cu, _ = line_centroid(
            edges[frame_off[t] : frame_off[t + 1]],
            frames_table[frame_off[t] : frame_off[t + 1]],
            closed[t], s0[t], ds[t], footprint, planes, homography, max_curvature[t],
            margin[t], footprint_radius, x, y, theta, s,
        )  # fmt: skip
        for k in range(depth - 1):
            for c in range(5):
                frames[i, k, c] = frames[i, k + 1, c]
            visible[i, k] = visible[i, k + 1]
        seen = area >= min_line_pixels
        last = depth - 1
        frames[i, last, 0], frames[i, last, 1], frames[i, last, 2] = x, y, theta
        frames[i, last, 3] = s
        frames[i, last, 4] = cu if seen else math.nan
        visible[i, last] = seen
        lap[i, LTIME] += 1.0
        advance[i] = lap_update(
            i, s, closed[t], length[t], lap_length[t], laps, lap, n_laps, lap_times, ts
        )


@njit(parallel=True)
def identified_step(
    active, dv, track_id,
    vertices, segments, vertex_off, segment_off, closed, length, lap_length,
    model, curvature_factor, metres_per_pixel, step_length, search, ts, laps,
    state, lap, n_laps, lap_times, advance,
):  # fmt: skip
    """One control period of every ``active`` robot on the identified plant
    (:meth:`amr_gym.plants.identified.IdentifiedRobot.step`, then its ``local``).

    ``model`` is ``(a11, a12, a21, a22, b1, b2)``; ``curvature_factor`` is
    ``(wheel_base, V_nominal - dead_zone)``; ``step_length`` the arc length of a step.
    """
    a11, a12, a21, a22, b1, b2 = model
    wheel_base, headroom = curvature_factor
    half_window, max_shifts = search
    for i in prange(active.shape[0]):
        if not active[i]:
            continue
        t = track_id[i]
        vt = vertices[vertex_off[t] : vertex_off[t + 1]]
        sg = segments[segment_off[t] : segment_off[t + 1]]
        closed_t, length_t = closed[t], length[t]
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


@njit
def reward_terms(
    active, advance, centroid, dv, visible, constants, two, terms, reward
):  # fmt: skip
    """The env's four reward terms and their sum (``AMRTrackEnv.step``) of every active
    robot. ``constants`` is ``(nominal_step_length, reference_px, half_width_px,
    effort_weight, dv_max, failure_reward)``; ``terms`` (N, 4) gets progress, tracking,
    effort and failure.
    """
    step_length, reference, half_width, effort_weight, dv_max, failure_reward = constants
    for i in range(active.shape[0]):
        if not active[i]:
            continue
        progress = advance[i] / step_length
        error = centroid[i] - reference
        tracking = -_py_min(math.pow(error / half_width, two), 1.0)
        effort = -effort_weight * math.pow(dv[i] / dv_max, two)
        failure = 0.0 if visible[i] else failure_reward
        terms[i, 0], terms[i, 1], terms[i, 2], terms[i, 3] = progress, tracking, effort, failure
        reward[i] = progress + tracking + effort + failure
