"""CompiledRasterCameras (amr_gym.world.raster_batch) against the scalar camera:
``TrackCamera.measure(..., method="raster")`` robot by robot, equal with ``==``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import amr_gym  # noqa: F401  (registers the envs)
from amr_gym.plants.conditions import resolve_conditions
from amr_gym.world.camera import TrackCamera
from amr_gym.world.disturbances import DISTURBANCE_PRESETS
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


def _floored(rng: np.random.Generator, presets) -> list[TrackCamera]:
    """Cameras (nominal and drawn) on floors drawn from ``presets``."""
    cameras = []
    for cam in _cameras(rng):
        for preset in presets:
            other = cam.with_params(cam.params)
            seed = int(rng.integers(2**62))
            other.set_floor(DISTURBANCE_PRESETS[preset].from_seed(seed, cam.track))
            cameras.append(other)
    return cameras


@pytest.mark.parametrize("presets", [("paper",), ("strong", "mild")])
def test_drawn_floors_are_the_scalar_cameras(presets) -> None:
    """Shadows, flaws, gaps, light and noise: every frame as the scalar camera's."""
    rng = np.random.default_rng(len(presets))
    cameras = _floored(rng, presets)
    batch = CompiledRasterCameras(N, parallel=len(presets) > 1)  # both kernels
    compared, visible = _check(batch, cameras, rng, rounds=12)
    assert batch.compiled.all()
    assert compared > 400 and 0.3 * compared < visible < compared


def test_v3_randomized_tier_takes_the_compiled_path() -> None:
    """AMRTrack-v1 under ``conditions="randomized"`` (v3's tier c: drawn robots, cameras
    and "paper" floors): every frame of short rollouts, replayed through the batch, is the
    scalar camera's, and every camera is served compiled.
    """
    rng = np.random.default_rng(3)
    batch = CompiledRasterCameras(16)
    compared = visible = 0
    for k, track in enumerate(["generated-3", "sbend-4023", "figure8-4001"]):
        env = gym.make(
            "AMRTrack-v1", track=track, conditions="randomized", centroid_method="raster"
        )
        env.reset(seed=k)
        camera = env.unwrapped.sim.camera
        calls = []
        measure = camera.measure

        def recording(pose, s, lateral=0.0, method="fast", frame=0, measure=measure, calls=calls):
            result = measure(pose, s, lateral, method, frame)
            if method == "raster":
                calls.append((pose, s, lateral, frame, result))
            return result

        camera.measure = recording
        for _ in range(80):  # a rough P controller on the ground truth, with noise
            truth = env.unwrapped.sim.true_measurement.centroid_px
            dv = np.clip(-0.02 * (truth - 160.0) + rng.normal(0, 0.3), -2.0, 2.0)
            _, _, terminated, truncated, _ = env.step(np.array([dv], np.float32))
            if terminated or truncated:
                break
        env.close()
        assert camera.floor is not None and len(calls) >= 20
        for i in range(batch.num_envs):
            batch.set(i, camera)
        assert batch.compiled.all()
        for start in range(0, len(calls), batch.num_envs):
            chunk = calls[start : start + batch.num_envs]
            pad = batch.num_envs - len(chunk)
            x, y, theta = (
                np.array([getattr(c[0], a) for c in chunk] + [0.0] * pad)
                for a in "x y theta".split()
            )
            s, lateral = (np.array([c[j] for c in chunk] + [0.0] * pad) for j in (1, 2))
            frame = np.array([c[3] for c in chunk] + [0] * pad)
            active = np.arange(batch.num_envs) < len(chunk)
            centroid, area, seen = batch.measure(x, y, theta, s, lateral, frame, active)
            for i, (_, _, _, _, m) in enumerate(chunk):
                assert (centroid[i], area[i], seen[i]) == (m.centroid_px, m.area_px, m.visible)
                compared += 1
                visible += m.visible
    assert compared >= 100 and visible > 0.8 * compared


def test_what_the_kernels_do_not_cover_falls_back_per_robot(monkeypatch) -> None:
    """A supersampling other than 2 (the kernels average 2x2 blocks): those robots are
    measured by ``camera.measure`` itself, the others stay compiled.
    """
    from amr_gym.world import camera as camera_module

    rng = np.random.default_rng(5)
    cameras = _cameras(rng)[:6]
    batch = CompiledRasterCameras(N)
    monkeypatch.setattr(camera_module, "RASTER_SUPERSAMPLE", 3)
    for i in range(0, N, 2):
        batch.set(i, cameras[i % len(cameras)])
    monkeypatch.setattr(camera_module, "RASTER_SUPERSAMPLE", 2)
    for i in range(1, N, 2):
        batch.set(i, cameras[i % len(cameras)])
    assert batch.fallback.tolist() == [i % 2 == 0 for i in range(N)]
    monkeypatch.setattr(camera_module, "RASTER_SUPERSAMPLE", 3)  # the fallback's camera
    chosen = [cameras[i % len(cameras)] for i in range(N)]
    x, y, theta, s, lateral = _poses(rng, chosen)
    frame = np.arange(N)
    centroid, area, seen = batch.measure(x, y, theta, s, lateral, frame, np.ones(N, bool))
    for i in range(0, N, 2):
        pose = Pose(x[i], y[i], theta[i])
        m = chosen[i].measure(pose, s[i], lateral[i], method="raster", frame=i)
        assert (centroid[i], area[i], seen[i]) == (m.centroid_px, m.area_px, m.visible)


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
