"""Track geometry, local coordinates and lap accounting."""

import dataclasses
import math
import pickle

import numpy as np
import pytest
from numpy.testing import assert_allclose

from amr_gym.world.geometry import LocalCoordinates, Polyline, Pose
from amr_gym.world.track import LapCounter, Track
from amr_gym.world.tracks import BUILTIN_TRACKS, generate_track, make_track, oval_track

ALL_TRACKS = [*BUILTIN_TRACKS, "generated-0", "generated-11"]


def test_competition_dimensions_fit_the_floor():
    """Sec. V / PRO rules: floor about 16.7 m x 6.95 m, lanes about 0.75 m."""
    track = make_track("competition")
    pts = np.vstack([track.left_line.xy, track.reference.xy])
    extent = pts.max(axis=0) - pts.min(axis=0) + track.line_width
    assert extent[0] <= 16.7 and extent[1] <= 6.95
    assert extent[0] > 15.0 and extent[1] > 6.0
    assert track.lane_width == 0.75
    # The robot starts in front of the zebra crossing, 1 m before it, heading towards it.
    x, y, h, _ = track.centre.sample(track.zebra_s)
    start = track.start_pose()
    to_zebra = np.array([x - start.x, y - start.y])
    ahead = to_zebra @ [math.cos(start.theta), math.sin(start.theta)]
    assert_allclose(ahead, 1.0, atol=1e-6)


def test_figure_eight_curvature_and_length():
    """Closed form: two arcs of radius 2.5 m sweeping pi + 2 asin(1/2), four half-diagonals
    of sqrt(5^2 - 2.5^2); the reference is offset 0.75 m to the right, so its radius is
    3.25 m in the left-turning loop and 1.75 m in the right-turning one."""
    track = make_track("competition")
    sweep = math.pi + 2 * math.asin(0.5)
    centre_length = 4 * math.sqrt(25 - 6.25) + 2 * 2.5 * sweep
    assert_allclose(track.centre.length, centre_length, rtol=1e-3)
    assert_allclose(track.length, centre_length + (0.75 - 0.75) * sweep, rtol=1e-3)
    kappa = track.reference.curvature
    assert_allclose(kappa.max(), 1 / 3.25, rtol=1e-9)
    assert_allclose(kappa.min(), -1 / 1.75, rtol=1e-9)


@pytest.mark.parametrize("name", ALL_TRACKS)
def test_tracks_are_closed_smooth_and_consistent(name):
    track = make_track(name)
    line = track.reference
    gaps = np.hypot(*np.diff(line.xy, axis=0).T)
    assert gaps.max() < 0.05
    if track.closed:
        assert np.hypot(*(line.xy[0] - line.xy[-1])) < 0.05
    # Heading changes integrate the curvature: d(heading)/ds = kappa.
    dh = np.angle(np.exp(1j * np.diff(line.heading)))
    ds = np.diff(line.s)
    mid_kappa = 0.5 * (line.curvature[1:] + line.curvature[:-1])
    smooth = np.abs(np.diff(line.curvature)) < 1e-6
    assert_allclose(dh[smooth] / ds[smooth], mid_kappa[smooth], atol=2e-3)
    kinds = {m.kind for m in track.markings()}
    assert {"left_line", "right_line", "centre_dash"} <= kinds


def test_generator_is_seeded_and_bounded():
    a, b, c = generate_track(3), generate_track(3), generate_track(4)
    assert_allclose(a.centre.xy, b.centre.xy)
    assert a.centre.xy.shape != c.centre.xy.shape or not np.allclose(a.centre.xy, c.centre.xy)
    for seed in range(20):
        track = generate_track(seed, max_curvature=0.5)
        assert np.max(np.abs(track.centre.curvature)) <= 0.5 + 1e-9


@pytest.mark.parametrize(
    "bad, match",
    [
        ("spaghetti", "unknown track 'spaghetti'"),
        ("generated-x", "generated-<seed>"),
    ],
)
def test_unknown_track_names(bad, match):
    with pytest.raises(ValueError, match=match):
        make_track(bad)


def test_generator_rejects_impossible_bounds():
    with pytest.raises(ValueError, match="max_curvature must be in"):
        generate_track(0, max_curvature=2.0)


@pytest.mark.parametrize("name", ALL_TRACKS)
def test_local_coordinates_invert_pose_at(name):
    track = make_track(name)
    rng = np.random.default_rng(0)
    for s in rng.uniform(0, track.length, 50):
        lateral, heading = rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5)
        pose = track.reference.pose_at(s, lateral, heading)
        local = track.local_coordinates(pose, near_s=track.reference.wrap_s(s + 0.05))
        assert abs(track.reference.delta_s(local.s, s)) < 2e-3
        assert_allclose(local.lateral, lateral, atol=2e-3)
        assert_allclose(local.heading_error, heading, atol=2e-2)
        # The global search finds the nearest point of the whole line (on a figure-8 it
        # may be on the other branch): never farther than the true foot point.
        nearest = track.local_coordinates(pose)
        assert abs(nearest.lateral) <= abs(lateral) + 2e-3


def test_lateral_sign_is_left_positive():
    track = make_track("straight")  # along +x
    local = track.local_coordinates(Pose(5.0, -0.75 + 0.2, 0.0))
    assert_allclose(local.lateral, 0.2)
    assert_allclose(local.s, 5.0)


def test_local_search_stays_on_its_branch_at_the_crossing():
    """Near the figure-8's crossing, the nearest point of the whole line may lie on the
    other diagonal; the local search must follow the branch being driven."""
    track = make_track("competition")
    s = track.start_s
    worst = 0.0
    for _ in range(int(track.length / 0.02)):
        target = track.reference.wrap_s(s + 0.02)
        local = track.local_coordinates(track.reference.pose_at(target, 0.1), near_s=s)
        worst = max(worst, abs(track.reference.delta_s(local.s, target)))
        s = local.s
    assert worst < 1e-3


def _drive(counter, track, s_values, dt=0.05):
    for k, s in enumerate(s_values):
        counter.update(track.reference.wrap_s(s), (k + 1) * dt)


def test_forward_lap_is_counted_once_with_its_time():
    track = oval_track()
    counter = LapCounter(track, laps=2)
    ss = track.start_s + np.arange(1, 1001) * track.length / 500  # exactly 2 laps
    _drive(counter, track, ss)
    assert counter.laps_completed == 2 and counter.done
    assert_allclose(counter.lap_times, [500 * 0.05, 500 * 0.05], atol=1e-9)


def test_reversing_gives_no_progress():
    """CarRacing's lap bug (Gymnasium#1269): driving backwards must not count."""
    track = oval_track()
    counter = LapCounter(track, laps=1)
    back = track.start_s - np.arange(1, 1101) * track.length / 1000  # 1.1 laps backwards
    _drive(counter, track, back)
    assert counter.laps_completed == 0
    assert counter.lap_progress == 0.0
    assert counter.progress < -track.length


def test_back_and_forth_does_not_accumulate():
    track = oval_track()
    counter = LapCounter(track, laps=1)
    wiggle = track.start_s + 0.5 * np.sin(np.linspace(0, 200 * math.pi, 20000))
    _drive(counter, track, wiggle)
    assert counter.laps_completed == 0
    assert abs(counter.progress) < 0.51


def test_offset_beyond_radius_is_refused():
    theta = np.linspace(0, 2 * math.pi, 400, endpoint=False)
    circle = Polyline(np.stack([np.cos(theta), np.sin(theta)], 1), closed=True)
    with pytest.raises(ValueError, match="exceeds the radius of curvature"):
        circle.offset(1.5)
    with pytest.raises(ValueError, match="lane_width must be a positive finite number"):
        Track("bad", circle, lane_width=-1.0)


@pytest.mark.parametrize(
    "cls, values", [(Pose, (1.0, -2.0, 0.5)), (LocalCoordinates, (3.0, 0.1, -0.2, 7))]
)
def test_hand_written_inits_keep_frozen_dataclasses(cls, values):
    """Pose and LocalCoordinates fill their fields directly (a per-step fast path): every
    field, nothing else, and the dataclass behaviour is unchanged."""
    obj = cls(*values)
    names = [f.name for f in dataclasses.fields(cls)]
    assert vars(obj) == dict(zip(names, values, strict=True))
    assert obj == cls(**dict(zip(names, values, strict=True))) and hash(obj) == hash(cls(*values))
    assert dataclasses.astuple(obj) == values and pickle.loads(pickle.dumps(obj)) == obj
    assert dataclasses.replace(obj, **{names[0]: 9.0}) == cls(9.0, *values[1:])
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, names[0], 0.0)
