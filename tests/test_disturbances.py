"""Floor disturbances (issue 11, part 2): what a shadow, a bright flaw, a paint gap and
the light do to the raster and threshold centroids, determinism, and that the nominal
floor is unchanged bit for bit.

Reference values: the centroid of the visible paint computed independently from the line
polygon with half-plane clipping (:mod:`amr_gym.world.polygons`) and polygon moments in
the image (the fast path's arithmetic, not the raster's drawing), and the threshold
arithmetic ``220 (1 - darkness) > 128``.
"""

import json
import math
import zlib

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import amr_gym  # noqa: F401  (registers AMRTrack-v0)
from amr_gym.world.camera import PAINT_GRAY, THRESHOLD_GRAY, TrackCamera
from amr_gym.world.disturbances import (
    DISTURBANCE_PRESETS,
    DisturbanceParameters,
    FloorDisturbances,
    Patch,
    resolve_disturbances,
)
from amr_gym.world.polygons import apply_homography, clip_half_plane, polygon_moments
from amr_gym.world.tracks import make_track

STRAIGHT = make_track("straight")
S0 = STRAIGHT.start_s + 20.0
#: Raster against polygon arithmetic: the nominal raster path agrees with the exact one
#: within a pixel (tests/test_camera.py); on this straight line within a few tenths.
TOL_PX = 0.35


def camera_at(lateral=0.0, heading=0.0, floor=None):
    cam = TrackCamera(STRAIGHT)
    cam.set_floor(floor)
    return cam, STRAIGHT.reference.pose_at(S0, lateral, heading)


def shadow(centre, size, angle, darkness):
    return Patch("shadow", "rectangle", centre, size, angle, 1.0 - darkness, 0.0)


def visible_paint(cam, pose, *half_planes, extra=()):
    """Exact image moments (area, u, v) of the followed line in view, cut by world
    ``half_planes`` (the paint that stays), plus ``extra`` world polygons (bright flaws).
    """
    corners, planes, hom = cam.view(pose)
    pieces = [cam.line_polygon(S0, 1.5)] + list(extra)
    total, mu, mv = 0.0, 0.0, 0.0
    for k, poly in enumerate(pieces):
        for plane in planes + (list(half_planes) if k == 0 else []):
            poly = clip_half_plane(poly, *plane)
        area, u, v = polygon_moments(apply_homography(hom, poly))
        if area > 0:
            total, mu, mv = total + area, mu + area * u, mv + area * v
    return total, mu / total, mv / total


def edge_half_plane(patch):
    """The world half-plane beyond the +width edge of a big rectangle ``patch``."""
    n = np.array([-math.sin(patch.angle), math.cos(patch.angle)])
    return n[0], n[1], -(n @ patch.centre + 0.5 * patch.size[1])


def test_a_shadow_across_the_line_moves_the_raster_centroid_as_geometry_says():
    # A big dark shadow whose edge crosses the line obliquely ahead of the robot: only
    # the paint beyond the edge stays above the threshold. The robot is turned off the
    # line, so that the line crosses the image diagonally and both u and v move.
    pose = STRAIGHT.reference.pose_at(S0)
    angle = 0.6  # the edge's direction, radians from the line
    n = np.array([-math.sin(angle), math.cos(angle)])
    edge_point = np.array([pose.x + 0.25, pose.y])
    patch = shadow(tuple(edge_point - 1.0 * n), (4.0, 2.0), angle, darkness=0.8)
    floor = FloorDisturbances(seed=0, shadows=(patch,))
    cam, pose = camera_at(heading=0.15, floor=floor)
    nominal = TrackCamera(STRAIGHT).measure(pose, S0, 0.0, "raster")
    m = cam.measure(pose, S0, 0.0, "raster")
    area, u, v = visible_paint(cam, pose, edge_half_plane(patch))
    assert m.visible
    assert_allclose(m.centroid_px, u, atol=TOL_PX)
    assert_allclose(m.row_px, v, atol=TOL_PX)
    assert_allclose(m.area_px, area, rtol=0.03)
    assert abs(m.centroid_px - nominal.centroid_px) > 10 * TOL_PX  # it really moved
    assert abs(m.row_px - nominal.row_px) > 10 * TOL_PX
    assert m.area_px < 0.8 * nominal.area_px


@pytest.mark.parametrize("darkness, cut", [(0.3, False), (0.5, True)])
def test_a_shadow_cuts_the_line_only_when_paint_falls_below_the_threshold(darkness, cut):
    assert (PAINT_GRAY * (1 - darkness) <= THRESHOLD_GRAY) == cut
    pose = STRAIGHT.reference.pose_at(S0)
    patch = shadow((pose.x, pose.y), (3.0, 3.0), 0.0, darkness)  # over the whole view
    cam, pose = camera_at(floor=FloorDisturbances(seed=0, shadows=(patch,)))
    m = cam.measure(pose, S0, 0.0, "raster")
    nominal = TrackCamera(STRAIGHT).measure(pose, S0, 0.0, "raster")
    if cut:
        assert m.area_px == 0 and not m.visible
    else:  # the line stays; only its anti-aliased edge pixels fall below the threshold
        assert m.visible and 0.9 * nominal.area_px < m.area_px <= nominal.area_px
        assert_allclose(m.centroid_px, nominal.centroid_px, atol=TOL_PX)


def tape(centre, size, angle=0.0, brightness=200.0):
    return Patch("tape", "rectangle", centre, size, angle, 1.0, brightness)


def test_a_bright_flaw_in_the_segmentation_window_pulls_the_centroid_towards_it():
    # Tape 2 cm wide, 1 cm to the right of the line's right edge (the line is 5 cm wide),
    # 15-35 cm ahead: inside the 5 cm window, it passes the threshold (40 + 200 > 128).
    pose = STRAIGHT.reference.pose_at(S0)
    flaw = tape((pose.x + 0.25, pose.y - 0.025 - 0.01 - 0.01), (0.2, 0.02))
    cam, pose = camera_at(floor=FloorDisturbances(seed=0, flaws=(flaw,)))
    m = cam.measure(pose, S0, 0.0, "raster")
    area, u, v = visible_paint(cam, pose, extra=[flaw.polygon])
    line_only = visible_paint(cam, pose)
    assert_allclose(m.centroid_px, u, atol=TOL_PX)
    assert_allclose(m.area_px, area, rtol=0.03)
    assert u - line_only[1] > 10 * TOL_PX  # pulled right, towards the flaw


def test_a_flaw_outside_the_window_is_seen_by_threshold_only():
    pose = STRAIGHT.reference.pose_at(S0)
    flaw = tape((pose.x + 0.25, pose.y - 0.15), (0.2, 0.03))  # 15 cm to the right
    cam, pose = camera_at(floor=FloorDisturbances(seed=0, flaws=(flaw,)))
    plain = TrackCamera(STRAIGHT)
    assert cam.measure(pose, S0, 0.0, "raster") == plain.measure(pose, S0, 0.0, "raster")
    bright = cam.measure(pose, S0, 0.0, "threshold").centroid_px
    assert bright - plain.measure(pose, S0, 0.0, "threshold").centroid_px > 3.0


def test_a_gap_in_worn_paint_removes_its_area():
    pose = STRAIGHT.reference.pose_at(S0)
    gap = (S0 + 0.2, S0 + 0.3)  # 10 cm of line, 20-30 cm ahead of the axle
    cam, pose = camera_at(floor=FloorDisturbances(seed=0, gaps=np.array([gap])))
    m = cam.measure(pose, S0, 0.0, "raster")
    ahead = (1.0, 0.0, -(pose.x + 0.3))  # x >= gap end
    behind = (-1.0, 0.0, pose.x + 0.2)  # x <= gap start
    near_area, near_u, near_v = visible_paint(cam, pose, behind)
    far_area, far_u, far_v = visible_paint(cam, pose, ahead)
    total = near_area + far_area
    assert_allclose(m.area_px, total, rtol=0.03)
    assert_allclose(m.row_px, (near_area * near_v + far_area * far_v) / total, atol=TOL_PX)
    assert m.area_px < 0.85 * TrackCamera(STRAIGHT).measure(pose, S0, 0.0, "raster").area_px


@pytest.mark.parametrize("level, visible", [(0.55, False), (0.62, True)])
def test_a_dim_light_loses_the_line_below_the_threshold(level, visible):
    assert (PAINT_GRAY * level > THRESHOLD_GRAY + 0.5) == visible
    cam, pose = camera_at(floor=FloorDisturbances(seed=0, illumination=level))
    assert cam.measure(pose, S0, 0.0, "raster").visible == visible


def test_an_illumination_gradient_brightens_the_image_along_it():
    pose = STRAIGHT.reference.pose_at(S0)
    gradient = 0.5  # per metre, along the robot's heading (+x)
    floor = FloorDisturbances(seed=0, gradient=(gradient, 0.0), origin=(pose.x, pose.y))
    cam, pose = camera_at(floor=floor)
    image = cam.image(pose).astype(float)
    top, bottom = image[0, :40].mean(), image[-1, :40].mean()  # floor pixels, left edge
    fp = cam.footprint  # robot frame: rows 0 (far) and -1 (near)
    far, near = 0.5 * (fp[0, 0] + fp[1, 0]), 0.5 * (fp[2, 0] + fp[3, 0])
    assert_allclose(top, 40 * (1 + gradient * far), atol=1.0)
    assert_allclose(bottom, 40 * (1 + gradient * near), atol=1.0)


def test_pixel_noise_is_per_frame_and_deterministic():
    floor = DisturbanceParameters(pixel_noise=(5.0, 5.0)).draw(np.random.default_rng(0), STRAIGHT)
    cam, pose = camera_at(floor=floor)
    a, b, c = (cam.image(pose, frame=k).astype(int) for k in (0, 0, 1))
    assert np.array_equal(a, b)
    assert 3.0 < np.std(a - c) / math.sqrt(2) < 7.0  # independent frames, std about 5
    again, _ = camera_at(floor=floor)
    assert np.array_equal(again.image(pose, frame=1), c)


def test_same_seed_same_world_and_from_seed_recreates_it():
    params = DISTURBANCE_PRESETS["strong"]
    track = make_track("competition")
    a = params.draw(np.random.default_rng(7), track)
    b = params.draw(np.random.default_rng(7), track)
    c = params.from_seed(a.seed, track)
    assert a.describe() == b.describe() == c.describe()
    assert a.shadows and a.flaws and len(a.gaps)
    assert params.draw(np.random.default_rng(8), track).describe() != a.describe()


def test_presets_order_their_strength():
    rates = [
        (p.shadows_per_m, p.flaws_per_m, p.gaps_per_m)
        for p in (DISTURBANCE_PRESETS[k] for k in ("none", "mild", "paper", "strong"))
    ]
    assert rates[0] == (0.0, 0.0, 0.0) and not DISTURBANCE_PRESETS["none"].active
    for weaker, stronger in zip(rates, rates[1:], strict=False):
        assert all(w < s for w, s in zip(weaker, stronger, strict=True))


def rollout(n_steps=60, render=False, **kwargs):
    """Observations, centroids and rewards of a lead-driven rollout spanning a reset."""
    from amr_gym.baselines.classical import LeadCompensator

    env = gym.make("AMRTrack-v0", **kwargs)
    out = []
    for episode in range(2):
        obs, info = env.reset(seed=3 if episode == 0 else None)
        lead = LeadCompensator()
        for _ in range(n_steps):
            obs, reward, terminated, _, info = env.step(lead.act(np.array([info["centroid_px"]])))
            out.append((obs.copy(), info["centroid_px"], reward))
            if render:
                env.render()
            if terminated:
                break
    return out


def same(a, b):
    return len(a) == len(b) and all(
        np.array_equal(x[0], y[0]) and x[1:] == y[1:] for x, y in zip(a, b, strict=True)
    )


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"centroid_method": "raster"},
        {"centroid_method": "threshold", "obs_mode": "image"},
        {"start_offset_px": 30.0, "measurement_noise_px": 2.0},
    ],
)
def test_disturbances_off_is_bit_identical(kwargs):
    assert same(rollout(**kwargs), rollout(disturbances="none", **kwargs))
    assert same(rollout(**kwargs), rollout(disturbances=DisturbanceParameters(), **kwargs))


def test_the_env_draws_a_world_per_reset_without_changing_its_other_draws():
    kwargs = dict(centroid_method="raster", start_offset_px=30.0, measurement_noise_px=2.0)
    plain, disturbed = (
        gym.make("AMRTrack-v0", **kwargs),
        gym.make("AMRTrack-v0", disturbances="paper", **kwargs),
    )
    _, info0 = plain.reset(seed=11)
    _, info = disturbed.reset(seed=11)
    assert plain.unwrapped.sim.pose == disturbed.unwrapped.sim.pose  # same start offset
    state = plain.unwrapped.np_random.bit_generator.state
    assert disturbed.unwrapped.np_random.bit_generator.state == state
    world = info["disturbances"]
    assert json.loads(json.dumps(world)) == world  # JSON-able
    assert "disturbances" not in info0
    recreated = DISTURBANCE_PRESETS["paper"].from_seed(world["seed"], plain.unwrapped.track)
    assert recreated.describe() == world
    _, again = disturbed.reset()
    assert again["disturbances"]["seed"] != world["seed"]  # a new world every episode


def test_rendering_does_not_change_a_disturbed_rollout():
    kwargs = dict(centroid_method="raster", disturbances="strong", render_mode="rgb_array")
    assert same(rollout(**kwargs), rollout(render=True, **kwargs))


def test_render_shows_the_shadows():
    env = gym.make(
        "AMRTrack-v0", centroid_method="raster", disturbances="strong", render_mode="rgb_array"
    )
    env.reset(seed=0)
    disturbed = env.render()
    plain = gym.make("AMRTrack-v0", render_mode="rgb_array")
    plain.reset(seed=0)
    nominal = plain.render()
    floor = env.unwrapped._floor
    renderer = env.unwrapped._renderer
    x, y = floor.shadows[0].centre
    u, v = renderer.to_pixels(np.array([x, y]))
    assert disturbed[v, u].sum() < nominal[v, u].sum()


_ROLLOUT = """
import hashlib, numpy as np, gymnasium as gym, amr_gym
env = gym.make("AMRTrack-v0", obs_mode="image", centroid_method="raster", disturbances="strong")
obs, info = env.reset(seed=5)
digest = hashlib.sha256(repr(info["disturbances"]).encode())
for _ in range(40):
    obs, reward, terminated, _, info = env.step(np.array([0.2], dtype=np.float32))
    digest.update(obs.tobytes() + np.float64(info["centroid_px"]).tobytes())
    if terminated:
        break
print(digest.hexdigest())
"""


def test_same_seed_same_world_and_images_in_any_process(outputs_across_processes):
    digests = outputs_across_processes(_ROLLOUT)
    assert len(digests) == 1 and len(next(iter(digests))) == 64


def test_image_checksum_changes_with_the_floor():
    floor = DISTURBANCE_PRESETS["strong"].draw(np.random.default_rng(1), STRAIGHT)
    cam, pose = camera_at(floor=floor)
    plain, _ = camera_at()
    assert zlib.crc32(cam.image(pose).tobytes()) != zlib.crc32(plain.image(pose).tobytes())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"shadows_per_m": -0.1}, "shadows_per_m must be a finite number >= 0"),
        ({"flaws_per_m": math.nan}, "flaws_per_m must be a finite number >= 0"),
        ({"gaps_per_m": "1"}, "gaps_per_m must be a number"),
        ({"shadow_darkness": (0.5, 1.2)}, r"shadow_darkness must be .* in \[0.0, 1.0\]"),
        ({"shadow_darkness": (-0.1, 0.5)}, "shadow_darkness"),
        ({"shadow_darkness": (0.7, 0.3)}, "low <= high"),
        ({"shadow_length_m": (0.0, 1.0)}, r"shadow_length_m .* in \(0.0"),
        ({"flaw_brightness": (10.0, 300.0)}, "flaw_brightness"),
        ({"illumination": (0.0, 1.0)}, "illumination"),
        ({"illumination_gradient": (0.0, 0.9)}, "illumination_gradient"),
        ({"pixel_noise": 3.0}, r"pixel_noise must be a \(low, high\) tuple"),
        ({"flaw_kinds": ("stain", "oil")}, "flaw_kinds must be a non-empty tuple"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DisturbanceParameters(**kwargs)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"disturbances": "paperr"}, ValueError, "unknown disturbances preset 'paperr'"),
        ({"disturbances": 3}, TypeError, "disturbances must be None, a preset name"),
        ({"disturbances": "paper"}, ValueError, "centroid_method='fast' does not see them"),
        (
            {"disturbances": "paper", "plant": "identified"},
            ValueError,
            "disturbances need a plant with a camera",
        ),
    ],
)
def test_bad_env_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make("AMRTrack-v0", **kwargs)


def test_the_fast_plant_refuses_a_floor_it_cannot_see():
    from amr_gym.plants.kinematic import KinematicRobot

    robot = KinematicRobot(STRAIGHT)
    floor = FloorDisturbances(seed=0, illumination=0.5)
    with pytest.raises(ValueError, match="fast centroid does not see floor disturbances"):
        robot.set_floor(floor)
    robot.set_floor(FloorDisturbances(seed=0))  # an empty floor is fine
    assert resolve_disturbances(None) is None


def test_the_compiled_threshold_is_the_numpy_composition_thresholded():
    """The raster path's one-pass kernel against :meth:`FloorView.compose` (the image's
    path), pixel for pixel, on crops of a strongly disturbed floor.
    """
    from amr_gym.world import floor as floor_module

    track = make_track("competition")
    params = DisturbanceParameters(
        shadows_per_m=2.0,
        flaws_per_m=4.0,
        illumination=(0.9, 0.9),
        illumination_gradient=(0.05, 0.05),
        pixel_noise=(8.0, 8.0),
    )
    cam = TrackCamera(track)
    cam.set_floor(params.draw(np.random.default_rng(2), track))
    view = cam._floor_view()
    for s in (1.0, 9.0, 17.0):
        pose = track.reference.pose_at(s, 0.03, 0.1)
        base = TrackCamera(track).image(pose)[40:200, 60:260].copy()
        hom = cam.view(pose)[2]
        near = view._near(pose)
        assert near[0] or near[1]  # something to compose
        gray = view.compose(base, pose, hom, (60, 40), (1.0, 1.0), 7, near)
        mask = np.zeros(base.shape, np.uint8)
        mask[10:150, 20:180] = 1
        expected = (gray > floor_module._PASS) & (mask > 0)
        modulated, gains, light = view.modulation(base, pose, hom, (60, 40), (1.0, 1.0), near)
        field, ny, nx = view._noise_field(7)
        moments = floor_module._threshold_moments(
            modulated,
            floor_module._EMPTY_F64 if gains is None else gains,
            light,
            *floor_module._light_bounds(light, *base.shape),
            field,
            ny + 40,
            nx + 60,
            mask,
            floor_module._PASS,
            view._noise_max,
        )
        rows, cols = np.nonzero(expected)
        assert moments == (float(len(rows)), float(cols.sum()), float(rows.sum()))
        assert 100 < len(rows) < expected.size
