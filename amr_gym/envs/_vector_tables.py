"""The per-track tables of a batch of robots, packed for the compiled batch kernels
(:mod:`amr_gym.plants._batch_kernels`), and the ``track=`` argument of the vector env.

Every unique track of a batch has one scalar :class:`~amr_gym.envs.amr_track.AMRTrackEnv`
(its plant does the resets, so a reset is the scalar code itself); its polyline and camera
tables are concatenated along their first axis, with offsets.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from amr_gym.plants._batch_kernels import Cameras, Tracks
from amr_gym.world.track import Track

_RANGE = re.compile(r"^generated-(\d+)\.\.(\d+)$")


def track_list(track, num_envs: int) -> list[str | Track]:
    """Sub-env ``i``'s track: a name or a :class:`Track` for all, a list cycled over the
    sub-envs, or the family ``"generated-A..B"`` (``generated-A`` to ``generated-B``
    inclusive, cycled).
    """
    if isinstance(track, (str, Track)):
        match = _RANGE.match(track) if isinstance(track, str) else None
        if match is None:
            items: list = [track]
        else:
            lo, hi = int(match.group(1)), int(match.group(2))
            if hi < lo:
                raise ValueError(f"empty track family {track!r}: expected generated-A..B, A <= B")
            items = [f"generated-{k}" for k in range(lo, hi + 1)]
    elif isinstance(track, Sequence) and not isinstance(track, (bytes, bytearray)):
        items = list(track)
        if not items:
            raise ValueError("track list is empty: give at least one track name or Track")
        for item in items:
            if not isinstance(item, (str, Track)):
                raise TypeError(f"track list items must be names or Tracks, got {item!r}")
    else:
        raise TypeError(
            "track must be a name, a Track, a list of them, or a family 'generated-A..B', "
            f"got {type(track).__name__}"
        )
    return [items[i % len(items)] for i in range(num_envs)]


def _key(track: str | Track):
    return track if isinstance(track, str) else id(track)


@dataclass
class PackedTracks:
    """The polyline (and camera) tables of the unique tracks, concatenated.

    Attributes:
        envs: one scalar env per unique track (their plants reset the robots).
        track_id: (N,) index into ``envs`` of each sub-env's track.
        tracks: their polyline tables, as the batch kernels take them.
        cameras: their camera tables (None: the plant has no camera).
    """

    envs: list
    track_id: np.ndarray
    tracks: Tracks
    cameras: Cameras | None


def pack_tracks(tracks: list[str | Track], make_env) -> PackedTracks:
    """Build ``make_env(track)`` once per unique track and pack their tables."""
    index: dict = {}
    envs: list = []
    track_id = np.empty(len(tracks), dtype=np.int64)
    for i, track in enumerate(tracks):
        key = _key(track)
        if key not in index:
            index[key] = len(envs)
            envs.append(make_env(track))
        track_id[i] = index[key]
    refs = [env.track.reference for env in envs]
    vertex_off = np.cumsum([0] + [r._vertex_table.shape[0] for r in refs]).astype(np.int64)
    segment_off = np.cumsum([0] + [r._segment_table.shape[0] for r in refs]).astype(np.int64)
    cameras = None
    if hasattr(envs[0].sim, "camera"):
        cameras = _pack_cameras([env.sim.camera for env in envs])
    table = Tracks(
        vertices=np.ascontiguousarray(np.concatenate([r._vertex_table for r in refs])),
        segments=np.ascontiguousarray(np.concatenate([r._segment_table for r in refs])),
        vertex_off=vertex_off,
        segment_off=segment_off,
        closed=np.array([r.closed for r in refs], dtype=np.bool_),
        length=np.array([r.length for r in refs], dtype=np.float64),
        lap_length=np.array([env.track.lap_length for env in envs], dtype=np.float64),
    )
    return PackedTracks(envs=envs, track_id=track_id, tracks=table, cameras=cameras)


def _pack_cameras(cameras) -> Cameras:
    """The per-track arguments of :func:`amr_gym.world._kernels.line_centroid` of every
    camera, packed; the camera itself (footprint, planes, homography, footprint radius)
    must be the same for all (each robot's rows of it are set at its reset).
    """
    args = [cam._kernel_args for cam in cameras]
    first = args[0]
    for other in args[1:]:
        for k in (5, 6, 7, 10):  # footprint, planes, homography, radius
            if not np.array_equal(other[k], first[k]):
                raise ValueError("every sub-env of a vector env must have the same camera")
    frame_off = np.cumsum([0] + [a[0].shape[0] for a in args]).astype(np.int64)
    return Cameras(
        edges=np.ascontiguousarray(np.concatenate([a[0] for a in args])),
        frames=np.ascontiguousarray(np.concatenate([a[1] for a in args])),
        frame_off=frame_off,
        s0=np.array([a[3] for a in args], dtype=np.float64),
        ds=np.array([a[4] for a in args], dtype=np.float64),
        max_curvature=np.array([a[8] for a in args], dtype=np.float64),
        margin=np.array([a[9] for a in args], dtype=np.float64),
    )
