"""The camera image's polygon geometry in one compiled call (amr_gym/world/_image_kernels.py)
against the numpy path it replaced: the same clipped vertices in the same order, and the
same images bit for bit, on the nominal floor, the paper's disturbances and protocol v3's
randomised worlds, at the image observation's size and the camera's own."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from amr_gym.world._image_kernels import clip_ordered
from amr_gym.world.painted import FLOOR_GRAY, PAINT_GRAY
from amr_gym.world.polygons import (
    apply_homography,
    clip_half_plane,
    fill_polygon,
    fill_polygons,
    plane_to_world,
)


def _reference_image(camera, pose, size=None, frame=0):
    """``TrackCamera.image`` as it was: one numpy clip, projection and fill per polygon
    (and the same for the floor's gaps), then the floor's ``compose``."""
    width, height = size or (camera.params.width_px, camera.params.height_px)
    scale = np.array([width / camera.params.width_px, height / camera.params.height_px])
    gray = np.full((height, width), FLOOR_GRAY, np.uint8)
    ct, st = math.cos(pose.theta), math.sin(pose.theta)
    front = plane_to_world(camera.near_plane, ct, st, pose.x, pose.y)
    hom = camera.view(pose)[2]
    for poly in camera.markings_near(pose):
        poly = clip_half_plane(poly, *front)
        if len(poly) >= 3:
            fill_polygon(gray, apply_homography(hom, poly) * scale, PAINT_GRAY, antialias=True)
    view = camera._floor_view()
    if view is None:
        return gray
    near = view._near(pose)
    to_image = np.diag([scale[0], scale[1], 1.0]) @ hom
    for poly in near[2]:
        poly = clip_half_plane(poly, *front)
        if len(poly) >= 3:
            fill_polygon(gray, apply_homography(to_image, poly), FLOOR_GRAY, antialias=True)
    out = view.compose(gray, pose, hom, (0, 0), tuple(scale), frame, near)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _polygon(rng, n):
    """A star-shaped (often concave) polygon of ``n`` vertices around the origin."""
    angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
    radii = rng.uniform(0.2, 1.0, n)
    return np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)


def test_clip_keeps_the_numpy_vertices_in_their_order():
    """Every crossing pattern (all in, all out, one run, several runs of a concave
    polygon, a run wrapping past the last vertex): the same array, order included."""
    rng = np.random.default_rng(0)
    cases = 0
    for _ in range(2000):
        poly = _polygon(rng, int(rng.integers(3, 12)))
        a, b = rng.normal(size=2)
        c = float(rng.uniform(-1.0, 1.0))
        want = clip_half_plane(poly, float(a), float(b), c)
        got = clip_ordered(poly, float(a), float(b), c)
        assert got.shape == want.shape and np.array_equal(got, want)
        cases += 0 < len(want) != len(poly)
    assert cases > 500  # most draws cut the polygon


def test_fill_polygons_is_the_loop_of_fill_polygon():
    """Polygons far outside the image (the guard band clips them), partly behind the
    near plane, tiny, or empty after a clip: the same pixels as the per-polygon loop."""
    rng = np.random.default_rng(1)
    hom = np.array([[90.0, 10.0, 40.0], [5.0, 80.0, 30.0], [0.01, 0.02, 1.0]])
    for _ in range(200):
        polys = [_polygon(rng, int(rng.integers(3, 10))) * rng.uniform(0.1, 20.0)
                 + rng.normal(0.0, 3.0, 2) for _ in range(int(rng.integers(0, 6)))]  # fmt: skip
        plane = (float(rng.normal()), float(rng.normal()), float(rng.normal()))
        scale = (float(rng.uniform(0.2, 1.5)), float(rng.uniform(0.2, 1.5)))
        want = np.full((60, 80), 40, np.uint8)
        for poly in polys:
            clipped = clip_half_plane(poly, *plane)
            if len(clipped) >= 3:
                uv = apply_homography(hom, clipped) * np.array(scale)
                fill_polygon(want, uv, 220, antialias=True)
        got = np.full((60, 80), 40, np.uint8)
        fill_polygons(got, polys, plane, hom, scale, 220)
        assert np.array_equal(got, want)


SETTINGS = [
    ("AMRTrack-v0", {}),
    ("AMRTrack-v0", {"centroid_method": "raster", "disturbances": "paper"}),
    ("AMRTrack-v0", {"centroid_method": "raster", "disturbances": "strong"}),
    ("AMRTrack-v1", {"conditions": "randomized", "centroid_method": "raster"}),
]


@pytest.mark.parametrize(("env_id", "kwargs"), SETTINGS)
def test_images_of_real_episodes_are_the_numpy_images(env_id, kwargs):
    """A robot weaving about the line (the P controller plus a swing; markings reach past
    the image, so the guard band clips): every frame's image at the observation's size
    and at the camera's own equals the numpy path's, up to 120 frames a track."""
    from amr_gym.envs.amr_track import IMAGE_OBS_SIZE

    frames = 0
    for track, seed in (("competition", 0), ("generated-1000", 3)):
        env = gym.make(env_id, track=track, obs_mode="image", **kwargs)
        obs, info = env.reset(seed=seed)
        sim = env.unwrapped.sim
        for step in range(120):
            frame = sim._frames[0]
            pose, index = frame[0], frame[4]
            want = _reference_image(sim.camera, pose, IMAGE_OBS_SIZE, index)
            assert np.array_equal(obs[:, :, 0], want)
            frames += 1
            if step % 10 == 0:
                full = sim.camera.image(pose, None, index)
                assert np.array_equal(full, _reference_image(sim.camera, pose, None, index))
            dv = 0.0015 * (160.0 - info["centroid_px"]) + 0.05 * math.sin(step / 7.0)
            obs, _, terminated, truncated, info = env.step(np.array([dv], dtype=np.float32))
            if terminated or truncated:  # the strong floor can lose the line (v0)
                break
        env.close()
    assert frames >= 100
