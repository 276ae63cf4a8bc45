"""CompiledRasterCameras (amr_gym.world.raster_batch) against the scalar camera:
``TrackCamera.measure(..., method="raster")`` robot by robot, equal with ``==``."""

from __future__ import annotations

import numpy as np
import pytest

from amr_gym.plants.conditions import resolve_conditions
from amr_gym.world.camera import TrackCamera
from amr_gym.world.families import family_track
from amr_gym.world.geometry import Pose
from amr_gym.world.raster_batch import CompiledRasterCameras
from amr_gym.world.tracks import make_track

N = 48


def _tracks():
    return [
        make_track("competition"),
        make_track("straight"),
        family_track("hairpin", 3),
        family_track("figure8", 1),
        family_track("open", 2),
        family_track("pro", 4),
    ]


def _cameras(rng: np.random.Generator) -> list[TrackCamera]:
    """Each track's nominal camera and cameras drawn by the ``randomized`` conditions."""
    cameras = []
    for track in _tracks():
        base = TrackCamera(track)
        cameras.append(base)
        for _ in range(2):
            world = resolve_conditions("randomized").draw(rng, None, None, track)
            if world.camera is not None:
                cameras.append(base.with_params(world.camera))
    return cameras


def _poses(rng: np.random.Generator, cameras: list[TrackCamera]):
    """Poses on the line, offset, turned, near losing it and lost, with their foot points."""
    x, y, theta, s, lateral = (np.zeros(len(cameras)) for _ in range(5))
    for i, cam in enumerate(cameras):
        ref = cam.track.reference
        offset = rng.choice([0.0, rng.normal(0, 0.03), rng.normal(0, 0.2), rng.uniform(-1, 1)])
        turn = rng.choice([0.0, rng.normal(0, 0.2), rng.normal(0, 0.6), rng.uniform(-3, 3)])
        pose = ref.pose_at(rng.uniform(0, ref.length), offset, turn)
        local = ref.local_coordinates(pose)
        x[i], y[i], theta[i], s[i], lateral[i] = pose.x, pose.y, pose.theta, local.s, local.lateral
    return x, y, theta, s, lateral


def _check(batch, cameras, rng, rounds: int) -> tuple[int, int]:
    """Measure ``rounds`` batches of random poses both ways; (frames compared, visible)."""
    compared = visible = 0
    for _ in range(rounds):
        chosen = [cameras[j] for j in rng.integers(0, len(cameras), N)]
        for i, cam in enumerate(chosen):
            batch.set(i, cam)
        x, y, theta, s, lateral = _poses(rng, chosen)
        frame = rng.integers(0, 2000, N)
        active = rng.random(N) < 0.9
        before = [a.copy() for a in batch.measure(x, y, theta, s, lateral, frame, ~active)]
        centroid, area, seen = batch.measure(x, y, theta, s, lateral, frame, active)
        for i in range(N):
            if not active[i]:  # inactive: left as the previous call left it
                assert (centroid[i], area[i], seen[i]) == (before[0][i], before[1][i], before[2][i])
                continue
            pose = Pose(x[i], y[i], theta[i])
            m = chosen[i].measure(pose, s[i], lateral[i], method="raster", frame=int(frame[i]))
            assert (centroid[i], area[i], seen[i]) == (m.centroid_px, m.area_px, m.visible), i
            compared += 1
            visible += m.visible
    return compared, visible


def test_nominal_floor_is_the_scalar_cameras() -> None:
    rng = np.random.default_rng(21)
    cameras = _cameras(rng)
    batch = CompiledRasterCameras(N)
    compared, visible = _check(batch, cameras, rng, rounds=12)
    assert batch.compiled.all()
    assert compared > 400 and 0.3 * compared < visible < compared  # seen and lost frames


def test_errors_are_specific() -> None:
    batch = CompiledRasterCameras(2)
    with pytest.raises(ValueError, match="at least 1"):
        CompiledRasterCameras(0)
    with pytest.raises(IndexError, match="out of range"):
        batch.set(2, TrackCamera(make_track("straight")))
    with pytest.raises(TypeError, match="TrackCamera"):
        batch.set(0, "camera")
    zeros = np.zeros(2)
    with pytest.raises(RuntimeError, match="no camera"):
        batch.measure(zeros, zeros, zeros, zeros, zeros, np.zeros(2, np.int64), np.ones(2, bool))
    with pytest.raises(ValueError, match="shape"):
        batch.measure(np.zeros(3), zeros, zeros, zeros, zeros, np.zeros(2, np.int64), zeros)
