"""Building blocks of the track families (:mod:`amr_gym.world.families`): turns as pieces of
constant curvature, loops closed exactly by lengthening straights, and the validity check
every generated track passes.

A road is a list of pieces ``(length, curvature)`` of its *centre line*, the format of
:func:`~amr_gym.world.geometry.integrate_segments`. Curvatures are chosen on the *followed
line* (the right-hand limit line, one lane width right of the centre, see
:mod:`amr_gym.world.track`) and converted: an offset ``-w`` maps a centre curvature
``kc`` to ``kc / (1 + kc w)``, so ``kc = k / (1 - k w)``. A clothoid (curvature linear in
arc length) is a chain of short arcs with the curvature of each one's midpoint: its turn is
then exactly ``length * (k0 + k1) / 2``, as the continuous clothoid's.

The bounds (why they are what they are):

- :data:`KAPPA_MAX`, the largest |curvature| of the followed line, 1/m. The camera looks
  at the floor from 0.107 m to 0.473 m ahead of the axle, 0.51 m wide at the far edge
  (``CameraParameters().footprint``). A robot exactly on a circle of radius R sees the
  line leave the image's side at the far edge when ``R - sqrt(R^2 - 0.473^2)`` reaches
  the half width less the line's half width (0.231 m): R = 0.60 m, 1.67 1/m. That is what
  the robot could follow with a perfect controller. The paper's controllers (the P and
  the lead) share the DC gain K_P = 0.0015 V/px; holding a curve of curvature k takes
  ``dV = k b (V_nominal - dead_zone) / 2`` (``RobotParameters.curvature_voltage``,
  0.308 V per 1/m, 9 % of the 3.5 V action range at 1 1/m), hence a centroid offset
  ``dV / K_P`` = 205 px per 1/m: the line reaches the image's edge (160 px) at 0.78 1/m.
  The bound, 0.75 1/m, sits just below that: every track can be held in steady state by a
  controller with the paper's loop gain, with hairpins close to where it cannot.
- :data:`INNER_RADIUS_MIN`: the inner limit line of every curve keeps a radius of at least
  0.5 m (10 line widths), so each painted strip is a simple polygon and the inner lane is
  a lane. On a left turn the followed line is the outer one, 1.5 m further out: left turns
  are bounded by ``1 / (INNER_RADIUS_MIN + 2 w)`` = 0.5 1/m (:func:`left_turn_limit`).
- :data:`CLEARANCE_M`: two parts of the road that are not neighbours along it keep this
  much floor between their outer lines (except at a figure-8's crossing).
- Closure: a loop's last point meets its first within :data:`CLOSURE_TOL_M` and its
  heading within :data:`CLOSURE_TOL_RAD`.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from amr_gym.world.geometry import Polyline, Pose, integrate_segments, piece_end, wrap_angle
from amr_gym.world.track import SAMPLE_SPACING_M, Track

#: Lane width of every family, metres (the PRO rules' 0.75 m, as the built-in tracks).
LANE_WIDTH_M = 0.75
#: Width of the painted lines, metres (as :class:`~amr_gym.world.track.Track`'s default).
LINE_WIDTH_M = 0.05
#: Largest |curvature| of the followed line on any family track, 1/m (module docstring).
KAPPA_MAX = 0.75
#: Smallest radius of a curve's inner limit line, metres (module docstring).
INNER_RADIUS_MIN = 0.5
#: Floor between the outer lines of two non-neighbouring parts of a road, metres.
CLEARANCE_M = 0.3
#: Largest distance between a loop's end and its start, metres.
CLOSURE_TOL_M = 1e-6
#: Largest heading difference between a loop's end and its start, radians.
CLOSURE_TOL_RAD = 1e-9
#: Length of one arc of a clothoid chain, metres (five samples).
CLOTHOID_STEP_M = 0.1
#: Spacing of the points the self-intersection check compares, metres.
_CHECK_SPACING_M = 0.1

Piece = tuple[float, float]


def left_turn_limit(lane_width: float = LANE_WIDTH_M) -> float:
    """The largest curvature of the followed (outer) line on a left turn, 1/m."""
    return 1.0 / (INNER_RADIUS_MIN + 2.0 * lane_width)


def centre_curvature(kappa: float, lane_width: float = LANE_WIDTH_M) -> float:
    """The centre line's curvature whose right-hand limit line has curvature ``kappa``
    (signed: the followed line is the outer one on a left turn, the inner one on a right).
    """
    return kappa / (1.0 - kappa * lane_width)


def turn(angle: float, kappa: float, entry: float = 0.0, exit: float = 0.0) -> list[Piece]:
    """Centre-line pieces turning by ``angle`` (signed, radians) at followed-line
    curvature ``|kappa|``, entered and left along clothoids of ``entry`` and ``exit``
    metres (shortened if the turn is too small for them).
    """
    kc = centre_curvature(math.copysign(kappa, angle))
    need = 0.5 * (entry + exit) * abs(kc)
    if need > 0.8 * abs(angle):
        entry, exit = (x * 0.8 * abs(angle) / need for x in (entry, exit))
    pieces = clothoid(0.0, kc, entry)
    pieces.append(((abs(angle) - 0.5 * (entry + exit) * abs(kc)) / abs(kc), kc))
    return pieces + clothoid(kc, 0.0, exit)


def clothoid(k0: float, k1: float, length: float) -> list[Piece]:
    """A clothoid from centre curvature ``k0`` to ``k1`` over ``length`` metres, as arcs."""
    if length <= 0.0:
        return []
    n = max(1, math.ceil(length / CLOTHOID_STEP_M))
    return [(length / n, k0 + (k1 - k0) * (j + 0.5) / n) for j in range(n)]


def end_pose(pieces: list[Piece], start: Pose) -> Pose:
    """The pose after ``pieces`` from ``start``, with the arithmetic of
    :func:`~amr_gym.world.geometry.integrate_segments`.
    """
    x, y, h = start.x, start.y, start.theta
    for length, kappa in pieces:
        x, y, h = piece_end(x, y, h, length, kappa)
    return Pose(x, y, h)


def close_loop(
    pieces: list[Piece], straights: list[int], start: Pose, max_added: float
) -> list[Piece] | None:
    """Close a loop whose pieces already turn by a multiple of 2 pi: lengthen two of the
    ``straights`` (indices into ``pieces``) so that the end meets the start. The pair that
    adds the least length is taken; None if no pair closes it within ``max_added`` metres.
    """
    end = end_pose(pieces, start)
    err = np.array([end.x - start.x, end.y - start.y])
    headings = []
    h = start.theta
    for i, (length, kappa) in enumerate(pieces):
        if i in straights:
            headings.append(h)
        h += kappa * length
    u = np.array([[math.cos(a), math.sin(a)] for a in headings])
    best, best_sum = None, max_added
    for a in range(len(straights)):
        for b in range(a + 1, len(straights)):
            det = u[a, 0] * u[b, 1] - u[a, 1] * u[b, 0]
            if abs(det) < 0.2:
                continue
            da = (-err[0] * u[b, 1] + err[1] * u[b, 0]) / det
            db = (-u[a, 0] * err[1] + u[a, 1] * err[0]) / det
            if da >= 0.0 and db >= 0.0 and da + db < best_sum:
                best, best_sum = (a, b, da, db), da + db
    if best is None:
        return None
    a, b, da, db = best
    out = list(pieces)
    for k, d in ((straights[a], da), (straights[b], db)):
        out[k] = (out[k][0] + d, 0.0)
    return out


@dataclass(frozen=True)
class Road:
    """A road's centre-line pieces and how to paint it.

    Attributes:
        pieces: (length, centre curvature) of each piece, in order.
        closed: whether it is a loop.
        start: pose of the centre line at arc length 0.
        crossing: for a figure-8, where the road deliberately crosses itself: the point
            (x, y) and the angle between the two branches there, radians.
        zebra_s: arc length on the centre line of a zebra crossing, or None.
        start_s: where the robot starts, arc length on the followed line.
    """

    pieces: tuple[Piece, ...]
    closed: bool
    start: Pose = Pose(0.0, 0.0, 0.0)
    crossing: tuple[float, float, float] | None = None
    zebra_s: float | None = None
    start_s: float = 0.0


def build(name: str, road: Road) -> Track:
    """The :class:`~amr_gym.world.track.Track` of ``road`` (no validity check)."""
    xy, heading, kappa = integrate_segments(
        list(road.pieces), start=road.start, spacing=SAMPLE_SPACING_M
    )
    if not road.closed:  # integrate_segments leaves out the end point; an open road keeps it
        end = end_pose(list(road.pieces), road.start)
        xy = np.vstack([xy, [end.x, end.y]])
        heading = np.append(heading, wrap_angle(end.theta))
        kappa = np.append(kappa, road.pieces[-1][1])
    centre = Polyline(xy, closed=road.closed, heading=heading, curvature=kappa)
    return Track(
        name,
        centre,
        lane_width=LANE_WIDTH_M,
        line_width=LINE_WIDTH_M,
        start_s=road.start_s,
        zebra_s=road.zebra_s,
    )


def problems(track: Track, road: Road) -> list[str]:
    """Why ``track`` (built from ``road``) is not a valid family track: an empty list if it
    is. Checks closure, the curvature bounds and that the road does not overlap itself
    except at ``road.crossing``.
    """
    out = []
    if road.closed:
        end = end_pose(list(road.pieces), road.start)
        gap = math.hypot(end.x - road.start.x, end.y - road.start.y)
        turned = end.theta - road.start.theta
        twist = abs(turned - 2.0 * math.pi * round(turned / (2.0 * math.pi)))
        if gap > CLOSURE_TOL_M or twist > CLOSURE_TOL_RAD:
            out.append(f"not closed: gap {gap:.2e} m, heading {twist:.2e} rad")
    kappa = track.reference.curvature
    if np.max(np.abs(kappa)) > KAPPA_MAX + 1e-9:
        out.append(f"followed line's |curvature| {np.max(np.abs(kappa)):.3f} > {KAPPA_MAX}")
    if np.max(kappa) > left_turn_limit(track.lane_width) + 1e-9:
        out.append(f"left turn of curvature {np.max(kappa):.3f} leaves no inner lane")
    hit = overlap(track, road.crossing)
    if hit is not None:
        out.append(f"road overlaps itself near ({hit[0]:.2f}, {hit[1]:.2f}) m")
    return out


def overlap(track: Track, crossing: tuple[float, float, float] | None = None):
    """A point where two non-neighbouring parts of the road come closer than the road's
    width plus :data:`CLEARANCE_M`, or None. Near a ``crossing`` (x, y, angle), points
    closer to it than ``reach / sin(angle) + reach`` are exempt: there a branch is within
    reach of the other.
    """
    centre = track.centre
    reach = _reach(track)
    step = max(1, round(_CHECK_SPACING_M / SAMPLE_SPACING_M))
    idx = np.arange(0, len(centre.xy), step)
    pts, s = centre.xy[idx], centre.s[idx]
    # Neighbours along the road: points closer along it than the arc over which a curve of
    # the tightest allowed centre radius comes back within ``reach``.
    r_min = INNER_RADIUS_MIN + track.lane_width
    local = 2.0 * r_min * math.asin(min(1.0, reach / (2.0 * r_min))) + _CHECK_SPACING_M
    pairs = cKDTree(pts).query_pairs(reach - _CHECK_SPACING_M, output_type="ndarray")
    if len(pairs) == 0:
        return None
    ds = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]])
    if centre.closed:
        ds = np.minimum(ds, centre.length - ds)
    bad = pairs[ds > local]
    if crossing is not None and len(bad):
        exempt = exempt_radius(track, crossing[2])
        d0 = np.hypot(*(pts[bad[:, 0]] - crossing[:2]).T)
        d1 = np.hypot(*(pts[bad[:, 1]] - crossing[:2]).T)
        bad = bad[(d0 > exempt) | (d1 > exempt)]
    if len(bad) == 0:
        return None
    return tuple(pts[bad[0, 0]])


def _reach(track: Track) -> float:
    return 2.0 * track.lane_width + track.line_width + CLEARANCE_M


def exempt_radius(track: Track, angle: float) -> float:
    """Radius about a crossing at ``angle`` (radians) within which :func:`overlap` lets the
    two branches meet, metres.
    """
    reach = _reach(track)
    return reach / math.sin(angle) + reach


#: |curvature| below which the followed line counts as straight, 1/m (for the statistics).
STRAIGHT_KAPPA = 0.05


def statistics(track: Track) -> dict[str, float]:
    """Shape statistics of one lap of the followed line.

    Returns:
        ``length_m`` (the lap), ``max_abs_curvature`` (1/m), ``direction_changes`` (sign
        changes of the curvature along the lap, straights of |curvature| below
        :data:`STRAIGHT_KAPPA` skipped; on a loop, counted round), ``total_turning_rad``
        (the integral of |curvature|), ``longest_straight_m`` and ``varying_share`` (the
        share of the lap where the curvature takes three or more values within 0.5 m: a
        clothoid or spiral, not a step between an arc and a straight).
    """
    line = track.reference
    kappa = line.curvature
    ds = np.append(line.seg_len, 0.0) if not line.closed else line.seg_len
    signs = np.sign(kappa[np.abs(kappa) >= STRAIGHT_KAPPA])
    changes = int(np.count_nonzero(np.diff(signs)))
    if line.closed and len(signs) and signs[0] != signs[-1]:
        changes += 1
    straight = np.abs(kappa) < STRAIGHT_KAPPA
    runs, run = [], 0.0
    for is_straight, d in zip(straight, ds, strict=True):
        run = run + d if is_straight else 0.0
        runs.append(run)
    half = max(1, round(0.25 / SAMPLE_SPACING_M))
    padded = np.concatenate([kappa[-half:], kappa, kappa[:half]]) if line.closed else kappa
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    distinct = 1 + np.count_nonzero(np.diff(np.sort(windows, axis=1), axis=1) > 1e-9, axis=1)
    return {
        "length_m": float(track.lap_length),
        "max_abs_curvature": float(np.max(np.abs(kappa))),
        "direction_changes": float(changes),
        "total_turning_rad": float(np.sum(np.abs(kappa) * ds)),
        "longest_straight_m": float(max(runs)),
        "varying_share": float(np.count_nonzero(distinct >= 3) / len(kappa)),
    }
