"""``AMRTrack-v1``'s world per task: the generator of an episode's drawn world (its
conditions and its floor) from the reset seed *and* the track, the same in the scalar and
the vector env and in any process.

``AMRTrack-v0`` draws a world from a child generator of ``np_random`` alone, so every track
reset with seed ``s`` gets the same robot, motors, frames and floor. v1 mixes that child's
entropy with a stable digest of the track (its name and geometry, SHA-256: never Python's
``hash()``, which is salted per process), so that (track, seed) pairs give distinct worlds
and the same pair the same world.
"""

from __future__ import annotations

import hashlib
import struct
import weakref

import numpy as np

from amr_gym.world.track import Track

#: Words of the child's state and of the digest that seed a task's generator.
_WORDS = 4
_DIGESTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def track_digest(track: Track) -> tuple[int, ...]:
    """A stable digest of ``track`` (name, centre line's vertices, widths, start, zebra and
    dashes), as :data:`_WORDS` unsigned 32-bit words (computed once per track object).
    """
    cached = _DIGESTS.get(track)
    if cached is not None:
        return cached
    h = hashlib.sha256()
    h.update(track.name.encode("utf-8"))
    h.update(b"\0closed" if track.closed else b"\0open")
    centre = np.ascontiguousarray(track.centre.xy, dtype="<f8")
    h.update(struct.pack("<q", centre.shape[0]))
    h.update(centre.tobytes())
    zebra = float("nan") if track.zebra_s is None else float(track.zebra_s)
    numbers = (track.lane_width, track.line_width, track.dash_length, track.start_s, zebra)
    h.update(struct.pack("<5d", *numbers))
    words = tuple(int(w) for w in np.frombuffer(h.digest()[: 4 * _WORDS], dtype="<u4"))
    _DIGESTS[track] = words
    return words


def task_generator(rng: np.random.Generator, track: Track) -> np.random.Generator:
    """The generator of one draw of an episode's world on ``track``: the next child of
    ``rng`` (what v0's ``rng.spawn(1)[0]`` is; ``rng``'s own stream is not advanced)
    mixed with :func:`track_digest`.
    """
    child = rng.bit_generator.seed_seq.spawn(1)[0]  # type: ignore[attr-defined]
    entropy = [int(w) for w in child.generate_state(_WORDS, np.uint32)]
    return np.random.default_rng(np.random.SeedSequence(entropy + list(track_digest(track))))
