"""The compiled kernels (amr_gym.world._kernels) against plain references.

The camera's fast centroid against the numpy functions it replaces (the frame's geometry,
the line's window, ``clip_half_plane`` on the four half-planes, the homography,
``polygon_moments``): the same to 1e-9 px (the sums run in another order). The physics
sub-steps and the polyline's sampling and local projection against the plain Python they
replaced (written out below): bit for bit.
"""

import bisect
import copy
import math
import zlib

import numpy as np
import pytest

from amr_gym.plants import _kernels as _plant_kernels
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.kinematic import DifferentialDrive, wheel_speed_target
from amr_gym.world import _kernels
from amr_gym.world.camera import TrackCamera
from amr_gym.world.geometry import Pose, wrap_angle
from amr_gym.world.polygons import apply_homography as _apply
from amr_gym.world.polygons import clip_half_plane, polygon_moments
from amr_gym.world.tracks import BUILTIN_TRACKS, make_track

TRACKS = [*BUILTIN_TRACKS, "generated-3"]


def numpy_fast_centroid(cam: TrackCamera, pose: Pose, s: float) -> tuple[float, float, float]:
    """The fast path in numpy: view, window, clip x4, project, moments."""
    corners, planes, hom = cam.view(pose)
    poly = cam._line_window(pose, s, corners)
    for a, b, c in planes:
        poly = clip_half_plane(poly, a, b, c)
        if len(poly) < 3:
            return 0.0, math.nan, math.nan
    return polygon_moments(_apply(hom, poly))


@pytest.mark.parametrize("name", TRACKS)
def test_fast_centroid_equals_the_numpy_reference(name):
    track = make_track(name)
    cam = TrackCamera(track)
    rng = np.random.default_rng(zlib.crc32(name.encode()))  # fixed per track
    visible = partial = empty = 0
    for _ in range(3000):
        # Wide enough that the line is often cut by the image's sides or out of view.
        s = rng.uniform(0.0, track.length)
        pose = track.reference.pose_at(s, rng.uniform(-0.4, 0.4), rng.uniform(-0.8, 0.8))
        local = track.local_coordinates(pose, near_s=s)
        area, cu, cv = cam._fast(pose, local.s, local.lateral)
        ref_area, ref_cu, ref_cv = numpy_fast_centroid(cam, pose, local.s)
        assert abs(area - ref_area) <= 1e-9 * max(1.0, ref_area), (s, pose)
        if math.isnan(ref_cu):
            assert math.isnan(cu) and math.isnan(cv) and area == 0.0, (s, pose)
            empty += 1
            continue
        # Below the visibility threshold a sliver's centroid is ill-conditioned (and
        # unused): there, agreement to 1e-6 px.
        tol = 1e-9 if ref_area >= cam.params.min_line_pixels else 1e-6
        assert abs(cu - ref_cu) <= tol and abs(cv - ref_cv) <= tol, (s, pose)
        visible += ref_area >= cam.params.min_line_pixels
        partial += 0.0 < ref_area < cam.params.min_line_pixels
    assert visible > 1000 and empty > 100, (visible, partial, empty)


def python_substeps(x, y, theta, vr, vl, target_r, target_l, b, dt, decay, mean_gap, substeps):
    """The sub-step loop of DifferentialDrive.step_voltages, in plain Python."""
    for _ in range(substeps):
        mean_r = target_r + (vr - target_r) * mean_gap
        mean_l = target_l + (vl - target_l) * mean_gap
        v, turn = 0.5 * (mean_r + mean_l) * dt, (mean_r - mean_l) / b * dt
        if abs(turn) < 1e-9:
            mid = theta + 0.5 * turn
            x, y = x + v * math.cos(mid), y + v * math.sin(mid)
        else:
            r = v / turn
            x, y = (
                x + r * (math.sin(theta + turn) - math.sin(theta)),
                y - r * (math.cos(theta + turn) - math.cos(theta)),
            )
        theta += turn
        vr = target_r + (vr - target_r) * decay
        vl = target_l + (vl - target_l) * decay
    return x, y, theta, vr, vl


@pytest.mark.parametrize("substeps", [1, 10, 37])
def test_drive_substeps_are_the_python_loop_bit_for_bit(substeps):
    robot = RobotParameters()
    drive = DifferentialDrive(robot, substeps=substeps)
    rng = np.random.default_rng(substeps)
    for k in range(2000):
        x, y, theta = rng.uniform(-20.0, 20.0, 2).tolist() + [float(rng.uniform(-4.0, 4.0))]
        vr, vl = rng.uniform(-0.6, 0.6, 2).tolist()
        volts = rng.uniform(-6.0, 6.0, 2).tolist()
        if k % 5 == 0:  # straight: the small-turn branch
            vr, volts[1] = vl, volts[0]
        args = (x, y, theta, vr, vl, *(wheel_speed_target(v, robot) for v in volts))
        consts = (robot.wheel_base, drive.dt, drive._decay, drive._mean_gap, substeps)
        assert _plant_kernels.drive_substeps(*args, *consts) == python_substeps(*args, *consts)


def python_sample(line, s):
    """Polyline.sample in plain Python (bisect over the vertices' arc lengths), and the
    segment."""
    s = line.wrap_s(s)
    i = min(max(bisect.bisect_right(line.s.tolist(), s) - 1, 0), line.n_segments - 1)
    (x0, y0), (dx, dy) = line.seg_start[i].tolist(), line.seg_dir[i].tolist()
    u = s - float(line.s[i])
    t = u / float(line.seg_len[i])
    j = i + 1 if i + 1 < len(line.xy) else 0
    h0, h1 = float(line.heading[i]), float(line.heading[j])
    heading = wrap_angle(h0 + t * wrap_angle(h1 - h0))
    curvature = (1.0 - t) * float(line.curvature[i]) + t * float(line.curvature[j])
    return x0 + u * dx, y0 + u * dy, heading, curvature, i


def python_local_coordinates(line, pose, near_s, half_window=2, max_shifts=64):
    """Polyline.local_coordinates with near_s in plain Python: the tangent's guess, then
    the hill-climb over a window of segments."""

    def foot(i):
        (x0, y0), (dx, dy) = line.seg_start[i].tolist(), line.seg_dir[i].tolist()
        length = float(line.seg_len[i])
        u = (px - x0) * dx + (py - y0) * dy
        u = 0.0 if u < 0.0 else (length if u > length else u)
        ex, ey = px - x0 - u * dx, py - y0 - u * dy
        return ex * ex + ey * ey, u

    px, py = pose.x, pose.y
    x0, y0, h0, _, _ = python_sample(line, near_s)
    guess = near_s + (px - x0) * math.cos(h0) + (py - y0) * math.sin(h0)
    centre = python_sample(line, guess)[4]
    n = line.n_segments
    for _ in range(max_shifts):
        best = (math.inf, 0.0, centre)
        edges = []
        for k in range(-half_window, half_window + 1):
            i = centre + k
            if line.closed:
                i %= n
            elif not 0 <= i < n:
                continue
            edges.append(i)
            d2, u = foot(i)
            if d2 < best[0]:
                best = (d2, u, i)
        seg, along = best[2], best[1]
        if seg == centre or seg not in (edges[0], edges[-1]):
            break
        centre = seg
    (x0, y0), (dx, dy) = line.seg_start[seg].tolist(), line.seg_dir[seg].tolist()
    fx, fy = x0 + along * dx, y0 + along * dy
    h0 = float(line.heading[seg])
    h1 = float(line.heading[seg + 1 if seg + 1 < len(line.xy) else 0])
    heading = wrap_angle(h0 + along / float(line.seg_len[seg]) * wrap_angle(h1 - h0))
    lateral = -(px - fx) * math.sin(heading) + (py - fy) * math.cos(heading)
    s = line.wrap_s(float(line.s[seg]) + along)
    return s, lateral, wrap_angle(pose.theta - heading), seg


@pytest.mark.parametrize("name", TRACKS)
def test_polyline_kernels_are_the_python_code_bit_for_bit(name):
    line = make_track(name).reference
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    for _ in range(1000):
        s = float(rng.uniform(-2.0, line.length + 2.0))  # past the ends of an open road
        assert line.sample(s) == python_sample(line, s)[:4]
        pose = line.pose_at(s, float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-1.0, 1.0)))
        near_s = line.wrap_s(s + float(rng.normal(0.0, 0.1)))
        local = line.local_coordinates(pose, near_s=near_s)
        expected = python_local_coordinates(line, pose, near_s)
        assert (local.s, local.lateral, local.heading_error, local.segment) == expected


def test_one_compiled_version_whatever_the_number_types():
    """Integer and numpy arguments are converted to floats before the compiled calls, and
    copies of a track use the same kinds of arrays, so that no kernel is compiled a second
    time for them."""
    track = copy.deepcopy(make_track("oval"))
    cam = TrackCamera(track)
    drive = DifferentialDrive()
    for pose in (Pose(0, 0, 0), Pose(np.float64(1.0), np.float32(-0.75), np.int64(0))):
        track.local_coordinates(pose, near_s=1)
        track.local_coordinates(pose, near_s=np.float32(1.0))
        track.local_coordinates(pose)
        track.reference.sample(np.int64(3))
        cam.measure(pose, 1)
        drive.reset(pose, v_right=0, v_left=np.float32(0.3))
        drive.step_voltages(2, np.float64(1.0))
    ints = track.local_coordinates(Pose(0, 0, 0), near_s=1)
    assert ints == track.local_coordinates(Pose(0.0, 0.0, 0.0), near_s=1.0)
    for kernel in (
        _kernels.polyline_sample,
        _kernels.polyline_project,
        _kernels.polyline_foot,
        _plant_kernels.drive_substeps,
        _kernels.line_centroid,
    ):
        assert len(kernel.signatures) <= 1, (kernel, kernel.signatures)
