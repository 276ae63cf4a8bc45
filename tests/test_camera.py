"""The camera: sign convention, symmetry, fast vs raster agreement, segmentation.

Reference values: polygon moments in closed form; the raster path (OpenCV drawing,
threshold, ``cv2.moments``) as an independent implementation of the fast exact path.
"""

import dataclasses
import zlib

import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym import paper
from amr_gym.world.camera import CameraParameters, TrackCamera
from amr_gym.world.geometry import Polyline
from amr_gym.world.polygons import clip_half_plane, polygon_moments
from amr_gym.world.track import Track
from amr_gym.world.tracks import BUILTIN_TRACKS, make_track, oval_track

STRAIGHT = make_track("straight")
CAM = TrackCamera(STRAIGHT)
S0 = STRAIGHT.start_s


def centroid(lateral=0.0, heading=0.0, method="fast"):
    pose = STRAIGHT.reference.pose_at(S0, lateral, heading)
    return CAM.measure(pose, S0, lateral, method)


def test_polygon_moments_closed_form():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert_allclose(polygon_moments(square), (2.0, 1.0, 0.5))
    assert_allclose(polygon_moments(square[::-1]), (2.0, 1.0, 0.5))
    right_half = clip_half_plane(square, 1.0, 0.0, -1.5)  # x >= 1.5
    assert_allclose(polygon_moments(right_half), (0.5, 1.75, 0.5))
    assert len(clip_half_plane(square, 1.0, 0.0, -3.0)) == 0


def test_clipping_a_concave_polygon_keeps_exact_moments():
    # A U shape cut by x <= 2.5 : its two legs stay, joined along the cut.
    u = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3.0]])
    cut = clip_half_plane(u, 0.0, -1.0, 2.0)  # y <= 2
    area, cx, _ = polygon_moments(cut)
    assert_allclose(area, 3 * 1 + 2 * 1 * 1)  # bottom bar 3x1 + two legs 1x1
    assert_allclose(cx, 1.5)


def test_centred_on_the_line_is_the_reference():
    m = centroid()
    assert m.visible
    assert_allclose(m.centroid_px, paper.REFERENCE_PX, atol=1e-9)


@pytest.mark.parametrize("lateral, heading", [(0.05, 0.0), (0.0, 0.1), (0.03, -0.02)])
def test_straight_line_symmetry(lateral, heading):
    left = centroid(lateral, heading).centroid_px - paper.REFERENCE_PX
    right = centroid(-lateral, -heading).centroid_px - paper.REFERENCE_PX
    assert_allclose(left, -right, atol=1e-9)


def test_sign_convention():
    """Robot left of the line, or turned left of it: the line appears right of centre, so
    the centroid grows (positive dV turns left, so it raises the centroid)."""
    assert centroid(lateral=0.05).centroid_px > paper.REFERENCE_PX + 20
    assert centroid(lateral=-0.05).centroid_px < paper.REFERENCE_PX - 20
    assert centroid(heading=0.2).centroid_px > paper.REFERENCE_PX + 20
    assert centroid(heading=-0.2).centroid_px < paper.REFERENCE_PX - 20


def test_line_out_of_view_is_reported_outside_the_image():
    left = centroid(lateral=0.6)
    right = centroid(lateral=-0.6)
    assert not left.visible and left.centroid_px > paper.IMAGE_WIDTH_PX
    assert not right.visible and right.centroid_px < 0.0


def test_footprint_projects_onto_the_image_corners():
    fp = CAM.footprint
    uv = CAM.project(fp)
    w, h = CAM.params.width_px, CAM.params.height_px
    assert_allclose(uv, [[0, 0], [w, 0], [w, h], [0, h]], atol=1e-9)
    assert np.all(fp[:, 0] > 0.0)  # the whole image sees the floor ahead of the axle


@pytest.mark.parametrize("name", [*BUILTIN_TRACKS, "generated-3"])
def test_fast_and_raster_paths_agree_within_a_pixel(name):
    track = make_track(name)
    cam = TrackCamera(track)
    rng = np.random.default_rng(zlib.crc32(name.encode()))  # fixed per track
    compared = 0
    for _ in range(2000):
        s = rng.uniform(0.0, track.length)
        pose = track.reference.pose_at(s, rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5))
        local = track.local_coordinates(pose, near_s=s)
        fast = cam.measure(pose, local.s, local.lateral)
        raster = cam.measure(pose, local.s, local.lateral, "raster")
        if fast.area_px >= 60.0 or raster.area_px >= 60.0:
            assert fast.visible and raster.visible
            assert abs(fast.centroid_px - raster.centroid_px) < 1.0, (s, pose)
            if fast.area_px > 1000.0:
                assert abs(raster.area_px / fast.area_px - 1.0) < 0.05
            compared += 1
    assert compared > 1000


def test_other_markings_do_not_bias_the_centroid_but_threshold_sees_them():
    """At the zebra crossing of ``competition`` the followed line's centroid is the same as
    on a road without the zebra; thresholding the whole image is pulled towards it."""
    track = make_track("competition")
    no_zebra = Track(
        "plain",
        track.centre,
        lane_width=track.lane_width,
        line_width=track.line_width,
        start_s=track.start_s,
        zebra_s=None,
    )
    s = track.start_s + 0.5  # the zebra is 1 m ahead of the start
    pose = track.reference.pose_at(s)
    fast = TrackCamera(track).measure(pose, s)
    plain = TrackCamera(no_zebra).measure(pose, s)
    naive = TrackCamera(track).measure(pose, s, method="threshold")
    assert_allclose(fast.centroid_px, plain.centroid_px, atol=1e-9)
    assert naive.centroid_px < fast.centroid_px - 10.0  # the zebra lies left of the line
    assert naive.area_px > 1.5 * fast.area_px


def test_image_shows_the_line_where_the_centroid_is():
    img = CAM.image(STRAIGHT.reference.pose_at(S0, 0.05, 0.0))
    assert img.shape == (240, 320) and img.dtype == np.uint8
    m = centroid(lateral=0.05)
    cols = np.nonzero(img[int(m.row_px)] > 128)[0]
    assert_allclose(cols.mean() + 0.5, m.centroid_px, atol=2.0)


def test_work_per_frame_does_not_depend_on_track_sampling():
    """Same oval sampled with 100 and 100,000 points: the same window of the line."""
    from amr_gym.world.painted import sample_line

    base = oval_track()
    polys = []
    for n in (100, 100_000):
        s = np.linspace(0.0, base.centre.length, n, endpoint=False)
        xy, heading = sample_line(base.centre, s)
        kappa = np.interp(s, base.centre.s, base.centre.curvature)
        centre = Polyline(xy, closed=True, heading=heading, curvature=kappa)
        track = Track("oval-n", centre, start_s=0.5)
        cam = TrackCamera(track)
        polys.append(cam.line_polygon(3.0, 1.0))
        assert len(cam.markings_near(track.start_pose())) < 0.2 * len(track.markings())
    assert len(polys[0]) == len(polys[1])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tilt": 0.1}, "tilt must lie in"),
        ({"focal_px": -1.0}, "focal_px must be a positive"),
        ({"width_px": 8}, "width_px must be an integer >= 16"),
    ],
)
def test_bad_camera_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CameraParameters(**kwargs)


def test_unknown_method():
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        centroid(method="magic")


def test_defaults_share_the_identified_pixel_scale():
    from amr_gym.plants.base import RobotParameters
    from amr_gym.workflow.calibration import camera_sensitivities

    c_e, _ = camera_sensitivities()
    assert_allclose(c_e * RobotParameters().metres_per_pixel, 1.0, rtol=2e-3)
    assert dataclasses.replace(CameraParameters()).hfov > 0.5  # about 37 degrees


def test_cameras_of_one_track_share_its_per_track_work():
    """The resampled line, its frames and the marking grid are built once per track
    (immutable, independent of the camera): a second camera of the track, with other
    parameters too, reuses them, and they are what a fresh build gives.
    """
    from amr_gym.world import camera as camera_module
    from amr_gym.world.painted import MarkingIndex, SampledLine
    from amr_gym.world.tracks import generate_track

    track = generate_track(4321)  # not make_track's cached object: this test's own
    first = TrackCamera(track)
    other = TrackCamera(track, dataclasses.replace(CameraParameters(), tilt=0.9))
    assert other.line is first.line and other.markings is first.markings
    assert other._frames is first._frames
    fresh = SampledLine(track.reference, track.line_width)
    np.testing.assert_array_equal(first.line.left, fresh.left)
    np.testing.assert_array_equal(first.line.right, fresh.right)
    assert first._frames == fresh.frames.tolist()
    grid = MarkingIndex(track.markings())
    pose = track.start_pose()
    near = first.markings.near(first.footprint_world(pose))
    expected = grid.near(first.footprint_world(pose))
    assert len(near) == len(expected) > 0
    for a, b in zip(near, expected, strict=True):
        np.testing.assert_array_equal(a, b)
    # Another track has its own; a track no longer used is not kept alive by the cache.
    assert TrackCamera(generate_track(4322)).line is not first.line
    import gc

    del first, other, near, expected
    count = len(camera_module._TRACK_WORK)
    del track
    gc.collect()
    assert len(camera_module._TRACK_WORK) == count - 1
