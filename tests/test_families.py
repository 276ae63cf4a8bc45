"""The track families: valid over many seeds, fixed across processes, measurably different,
strictly named; the built-in tracks unchanged; the validity bound tied to the robot."""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial import cKDTree

import amr_gym  # noqa: F401  (registers the env)
from amr_gym import paper
from amr_gym.baselines import LeadCompensator
from amr_gym.plants.base import RobotParameters
from amr_gym.world.camera import CameraParameters
from amr_gym.world.families import PRO_FLOOR_M, family_draw
from amr_gym.world.geometry import Polyline, wrap_angle
from amr_gym.world.roads import (
    CLOSURE_TOL_M,
    KAPPA_MAX,
    left_turn_limit,
    problems,
    statistics,
)
from amr_gym.world.track import SAMPLE_SPACING_M
from amr_gym.world.tracks import FAMILIES, make_track

CROSSING = {"figure8", "pro"}


def _crossings(a: Polyline, b: Polyline | None = None) -> int:
    """Proper crossings between the segments of ``a`` and ``b`` (of ``a`` with itself if
    ``b`` is None, neighbouring segments skipped): an independent segment-intersection
    count, not the generator's check.
    """
    same = b is None
    b = a if same else b
    ma, mb = a.seg_start + 0.5 * a.seg_vec, b.seg_start + 0.5 * b.seg_vec
    r = float(max(a.seg_len.max(), b.seg_len.max()))
    if same:
        pairs = cKDTree(ma).query_pairs(r, output_type="ndarray")
        gap = np.abs(pairs[:, 0] - pairs[:, 1])
        if a.closed:
            gap = np.minimum(gap, a.n_segments - gap)
        pairs = pairs[gap > 1]
    else:
        pairs = cKDTree(ma).sparse_distance_matrix(cKDTree(mb), r, output_type="ndarray")
        pairs = np.column_stack([pairs["i"], pairs["j"]])
    d, e = a.seg_vec[pairs[:, 0]], b.seg_vec[pairs[:, 1]]
    w = b.seg_start[pairs[:, 1]] - a.seg_start[pairs[:, 0]]
    den = d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]
    ok = np.abs(den) > 1e-15
    den = np.where(ok, den, 1.0)
    t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / den
    u = (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]) / den
    return int(np.count_nonzero(ok & (t > 0) & (t < 1) & (u > 0) & (u < 1)))


def _assert_valid(family: str, seed: int) -> None:
    track, road, _ = family_draw(family, seed)
    assert problems(track, road) == []
    ref = track.reference
    # Curvature: the stored values within the bounds, and the vertices agree with them.
    assert np.max(np.abs(ref.curvature)) <= KAPPA_MAX + 1e-9
    assert np.max(ref.curvature) <= left_turn_limit() + 1e-9
    estimated = Polyline(ref.xy, closed=ref.closed, heading=ref.heading).curvature
    smooth = np.abs(np.diff(ref.curvature, append=ref.curvature[:1])) < 1e-9
    assert np.max(np.abs(estimated[smooth & np.roll(smooth, 1)])) <= KAPPA_MAX + 2e-3
    # Closure: the centre line's implicit closing segment is at most one sample long and
    # turns as the others.
    if family != "open":
        assert track.closed
        centre = track.centre
        gap = centre.seg_len[-1]
        assert gap <= SAMPLE_SPACING_M * (1 + 1e-9) + CLOSURE_TOL_M
        jump = abs(wrap_angle(float(centre.heading[0] - centre.heading[-1])))
        assert jump <= abs(centre.curvature[-1]) * gap + 1e-6
    else:
        assert not track.closed
    # The painted lines cross only at a figure-8's crossing, once per pair of lines.
    expect = 1 if family in CROSSING else 0
    assert _crossings(ref) == expect
    assert _crossings(track.left_line) == expect
    assert _crossings(track.left_line, ref) == 2 * expect


@pytest.mark.parametrize("family", FAMILIES)
def test_family_tracks_are_valid(family):
    for seed in range(100):
        _assert_valid(family, seed)


@pytest.mark.slow
@pytest.mark.parametrize("family", FAMILIES)
def test_family_tracks_are_valid_over_thousands_of_seeds(family):
    for seed in range(100, 2100):
        track, road, _ = family_draw(family, seed)
        assert problems(track, road) == [], f"{family}-{seed}"
        if seed % 20 == 0:
            _assert_valid(family, seed)


@pytest.mark.parametrize("family", FAMILIES)
def test_family_tracks_are_painted(family):
    track = make_track(f"{family}-0")
    kinds = {m.kind for m in track.markings()}
    assert {"left_line", "right_line", "centre_dash"} <= kinds
    assert ("zebra" in kinds) == (family == "pro")


def _digest(name: str) -> str:
    t = make_track(name)
    h = hashlib.sha256()
    for a in (t.centre.xy, t.centre.heading, t.centre.curvature, t.reference.xy):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def test_fixed_seeds_give_fixed_tracks_across_processes():
    names = [f"{f}-{s}" for f in FAMILIES for s in (0, 17)]
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); from tests.test_families import _digest; "
        "print(' '.join(_digest(n) for n in sys.argv[2:]))"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(
        [sys.executable, "-c", code, root, *names],
        env={**os.environ, "PYTHONHASHSEED": "12345"},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert out == [_digest(n) for n in names]
    assert len(set(out)) == len(out)  # every name its own track


# The built-in and generated tracks, as on main before the families (v0 reproducibility).
V0_DIGESTS = {
    "competition": "ec2f022b11a40f08",
    "oval": "431a6e363f5f98fb",
    "straight": "294b53af8c0d35df",
    "generated-0": "dada2e5be57b07ae",
    "generated-7": "eb034945de1333fa",
    "generated-1000": "efd16d7a6e3493ef",
}


@pytest.mark.parametrize("name", V0_DIGESTS)
def test_v0_tracks_are_bit_identical(name):
    assert _digest(name) == V0_DIGESTS[name]


def _stats(family: str, n: int = 60) -> dict[str, np.ndarray]:
    rows = [statistics(make_track(f"{family}-{s}")) for s in range(n)]
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def test_families_differ_measurably():
    st = {f: _stats(f) for f in FAMILIES}
    # S-bends turn both ways in every lap; a polygon of straights never does.
    assert np.all(st["sbend"]["direction_changes"] >= 2)
    assert np.all(st["straights"]["direction_changes"] == 0)
    # A figure-8 changes direction exactly twice (one lobe each way) and turns by more
    # than a full turn; a convex polygon turns by exactly one.
    for f in ("figure8", "pro"):
        assert np.all(st[f]["direction_changes"] == 2)
        assert np.all(st[f]["total_turning_rad"] > 2 * math.pi + 0.5)
    np.testing.assert_allclose(st["straights"]["total_turning_rad"], 2 * math.pi, rtol=1e-3)
    # Hairpins: two half turns on top of the loop's full turn, and the tightest curves.
    assert np.all(st["hairpin"]["total_turning_rad"] > 2 * math.pi + 2 * 2.5)
    assert np.all(st["hairpin"]["max_abs_curvature"] >= 0.55)
    tight = np.median(st["hairpin"]["max_abs_curvature"])
    assert all(tight > np.median(st[f]["max_abs_curvature"]) for f in FAMILIES if f != "hairpin")
    # Varying radius: most of a clothoid lap; none of a polygon's.
    assert np.all(st["clothoid"]["varying_share"] > 0.3)
    assert np.all(st["straights"]["varying_share"] == 0.0)
    low = max(np.percentile(st[f]["varying_share"], 90) for f in FAMILIES if f != "clothoid")
    assert np.percentile(st["clothoid"]["varying_share"], 10) > low
    # Long straights: every straight of the polygon is at least 4 m.
    assert np.all(st["straights"]["longest_straight_m"] >= 4.0)
    # Open roads: turn less than half a turn in all.
    assert np.all(st["open"]["total_turning_rad"] < 2 * math.pi)


def test_pro_tracks_fit_the_floor_and_start_before_the_zebra():
    for seed in range(100):  # 67 and 94 cross on the lap's last piece
        track = make_track(f"pro-{seed}")
        lines = np.vstack([track.left_line.xy, track.reference.xy])
        assert np.all(np.ptp(lines, axis=0) + track.line_width <= np.array(PRO_FLOOR_M))
        zebra_xy = track.centre.sample(track.zebra_s)[:2]
        on_ref = track.local_coordinates(track.start_pose()).s
        ahead = track.reference.local_coordinates(
            track.centre.pose_at(track.zebra_s), near_s=track.start_s + 1.0
        ).s
        assert abs(track.reference.delta_s(ahead, on_ref) - 1.0) < 0.05, zebra_xy


@pytest.mark.parametrize(
    "bad",
    [
        "sbend-",
        "sbend-x",
        "nosuch-3",
        "generated-5\n",
        "generated-\u0663",
        "sbend-\u0663",
        "sbend--1",
        "generated--5",
        "sbend-07",
        " sbend-3",
        "SBEND-3",
        "sbend-3.0",
        "sbend-" + "9" * 30,
    ],
)
def test_bad_track_names_list_the_allowed_forms(bad):
    with pytest.raises(ValueError, match=r"unknown track .*'sbend-<seed>'.*'pro-<seed>'"):
        make_track(bad)


def test_family_draw_rejects_bad_arguments():
    with pytest.raises(ValueError, match="expected one of sbend, hairpin"):
        family_draw("nosuch", 3)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        family_draw("sbend", -1)


def test_kappa_max_follows_from_the_robot_and_camera():
    camera, robot = CameraParameters(), RobotParameters()
    # Camera: a robot exactly on a circle sees the line leave the far edge of the footprint
    # at radius R = (x^2 + y^2) / (2 y), y the far half-width less the line's half width.
    far = camera.footprint[0]
    x, y = far[0], far[1] - 0.025
    assert KAPPA_MAX < 0.5 * (2 * y) / (x * x + y * y)
    # Voltage: holding the tightest curve takes a small part of the action range.
    assert robot.curvature_voltage(KAPPA_MAX) < 0.1 * paper.DV_MAX
    # The paper's loop gain: holding it puts the centroid inside the image, close to its edge.
    offset = robot.curvature_voltage(KAPPA_MAX) / paper.K_P
    assert 0.9 * paper.REFERENCE_PX < offset < paper.REFERENCE_PX


@pytest.mark.parametrize("family", FAMILIES)
def test_family_tracks_run_in_the_env_with_the_lead(family):
    env = gym.make("AMRTrack-v0", track=f"{family}-3")
    lead = LeadCompensator()
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(lead.act(obs))
        assert env.observation_space.contains(obs) and math.isfinite(reward)
        if terminated or truncated:
            break
    assert info["s_m"] >= 0.0 and info["total_progress"] > 0.0


def test_tracks_command_writes_the_report(tmp_path, capsys):
    from amr_gym.cli import main

    args = ["--seeds", "2", "--samples", "1", "--controller-seeds", "0", "--out", str(tmp_path)]
    assert main(["tracks", *args]) == 0
    text = (tmp_path / "README.md").read_text()
    for family in FAMILIES:
        assert text.count(f"| `{family}` |") == 1  # the statistics (no laps asked for)
    for png in ("samples.png", "curvature.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))  # no temp file left behind
