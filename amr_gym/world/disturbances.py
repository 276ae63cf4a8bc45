"""The floor's disturbances: shadows, bright flaws, worn paint, illumination and pixel noise.

The paper's Sec. V says the lead compensator's overshoots "are due to some shadows on
track, and also to some imperfections on the floor". This module gives them a seeded,
opt-in form, in two parts:

- :class:`DisturbanceParameters`, the *distribution* (rates per metre of the followed
  line, ranges), all off by default, with presets in :data:`DISTURBANCE_PRESETS`;
- :class:`FloorDisturbances`, the *world* of one episode that
  :meth:`DisturbanceParameters.draw` gives: polygons in world coordinates with gray gains
  (shadows) or offsets (flaws), paint gaps as arc-length intervals of the reference line,
  a global illumination level and linear gradient, and the seed of the per-frame pixel
  noise.

How a drawn world changes the gray level of a floor point (:class:`~amr_gym.world.camera.
TrackCamera` draws it; 40 is the floor, 220 the paint, 128 the threshold)::

    gray = clip(min(base + flaw offset, 255) * shadow gains * illumination + noise, 0, 255)

``base`` is the paint (220) or the floor (40); in a paint gap it is the floor. Shadow
gains multiply (two overlapping shadows darken twice); a shadow of darkness above
``1 - 128/220 = 0.42`` pulls the paint below the threshold and cuts the line. A flaw of
offset above ``128 - 40 = 88`` passes the threshold on the bare floor.

The numbers of the ``"paper"`` preset are choices, not measurements: the paper gives none.
"Some shadows" and "some imperfections" on a lap of the competition road (38 m) read as a
handful of each: 0.1 shadows and 0.2 flaws per metre (about 4 and 8 per lap), darkness
0.3-0.7 (about half of them cut the line), flaws small (millimetres to a few centimetres)
and mostly bright enough to pass; the paper's photographs show a painted line in good
repair, hence rare gaps (0.03 per metre, 1-5 cm); indoor light within +-10 % and a
gradient up to 5 % per metre (a window on one side); a low-cost webcam's noise of 1-3
gray levels.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

#: The kinds of bright floor flaw and their shapes: (shape, width range, length range), m.
FLAW_SHAPES: dict[str, tuple[str, tuple[float, float], tuple[float, float]]] = {
    "stain": ("ellipse", (0.02, 0.08), (0.02, 0.10)),
    "scratch": ("rectangle", (0.002, 0.005), (0.05, 0.30)),
    "tape": ("rectangle", (0.015, 0.05), (0.05, 0.20)),
    "reflection": ("ellipse", (0.03, 0.08), (0.10, 0.40)),
}
FLAW_KINDS: tuple[str, ...] = tuple(FLAW_SHAPES)
#: Vertices of the polygon that stands for an ellipse.
_ELLIPSE_VERTICES = 12
#: The illumination never falls below this fraction (a gradient cannot make light negative).
MIN_ILLUMINATION = 0.05


def _check_rate(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _check_range(name: str, value, lo: float, hi: float, positive: bool = False) -> None:
    ok = isinstance(value, tuple) and len(value) == 2
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ok = ok and all(math.isfinite(v) and lo <= v <= hi for v in value) and value[0] <= value[1]
    ok = ok and (not positive or value[0] > 0.0)
    if not ok:
        low = f"({lo}" if positive else f"[{lo}"
        raise ValueError(
            f"{name} must be a (low, high) tuple with low <= high, both in {low}, {hi}], "
            f"got {value!r}"
        )


@dataclass(frozen=True)
class DisturbanceParameters:
    """The distribution of the floor's disturbances, all off by default.

    Counts are Poisson with the given mean per metre of the followed (reference) line;
    every range is ``(low, high)``, drawn uniformly. Shadows and flaws are placed at a
    uniform arc length, their centre up to ``placement_m`` to either side of the line,
    at a uniform orientation.

    Args:
        shadows_per_m: mean number of shadows per metre of line.
        shadow_darkness: fraction of the light a shadow removes, in [0, 1] (its gray gain
            is ``1 - darkness``).
        shadow_length_m: length of a shadow (a rectangle), metres.
        shadow_width_m: width of a shadow, metres.
        flaws_per_m: mean number of bright flaws per metre of line.
        flaw_brightness: gray levels a flaw adds to the floor (or paint), in [0, 255].
        flaw_kinds: the kinds drawn, uniformly (see :data:`FLAW_SHAPES`).
        gaps_per_m: mean number of gaps in the worn paint of the followed line per metre.
        gap_length_m: length of a gap along the line, metres.
        illumination: global light level, a gain on every gray level, in (0, 4].
        illumination_gradient: magnitude of the light's linear gradient, fraction of the
            level per metre, in [0, 0.5], in a uniform direction.
        pixel_noise: standard deviation of the per-frame Gaussian pixel noise, gray levels.
        placement_m: largest distance of a shadow's or flaw's centre from the line, m.
    """

    shadows_per_m: float = 0.0
    shadow_darkness: tuple[float, float] = (0.3, 0.7)
    shadow_length_m: tuple[float, float] = (0.3, 1.0)
    shadow_width_m: tuple[float, float] = (0.05, 0.3)
    flaws_per_m: float = 0.0
    flaw_brightness: tuple[float, float] = (80.0, 200.0)
    flaw_kinds: tuple[str, ...] = FLAW_KINDS
    gaps_per_m: float = 0.0
    gap_length_m: tuple[float, float] = (0.01, 0.05)
    illumination: tuple[float, float] = (1.0, 1.0)
    illumination_gradient: tuple[float, float] = (0.0, 0.0)
    pixel_noise: tuple[float, float] = (0.0, 0.0)
    placement_m: float = 0.2

    def __post_init__(self) -> None:
        for name in ("shadows_per_m", "flaws_per_m", "gaps_per_m", "placement_m"):
            _check_rate(name, getattr(self, name))
        _check_range("shadow_darkness", self.shadow_darkness, 0.0, 1.0)
        _check_range("shadow_length_m", self.shadow_length_m, 0.0, 100.0, positive=True)
        _check_range("shadow_width_m", self.shadow_width_m, 0.0, 100.0, positive=True)
        _check_range("flaw_brightness", self.flaw_brightness, 0.0, 255.0)
        _check_range("gap_length_m", self.gap_length_m, 0.0, 10.0, positive=True)
        _check_range("illumination", self.illumination, 0.0, 4.0, positive=True)
        _check_range("illumination_gradient", self.illumination_gradient, 0.0, 0.5)
        _check_range("pixel_noise", self.pixel_noise, 0.0, 100.0)
        kinds = self.flaw_kinds
        if not isinstance(kinds, tuple) or not kinds or any(k not in FLAW_SHAPES for k in kinds):
            raise ValueError(
                f"flaw_kinds must be a non-empty tuple of {', '.join(FLAW_KINDS)}, got {kinds!r}"
            )

    @property
    def active(self) -> bool:
        """Whether any draw can change the image (else every draw is the nominal floor)."""
        return (
            self.shadows_per_m > 0.0
            or self.flaws_per_m > 0.0
            or self.gaps_per_m > 0.0
            or self.illumination != (1.0, 1.0)
            or self.illumination_gradient[1] > 0.0
            or self.pixel_noise[1] > 0.0
        )

    def to_dict(self) -> dict:
        """The parameters as a JSON-able dict (the keyword arguments)."""
        return {f.name: _jsonable(getattr(self, f.name)) for f in fields(self)}

    def draw(self, rng: np.random.Generator, track) -> FloorDisturbances:
        """The floor of one episode on ``track``, drawn from ``rng``.

        The first draw is a seed; everything else comes from a generator seeded with it,
        so :meth:`from_seed` with ``FloorDisturbances.seed`` recreates the same world.
        """
        return self.from_seed(int(rng.integers(2**63)), track)

    def from_seed(self, seed: int, track) -> FloorDisturbances:
        """The floor that :meth:`draw` gives when its first draw is ``seed``."""
        rng = np.random.default_rng(seed)
        line = track.reference
        length = float(line.length)
        shadows = []
        for _ in range(int(rng.poisson(self.shadows_per_m * length))):
            centre, angle = self._place(rng, line)
            size = (_uniform(rng, self.shadow_length_m), _uniform(rng, self.shadow_width_m))
            gain = 1.0 - _uniform(rng, self.shadow_darkness)
            shadows.append(Patch("shadow", "rectangle", centre, size, angle, gain, 0.0))
        flaws = []
        for _ in range(int(rng.poisson(self.flaws_per_m * length))):
            kind = self.flaw_kinds[int(rng.integers(len(self.flaw_kinds)))]
            shape, widths, lengths = FLAW_SHAPES[kind]
            centre, angle = self._place(rng, line)
            size = (_uniform(rng, lengths), _uniform(rng, widths))
            offset = _uniform(rng, self.flaw_brightness)
            flaws.append(Patch(kind, shape, centre, size, angle, 1.0, offset))
        n_gaps = int(rng.poisson(self.gaps_per_m * length))
        starts = rng.uniform(0.0, length, n_gaps)
        gap_lengths = np.array([_uniform(rng, self.gap_length_m) for _ in range(n_gaps)])
        order = np.argsort(starts, kind="stable")
        ends = starts[order] + gap_lengths[order]
        gaps = np.column_stack([starts[order], ends]).reshape(-1, 2)
        level = _uniform(rng, self.illumination)
        slope, direction = _uniform(rng, self.illumination_gradient), rng.uniform(0, 2 * math.pi)
        cx, cy = (float(v) for v in line.xy.mean(axis=0))
        origin = (cx, cy)
        return FloorDisturbances(
            seed=int(seed),
            shadows=tuple(shadows),
            flaws=tuple(flaws),
            gaps=gaps,
            closed_length=length if line.closed else None,
            illumination=level,
            gradient=(slope * math.cos(direction), slope * math.sin(direction)),
            origin=origin,
            noise_std=_uniform(rng, self.pixel_noise),
            noise_seed=int(rng.integers(2**63)),
        )

    def _place(self, rng: np.random.Generator, line) -> tuple[tuple[float, float], float]:
        s = rng.uniform(0.0, line.length)
        pose = line.pose_at(s, rng.uniform(-self.placement_m, self.placement_m))
        return (pose.x, pose.y), float(rng.uniform(0.0, math.pi))


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    lo, hi = bounds
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


def _jsonable(value):
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    return value


@dataclass(frozen=True)
class Patch:
    """One shadow or flaw on the floor: a convex polygon of the given shape.

    Attributes:
        kind: ``"shadow"`` or a flaw kind of :data:`FLAW_SHAPES`.
        shape: ``"rectangle"`` or ``"ellipse"``.
        centre: its centre in the world, metres.
        size: (length, width), metres (an ellipse's axes).
        angle: direction of its length, radians.
        gain: factor on the gray level (shadows; 1 for flaws).
        offset: gray levels added (flaws; 0 for shadows).
    """

    kind: str
    shape: str
    centre: tuple[float, float]
    size: tuple[float, float]
    angle: float
    gain: float
    offset: float

    @property
    def polygon(self) -> np.ndarray:
        """The patch as a convex world polygon (K, 2), anticlockwise."""
        half_l, half_w = 0.5 * self.size[0], 0.5 * self.size[1]
        if self.shape == "rectangle":
            local = np.array([[-half_l, -half_w], [half_l, -half_w], [half_l, half_w]])
            local = np.vstack([local, [[-half_l, half_w]]])
        else:
            phi = np.linspace(0.0, 2.0 * math.pi, _ELLIPSE_VERTICES, endpoint=False)
            local = np.column_stack([half_l * np.cos(phi), half_w * np.sin(phi)])
        c, s = math.cos(self.angle), math.sin(self.angle)
        return local @ np.array([[c, s], [-s, c]]) + self.centre

    def describe(self) -> dict:
        """A JSON-able dict of the patch."""
        return {
            "kind": self.kind,
            "centre_m": list(self.centre),
            "size_m": list(self.size),
            "angle_rad": self.angle,
            "gain": self.gain,
            "offset": self.offset,
        }


@dataclass(frozen=True, eq=False)
class FloorDisturbances:
    """The floor of one episode (:meth:`DisturbanceParameters.draw`).

    Attributes:
        seed: the seed it was drawn from (:meth:`DisturbanceParameters.from_seed`).
        shadows: the shadows (gray gain ``< 1``).
        flaws: the bright flaws (gray offset ``> 0``).
        gaps: (G, 2) arc-length intervals ``[start, end)`` of the reference line where
            the paint is worn away; ``end`` may pass the lap length on a closed track.
        closed_length: the lap length of a closed reference line (gaps repeat every lap),
            None on an open road.
        illumination: the light level.
        gradient: the light's gradient ``(gx, gy)``, fraction of the level per metre.
        origin: where the light is ``illumination`` exactly, metres.
        noise_std: standard deviation of the per-frame pixel noise, gray levels.
        noise_seed: seed of the pixel noise (one field per frame, see the camera).
    """

    seed: int
    shadows: tuple[Patch, ...] = ()
    flaws: tuple[Patch, ...] = ()
    gaps: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    closed_length: float | None = None
    illumination: float = 1.0
    gradient: tuple[float, float] = (0.0, 0.0)
    origin: tuple[float, float] = (0.0, 0.0)
    noise_std: float = 0.0
    noise_seed: int = 0

    @property
    def empty(self) -> bool:
        """Whether this floor is the nominal one (nothing changes a pixel)."""
        return (
            not self.shadows
            and not self.flaws
            and len(self.gaps) == 0
            and self.illumination == 1.0
            and self.gradient == (0.0, 0.0)
            and self.noise_std == 0.0
        )

    def gaps_between(self, lo: float, hi: float) -> list[tuple[float, float]]:
        """The gaps meeting the arc-length window ``[lo, hi]`` (unwrapped on a loop),
        clipped to it, sorted.
        """
        out = []
        shifts = [0.0]
        if self.closed_length is not None:
            n = self.closed_length
            shifts = [k * n for k in range(int(math.floor(lo / n)) - 1, int(hi // n) + 1)]
        for shift in shifts:
            for a, b in self.gaps:
                a, b = a + shift, b + shift
                if b > lo and a < hi:
                    out.append((max(a, lo), min(b, hi)))
        out.sort()
        return out

    def illumination_plane(self) -> tuple[float, float, float]:
        """The light as ``p x + q y + r`` in world coordinates (before the floor of
        :data:`MIN_ILLUMINATION`).
        """
        gx, gy = self.gradient
        ox, oy = self.origin
        level = self.illumination
        return level * gx, level * gy, level * (1.0 - gx * ox - gy * oy)

    def describe(self) -> dict:
        """A JSON-able dict of the drawn world (for ``info``)."""
        return {
            "seed": self.seed,
            "shadows": [p.describe() for p in self.shadows],
            "flaws": [p.describe() for p in self.flaws],
            "gaps_m": self.gaps.tolist(),
            "illumination": self.illumination,
            "gradient_per_m": list(self.gradient),
            "origin_m": list(self.origin),
            "noise_std": self.noise_std,
            "noise_seed": self.noise_seed,
        }


#: Named distributions (see the module docstring for how ``"paper"`` was chosen).
DISTURBANCE_PRESETS: dict[str, DisturbanceParameters] = {
    "none": DisturbanceParameters(),
    "mild": DisturbanceParameters(
        shadows_per_m=0.05,
        shadow_darkness=(0.2, 0.5),
        flaws_per_m=0.1,
        flaw_brightness=(60.0, 150.0),
        gaps_per_m=0.01,
        illumination=(0.95, 1.05),
        illumination_gradient=(0.0, 0.02),
        pixel_noise=(0.0, 2.0),
    ),
    "paper": DisturbanceParameters(
        shadows_per_m=0.1,
        shadow_darkness=(0.3, 0.7),
        flaws_per_m=0.2,
        flaw_brightness=(80.0, 200.0),
        gaps_per_m=0.03,
        gap_length_m=(0.01, 0.05),
        illumination=(0.9, 1.1),
        illumination_gradient=(0.0, 0.05),
        pixel_noise=(1.0, 3.0),
    ),
    "strong": DisturbanceParameters(
        shadows_per_m=0.3,
        shadow_darkness=(0.4, 0.9),
        shadow_width_m=(0.05, 0.5),
        flaws_per_m=0.5,
        flaw_brightness=(100.0, 230.0),
        gaps_per_m=0.1,
        gap_length_m=(0.02, 0.12),
        illumination=(0.75, 1.25),
        illumination_gradient=(0.0, 0.1),
        pixel_noise=(2.0, 6.0),
    ),
}


def resolve_disturbances(value) -> DisturbanceParameters | None:
    """``None``, a preset name of :data:`DISTURBANCE_PRESETS` or a
    :class:`DisturbanceParameters`, as parameters (None stays None); a clear error else.
    """
    if value is None or isinstance(value, DisturbanceParameters):
        return value
    if isinstance(value, str):
        if value not in DISTURBANCE_PRESETS:
            raise ValueError(
                f"unknown disturbances preset {value!r}: expected one of "
                f"{', '.join(DISTURBANCE_PRESETS)}, a DisturbanceParameters or None"
            )
        return DISTURBANCE_PRESETS[value]
    raise TypeError(
        "disturbances must be None, a preset name or a DisturbanceParameters, got "
        f"{type(value).__name__}"
    )
