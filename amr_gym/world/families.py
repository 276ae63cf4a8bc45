"""Seeded families of tracks: ``<family>-<seed>`` for every name of :data:`FAMILY_SPECS`.

Each family is a generator of centre-line pieces (:mod:`amr_gym.world.roads`) that draws
everything from ``np.random.default_rng([seed, attempt, key])`` (``key`` a fixed number
per family): the same seed gives the same track in any process. A draw that breaks a
validity rule (:func:`amr_gym.world.roads.problems`: closure, curvature bounds, the road
overlapping itself) is discarded and the next ``attempt`` is drawn, so a seed always names
one valid track. Curvatures below are those of the followed (right-hand limit) line,
positive turning left. Right turns are bounded by :data:`~amr_gym.world.roads.KAPPA_MAX`
(0.75 1/m); on a left turn the followed line is the outer one, and a left turn's range is
scaled down to end at :func:`~amr_gym.world.roads.left_turn_limit` (0.5 1/m).

- ``sbend``: a loop of 3-5 corners one way with 1-3 S-bends (a counter-turn and back)
  or chicanes (-a/2, a, -a/2 within a few metres): left and right turns in every lap.
- ``hairpin``: a left and a right hairpin in a row (150-180 deg at 0.55-0.75 1/m, the
  left one's range scaled to its limit), closed by three gentler corners.
- ``straights``: a polygon of 4-9 m straights and sharp corners (0.5-0.75 1/m) entered
  with no transition curve.
- ``clothoid``: corners whose radius varies all the way through (clothoid in, a spiral
  from one curvature to another, clothoid out), sometimes with a counter-turn.
- ``figure8``: two lobes of opposite turn, each two or three arcs with straights between,
  whose diagonals cross at 40-100 deg.
- ``open``: an open road for step tests, a 4-8 m straight approach then lane changes
  (a lateral step of the line) and single curves, about 40 m.
- ``pro``: PRO-style figure-8s like ``competition``: circular loops of centre radius
  2.1-2.7 m with clothoid transitions, a zebra at the crossing, the robot starting 1 m
  before it, the painted road within the 16.7 m x 6.95 m floor.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from amr_gym.world.geometry import Pose
from amr_gym.world.roads import (
    LANE_WIDTH_M,
    LINE_WIDTH_M,
    Piece,
    Road,
    build,
    centre_curvature,
    close_loop,
    clothoid,
    end_pose,
    left_turn_limit,
    problems,
    turn,
)
from amr_gym.world.track import Track

#: Draws per seed before giving up (never reached over the tested seeds).
MAX_ATTEMPTS = 200
#: Largest length the closure may add to a loop, metres.
_MAX_CLOSURE_M = 25.0
#: The PRO floor (the competition's): 16.7 m x 6.95 m.
PRO_FLOOR_M = (16.7, 6.95)

_DEG = math.pi / 180.0


def _kappa(rng: np.random.Generator, lo: float, hi: float, sign: float) -> float:
    """A followed-line curvature magnitude uniform in [lo, hi]; for a left turn the range
    is scaled down to end at :func:`~amr_gym.world.roads.left_turn_limit` if it passes it.
    """
    k = rng.uniform(lo, hi)
    return k * min(1.0, left_turn_limit() / hi) if sign > 0 else k


def _corner(rng, angle, lo, hi, clothoid_max=0.0) -> list[Piece]:
    sign = math.copysign(1.0, angle)
    k = _kappa(rng, lo, hi, sign)
    return turn(angle, k, *rng.uniform(0.0, clothoid_max, size=2))


def _split(rng, total: float, n: int, floor: float) -> np.ndarray:
    """``n`` positive angles summing to ``total``, each at least ``floor``."""
    w = rng.uniform(0.5, 1.5, size=n)
    return floor + (total - n * floor) * w / w.sum()


def _loop(rng, turns: list[list[Piece]], straight: tuple[float, float]) -> Road | None:
    """A loop: a straight before each turn (lengths uniform in ``straight``, the first
    one 1 m longer: the robot starts 0.2 m into it), closed by lengthening two of them.
    """
    pieces: list[Piece] = []
    straights = []
    for t in turns:
        straights.append(len(pieces))
        pieces.append((rng.uniform(*straight) + (0.0 if pieces else 1.0), 0.0))
        pieces += t
    closed = close_loop(pieces, straights, Pose(0.0, 0.0, 0.0), _MAX_CLOSURE_M)
    if closed is None:
        return None
    return Road(tuple(closed), closed=True, start_s=0.2)


def _direction(rng: np.random.Generator) -> float:
    """+1 (anticlockwise) or -1, drawn first: turns are drawn on the followed line, whose
    curvature limits depend on the side (a mirrored road would break them).
    """
    return 1.0 if rng.random() < 0.5 else -1.0


def sbend(rng: np.random.Generator) -> Road | None:
    """Corners one way, S-bends (a counter-turn and back) and chicanes both ways."""
    d = _direction(rng)
    corners = list(_split(rng, 2.0 * math.pi, int(rng.integers(3, 6)), 40 * _DEG))
    turns = [_corner(rng, d * a, 0.3, 0.6, 0.5) for a in corners]
    for _ in range(int(rng.integers(1, 4))):
        a = rng.uniform(30, 80) * _DEG
        if rng.random() < 0.5:  # S-bend: out and back
            extra = [_corner(rng, -d * a, 0.3, 0.6, 0.5), _corner(rng, d * a, 0.3, 0.6, 0.5)]
        else:  # chicane: a, -2a, a within a few metres
            extra = [_corner(rng, d * s * a, 0.4, 0.7, 0.2) for s in (-0.5, 1.0, -0.5)]
        at = int(rng.integers(0, len(turns) + 1))
        turns[at:at] = extra
    return _loop(rng, turns, (0.3, 2.0))


def hairpin(rng: np.random.Generator) -> Road | None:
    """A left and a right hairpin in a row (a zigzag), closed by three corners."""
    d = _direction(rng)
    h1, h2 = rng.uniform(150, 180, size=2) * _DEG
    turns = [_corner(rng, d * h1, 0.55, 0.75, 0.3), _corner(rng, -d * h2, 0.55, 0.75, 0.3)]
    rest = 2.0 * math.pi - h1 + h2
    turns += [_corner(rng, d * a, 0.3, 0.5, 0.5) for a in _split(rng, rest, 3, 60 * _DEG)]
    return _loop(rng, turns, (1.0, 3.0))


def straights(rng: np.random.Generator) -> Road | None:
    """A polygon of long straights and sharp corners with no transition curve."""
    d = _direction(rng)
    corners = _split(rng, 2.0 * math.pi, int(rng.integers(3, 6)), 50 * _DEG)
    turns = [_corner(rng, d * a, 0.5, 0.75) for a in corners]
    return _loop(rng, turns, (4.0, 9.0))


def _spiral_corner(rng, angle: float) -> list[Piece]:
    """Curvature 0 -> k1 (clothoid), k1 -> k2 (a spiral), k2 -> 0 (clothoid)."""
    sign = math.copysign(1.0, angle)
    k1, k2 = (abs(centre_curvature(sign * _kappa(rng, 0.15, 0.7, sign))) for _ in range(2))
    le, lx = rng.uniform(1.0, 4.0, size=2)
    spiral = (2.0 * abs(angle) - le * k1 - lx * k2) / (k1 + k2)
    if spiral < 0.0:
        f = 2.0 * abs(angle) / (le * k1 + lx * k2)
        le, lx, spiral = le * f, lx * f, 0.0
    pieces = clothoid(0.0, k1, le) + clothoid(k1, k2, spiral) + clothoid(k2, 0.0, lx)
    return [(length, sign * k) for length, k in pieces]


def clothoids(rng: np.random.Generator) -> Road | None:
    """Corners whose radius varies all the way through, and sometimes a counter-turn."""
    d = _direction(rng)
    n = int(rng.integers(3, 6))
    counter = rng.uniform(30, 70) * _DEG if rng.random() < 0.5 else 0.0
    angles = _split(rng, 2.0 * math.pi + counter, n, 50 * _DEG)
    turns = [_spiral_corner(rng, d * a) for a in angles]
    if counter:
        turns.insert(int(rng.integers(1, n)), _spiral_corner(rng, -d * counter))
    return _loop(rng, turns, (0.3, 2.0))


def _eight(rng, alpha: float, lobes: tuple[list[Piece], list[Piece]], diag: float) -> Road | None:
    """A figure-8 through the origin along heading ``-alpha``: half a diagonal, the left
    lobe, the other diagonal, the right lobe, the rest of the first diagonal. Closed by
    lengthening the diagonals (or the lobes' straights); the crossing is found after.
    """
    pieces: list[Piece] = [(0.5 * diag, 0.0), *lobes[0], (diag, 0.0), *lobes[1], (0.5 * diag, 0.0)]
    straights = [i for i, (_, k) in enumerate(pieces[:-1]) if k == 0.0]
    start = Pose(0.0, 0.0, -alpha)
    closed = close_loop(pieces, straights, start, _MAX_CLOSURE_M)
    if closed is None:
        return None
    a0, b0 = _pose_before(closed, start, 0), _pose_before(closed, start, len(lobes[0]) + 1)
    da = np.array([math.cos(a0.theta), math.sin(a0.theta)])
    db = np.array([math.cos(b0.theta), math.sin(b0.theta)])
    rhs = np.array([b0.x - a0.x, b0.y - a0.y])
    t = np.linalg.solve(np.column_stack([da, -db]), rhs)
    angle = abs(math.remainder(b0.theta - a0.theta, math.pi))
    first, last = closed[0][0], closed[-1][0]
    if not (-last < t[0] < first and 0.0 < t[1] < closed[len(lobes[0]) + 1][0]):
        return None  # the diagonals cross outside their straights
    if angle < 40 * _DEG:
        return None  # too flat a crossing
    x, y = a0.x + t[0] * da[0], a0.y + t[0] * da[1]
    s_cross = t[0] if t[0] >= 0.0 else sum(p[0] for p in closed) + t[0]
    return Road(tuple(closed), closed=True, start=start, crossing=(x, y, angle), zebra_s=s_cross)


def _pose_before(pieces: list[Piece], start: Pose, index: int) -> Pose:
    return end_pose(pieces[:index], start)


def figure8(rng: np.random.Generator) -> Road | None:
    """Two lobes of opposite turn, each two or three arcs with straights between."""
    alpha = rng.uniform(20, 50) * _DEG
    lobes = []
    for sign in (1.0, -1.0):
        sweep = math.pi + 2.0 * alpha
        parts = _split(rng, sweep, int(rng.integers(2, 4)), 30 * _DEG)
        lobe: list[Piece] = []
        for j, a in enumerate(parts):
            if j:
                lobe.append((rng.uniform(0.0, 1.5), 0.0))
            lobe += _corner(rng, sign * a, 0.25, 0.6, 0.4)
        lobes.append(lobe)
    road = _eight(rng, alpha, (lobes[0], lobes[1]), rng.uniform(6.0, 10.0))
    if road is None:
        return None
    return Road(road.pieces, closed=True, start=road.start, crossing=road.crossing, start_s=0.0)


def pro(rng: np.random.Generator) -> Road | None:
    """The competition's road redrawn: circular loops (centre radius 2.1-2.7 m) with
    clothoid transitions, a zebra crossing at the centre, the robot starting 1 m before
    it, inside the PRO floor.
    """
    r1, r2 = rng.uniform(2.1, 2.7, size=2)
    half = LANE_WIDTH_M + 0.5 * LINE_WIDTH_M
    room = PRO_FLOOR_M[0] - r1 - r2 - 2.0 * half
    if 2.0 * max(r1, r2) + 2.0 * half > PRO_FLOOR_M[1]:
        return None
    d = rng.uniform(0.8 * room, room)  # distance between the loops' centres
    alpha = math.asin((r1 + r2) / d)
    sweep = math.pi + 2.0 * alpha
    lobes = []
    for sign, r in ((1.0, r1), (-1.0, r2)):
        kc = 1.0 / r
        k_ref = kc / (1.0 + sign * kc * LANE_WIDTH_M)  # outer line left, inner line right
        lobes.append(turn(sign * sweep, k_ref, *rng.uniform(0.0, 1.5, size=2)))
    diag = 0.8 * math.sqrt(d * d - (r1 + r2) ** 2)
    road = _eight(rng, alpha, (lobes[0], lobes[1]), diag)
    if road is None:
        return None
    track = build("pro", road)
    lines = np.vstack([track.left_line.xy, track.reference.xy])
    if np.any(np.ptp(lines, axis=0) + LINE_WIDTH_M > np.array(PRO_FLOOR_M)):
        return None
    # The crossing is on the first or the last piece, a straight: there arc lengths on the
    # centre and the followed line differ by a constant (0, or the difference of lengths).
    at = road.zebra_s
    assert at is not None  # a pro road has its zebra
    if at > road.pieces[0][0]:
        at += track.reference.length - track.centre.length
    start_s = track.reference.wrap_s(at - 1.0)
    return Road(road.pieces, True, road.start, road.crossing, road.zebra_s, start_s)


def open_road(rng: np.random.Generator) -> Road | None:
    """A straight approach of 4-8 m, then lane changes (two opposite turns: a lateral step
    of the line) and single curves between straights; the heading stays within 80 deg of
    the start's, so the road never turns back on itself.
    """
    pieces: list[Piece] = [(rng.uniform(4.0, 8.0), 0.0)]
    heading = 0.0
    while sum(p[0] for p in pieces) < 40.0:
        if rng.random() < 0.5:  # lane change
            a = rng.uniform(10, 35) * _DEG
            s = math.copysign(1.0, rng.uniform(-1, 1))
            pieces += _corner(rng, s * a, 0.2, 0.6)
            pieces.append((rng.uniform(0.0, 1.5), 0.0))
            pieces += _corner(rng, -s * a, 0.2, 0.6)
        else:
            a = rng.uniform(-60, 60) * _DEG
            a = float(np.clip(heading + a, -80 * _DEG, 80 * _DEG) - heading)
            if abs(a) > 5 * _DEG:
                pieces += _corner(rng, a, 0.2, 0.6, 0.5)
                heading += a
        pieces.append((rng.uniform(2.0, 6.0), 0.0))
    return Road(tuple(pieces), closed=False, start_s=1.0)


#: The generator of each family, by name (the order of :data:`FAMILY_SPECS`' keys is the
#: order :data:`amr_gym.world.tracks.FAMILIES` lists them).
FAMILY_SPECS: dict[str, Callable[[np.random.Generator], Road | None]] = {
    "sbend": sbend,
    "hairpin": hairpin,
    "straights": straights,
    "clothoid": clothoids,
    "figure8": figure8,
    "open": open_road,
    "pro": pro,
}
#: Per-family number mixed into the seed (fixed: adding a family changes no other).
_KEYS = {"sbend": 1, "hairpin": 2, "straights": 3, "clothoid": 4, "figure8": 5, "open": 6, "pro": 7}


def family_track(family: str, seed: int) -> Track:
    """The track ``"<family>-<seed>"``: the first valid draw of ``family`` for ``seed``.

    Raises:
        ValueError: for an unknown family or a seed that is not an integer >= 0.
    """
    return family_draw(family, seed)[0]


def family_draw(family: str, seed: int) -> tuple[Track, Road, int]:
    """:func:`family_track`, with the road it was built from and the attempt that gave it
    (the sub-seed ``[seed, attempt, key]``).
    """
    if family not in FAMILY_SPECS:
        raise ValueError(f"unknown family {family!r}: expected one of {', '.join(FAMILY_SPECS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    name = f"{family}-{int(seed)}"
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed), attempt, _KEYS[family]])
        road = FAMILY_SPECS[family](rng)
        if road is None:
            continue
        track = build(name, road)
        if not problems(track, road):
            return track, road, attempt
    raise RuntimeError(f"no valid draw of {name} in {MAX_ATTEMPTS} attempts")  # pragma: no cover
