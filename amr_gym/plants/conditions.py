"""Conditions: the distribution of worlds an episode is drawn from (the env's
``conditions=``), and :class:`World`, the one drawn at a reset.

Presets (:data:`PRESETS`):

- ``"nominal"``: today's robot, exactly (the default; no draw at all, so v0's rollouts
  stay bit for bit what they were);
- ``"randomized"``: the training distribution: a robot of the calibration ensemble
  (:mod:`amr_gym.plants.ensemble`: every plausible robot whose linearisation fits
  ``G_ol``), left/right motor asymmetry, battery sag over the episode, latency jitter and
  dropped frames, stronger measurement noise, and the ``"paper"`` image disturbances;
- ``"shifted"``: beyond it: an ensemble robot with its speed, motor lag, wheel base and
  latency pushed out by the stated factors (its linearisation no longer fits ``G_ol``),
  larger asymmetry, sag, jitter, drops and noise, and ``"strong"`` disturbances;
- ``"slippery"`` (dynamic plant only): one friction patch on a curve of the track, its
  friction 3-8 % of the floor's (ice, oil on a polished floor: the least that makes the
  dynamic robot skid on ``competition``; results/dynamic/README.md).

Or a :class:`Conditions` of one's own (validated at construction), or a fixed
:class:`World` (the same world every episode: :func:`world_from_info` recreates the one
an episode drew).

Effects (all but the last in the kinematic plant,
:class:`~amr_gym.plants.kinematic.KinematicRobot`):

- motor asymmetry ``a``: the right motor's gain times ``1 + a/2``, the left's ``1 - a/2``
  (two motors of one model differ by a few percent);
- battery sag: the motors get the commanded voltage times the battery's level,
  ``battery_start - battery_sag_per_min * t / 60`` (PWM from a pack that discharges);
  the dead-zone stays in volts, so a sagging robot slows and turns less per volt;
- latency jitter: each frame reaches the controller one period later than
  ``latency_frames`` with probability ``latency_jitter``;
- dropped frames: each frame is lost with probability ``frame_drop``; the controller keeps
  the newest frame that arrived;
- measurement noise: Gaussian on the centroid, combined with the env's
  ``measurement_noise_px`` as ``hypot(env, world)`` and drawn, as that one is, from the
  env's ``np_random``;
- friction patches (:mod:`amr_gym.world.friction`; the dynamic plant only, the one with
  tyre friction): floor rectangles where the tyres' friction coefficient is scaled by
  ``mu_scale``; fixed, or drawn along the track (:class:`FrictionPatchRanges`) after
  every other number of the world, so that conditions without patches draw what they drew.

The identified plant takes the drawn robot (its curvature voltage
``kappa b (V_nominal - dead_zone) / 2``, speed and pixel scale) and the noise; it has no
motors or frames, so conditions with asymmetry, sag, jitter, drops or disturbances raise
there (:func:`check_plant`). The dynamic plant applies friction patches and noise only
(its robot is its own parameter set); the kinematic and identified plants refuse patches.

Draws: at every reset the env spawns a child generator of its ``np_random``
(``Generator.spawn``, which leaves the parent's stream untouched: the start offset and
the noise are the draws they were) and :meth:`Conditions.draw` takes everything from it.
The frame jitter and drops of the episode come from a generator seeded with the drawn
``World.seed``; the disturbances get ``World.disturbance_seed``.

This module imports no gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from amr_gym.plants.base import RobotParameters
from amr_gym.plants.ensemble import load_ensemble
from amr_gym.world.camera import CameraParameters
from amr_gym.world.disturbances import DISTURBANCE_PRESETS  # the names a condition may use
from amr_gym.world.friction import FrictionPatch, FrictionPatchRanges
from amr_gym.world.track import Track

#: Where a condition's robot comes from.
ROBOT_SOURCES: tuple[str, ...] = ("nominal", "ensemble")
#: Largest probability of a late or a dropped frame.
MAX_FRAME_PROBABILITY = 0.5


@dataclass(frozen=True)
class World:
    """One drawn world: the robot and the effects of one episode (JSON-able through
    :meth:`to_info`).

    Attributes:
        robot: the robot's physical parameters.
        camera: its camera, or None for the env's.
        member: index of the ensemble member it came from, or None.
        asymmetry: relative gain difference of the motors, right minus left.
        battery_start: battery level at the start, a fraction of full.
        battery_sag_per_min: loss of battery level per minute.
        latency_jitter: probability that a frame is one period late.
        frame_drop: probability that a frame is lost.
        measurement_noise_px: std of the centroid's noise, pixels.
        disturbances: an image disturbance preset, or None.
        seed: seed of the episode's frame jitter and drops.
        disturbance_seed: seed of the image disturbances.
        friction_patches: floor patches where the tyres grip less
            (:class:`~amr_gym.world.friction.FrictionPatch`; only the dynamic plant has
            tyre friction).
    """

    robot: RobotParameters
    camera: CameraParameters | None = None
    member: int | None = None
    asymmetry: float = 0.0
    battery_start: float = 1.0
    battery_sag_per_min: float = 0.0
    latency_jitter: float = 0.0
    frame_drop: float = 0.0
    measurement_noise_px: float = 0.0
    disturbances: str | None = None
    seed: int = 0
    disturbance_seed: int = 0
    friction_patches: tuple[FrictionPatch, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotParameters):
            raise TypeError(f"robot must be a RobotParameters, got {type(self.robot).__name__}")
        if self.camera is not None and not isinstance(self.camera, CameraParameters):
            raise TypeError(
                f"camera must be a CameraParameters or None, got {type(self.camera).__name__}"
            )
        _check("asymmetry", self.asymmetry, -0.5, 0.5)
        _check("battery_start", self.battery_start, 0.5, 1.0)
        _check("battery_sag_per_min", self.battery_sag_per_min, 0.0, 0.2)
        _check("latency_jitter", self.latency_jitter, 0.0, MAX_FRAME_PROBABILITY)
        _check("frame_drop", self.frame_drop, 0.0, MAX_FRAME_PROBABILITY)
        _check("measurement_noise_px", self.measurement_noise_px, 0.0, 50.0)
        _check_disturbances(self.disturbances)
        member = self.member
        if member is not None and not (
            isinstance(member, (int, np.integer)) and not isinstance(member, bool) and member >= 0
        ):
            raise ValueError(f"member must be None or an integer >= 0, got {member!r}")
        for name in ("seed", "disturbance_seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
        _check_patches(self.friction_patches)

    @property
    def frames_ideal(self) -> bool:
        """Whether every frame arrives, ``latency_frames`` late."""
        return self.latency_jitter == 0.0 and self.frame_drop == 0.0

    @property
    def motors_ideal(self) -> bool:
        """Whether the motors are symmetric on a full battery that does not sag."""
        return (
            self.asymmetry == 0.0
            and self.battery_start == 1.0
            and (self.battery_sag_per_min == 0.0)
        )

    def battery_level(self, t: float) -> float:
        """The battery's level ``t`` seconds into the episode (a fraction of full)."""
        return max(self.battery_start - self.battery_sag_per_min * t / 60.0, 0.0)

    def to_info(self) -> dict:
        """The world as plain JSON types (``info["conditions"]``), with the format's
        version (:data:`FORMAT_VERSION`) for :func:`world_from_info`.
        """
        out = {"format_version": FORMAT_VERSION, **asdict(self)}
        out["robot"] = asdict(self.robot)
        out["camera"] = None if self.camera is None else asdict(self.camera)
        return out


#: The version of :meth:`World.to_info`'s format. A later release that changes the
#: format bumps it and still reads every earlier version (or refuses it by name).
FORMAT_VERSION = 1
#: The versions :func:`world_from_info` reads (an info without ``format_version`` was
#: recorded by amr-gym 0.2, whose format is version 1 without the field).
FORMAT_VERSIONS: tuple[int, ...] = (1,)


def world_from_info(info: dict) -> World:
    """The :class:`World` an episode drew, from its reset ``info`` (or from
    ``info["conditions"]`` itself); pass it as ``conditions=`` to replay that world.

    Strict: every field of the world (and of its ``robot``, ``camera`` and each friction
    patch) is required, typed and range-checked as the dataclasses check them, and a
    field that is not one of them is an error: nothing is filled with a default. The
    info's ``format_version`` (:data:`FORMAT_VERSION`) must be one this release reads
    (:data:`FORMAT_VERSIONS`); without it, the info is taken as version 1.

    Raises:
        ValueError: a missing, unknown or out-of-range field, or another format version;
            the message names the field, the value and what is allowed.
        TypeError: ``info`` (or its ``conditions``) is not a dict.
    """
    if not isinstance(info, dict):
        raise TypeError(
            "world_from_info needs a reset info dict (or its info['conditions']), got "
            f"{type(info).__name__} {info!r}"
        )
    if "conditions" in info:
        data = info["conditions"]
        if not isinstance(data, dict):
            raise TypeError(
                f"info['conditions'] must be a dict (a World's to_info()), got "
                f"{type(data).__name__} {data!r}"
            )
        where = "info['conditions']"
    elif "format_version" in info or {f.name for f in fields(World)} & set(info):
        data, where = info, "conditions"
    else:
        raise ValueError("info has no 'conditions' (was the env made with conditions=?)")
    data = dict(data)
    version = data.pop("format_version", 1)
    if version not in FORMAT_VERSIONS or isinstance(version, bool) or not isinstance(version, int):
        later = isinstance(version, int) and not isinstance(version, bool) and version > 1
        hint = ": recorded by a later amr-gym, upgrade to replay it" if later else ""
        raise ValueError(
            f"{where}['format_version'] is {version!r}; this amr-gym reads format_version "
            f"{', '.join(map(str, FORMAT_VERSIONS))}{hint}"
        )
    patches = data.get("friction_patches", ())
    if not isinstance(patches, (list, tuple)):
        raise ValueError(
            f"{where}: friction_patches must be a list of dicts (of the FrictionPatch "
            f"fields), got {type(patches).__name__} {patches!r}"
        )
    _check_fields(where, data, [f.name for f in fields(World)])
    data["robot"] = _record(f"{where}['robot']", data["robot"], RobotParameters)
    if data["camera"] is not None:
        data["camera"] = _record(f"{where}['camera']", data["camera"], CameraParameters)
    data["friction_patches"] = tuple(
        _record(f"{where}['friction_patches'][{i}]", p, FrictionPatch)
        for i, p in enumerate(patches)
    )
    try:
        return World(**data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def _check_fields(where: str, data: dict, names: list[str]) -> None:
    """Every one of ``names`` in ``data`` and nothing else."""
    missing = [n for n in names if n not in data]
    unknown = sorted(map(repr, set(data) - set(names)))
    if missing or unknown:
        parts = [f"missing {', '.join(missing)}"] if missing else []
        parts += [f"unknown {', '.join(unknown)}"] if unknown else []
        raise ValueError(
            f"{where}: {'; '.join(parts)} (every field is required: {', '.join(names)})"
        )


def _record(where: str, value, cls: type):
    """The dataclass ``cls`` from the dict ``value`` of all its fields, or ValueError."""
    if not isinstance(value, dict):
        raise ValueError(
            f"{where} must be a dict of the {cls.__name__} fields, got "
            f"{type(value).__name__} {value!r}"
        )
    _check_fields(where, value, [f.name for f in fields(cls)])
    try:
        return cls(**value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class Conditions:
    """A distribution of worlds; :meth:`draw` takes one at each reset.

    Each ``(low, high)`` pair is a uniform range (equal ends: a fixed value).

    Args:
        robots: ``"nominal"`` (the env's ``robot`` and ``camera``) or ``"ensemble"`` (a
            member of the calibration ensemble, uniformly).
        speed_scale: factor on the robot's nominal speed.
        motor_lag_scale: factor on its motor time constant.
        wheel_base_scale: factor on its wheel base.
        extra_latency_frames: whole frames added to its latency (integers, inclusive).
        asymmetry: ``|a|`` below this (uniform in ``[-asymmetry, asymmetry]``).
        battery_start: the battery's level at the start.
        battery_sag_per_min: its loss of level per minute.
        latency_jitter: probability that a frame is one period late.
        frame_drop: probability that a frame is lost.
        measurement_noise_px: std of the centroid noise, pixels.
        disturbances: an image disturbance preset (:data:`DISTURBANCE_PRESETS`) or None.
        friction_patches: None, fixed patches (a tuple of
            :class:`~amr_gym.world.friction.FrictionPatch`, the same every episode) or a
            :class:`~amr_gym.world.friction.FrictionPatchRanges` drawn along the track
            (dynamic plant only).
    """

    robots: str = "nominal"
    speed_scale: tuple[float, float] = (1.0, 1.0)
    motor_lag_scale: tuple[float, float] = (1.0, 1.0)
    wheel_base_scale: tuple[float, float] = (1.0, 1.0)
    extra_latency_frames: tuple[int, int] = (0, 0)
    asymmetry: float = 0.0
    battery_start: tuple[float, float] = (1.0, 1.0)
    battery_sag_per_min: tuple[float, float] = (0.0, 0.0)
    latency_jitter: float = 0.0
    frame_drop: float = 0.0
    measurement_noise_px: tuple[float, float] = (0.0, 0.0)
    disturbances: str | None = None
    friction_patches: FrictionPatchRanges | tuple[FrictionPatch, ...] | None = None

    def __post_init__(self) -> None:
        if self.robots not in ROBOT_SOURCES:
            raise ValueError(
                f"unknown robots {self.robots!r}: expected one of {', '.join(ROBOT_SOURCES)}"
            )
        for name in ("speed_scale", "motor_lag_scale", "wheel_base_scale"):
            _check_pair(name, getattr(self, name), 0.2, 5.0)
        _check_pair("extra_latency_frames", self.extra_latency_frames, 0, 10, integer=True)
        _check("asymmetry", self.asymmetry, 0.0, 0.5)
        _check_pair("battery_start", self.battery_start, 0.5, 1.0)
        _check_pair("battery_sag_per_min", self.battery_sag_per_min, 0.0, 0.2)
        _check("latency_jitter", self.latency_jitter, 0.0, MAX_FRAME_PROBABILITY)
        _check("frame_drop", self.frame_drop, 0.0, MAX_FRAME_PROBABILITY)
        _check_pair("measurement_noise_px", self.measurement_noise_px, 0.0, 50.0)
        _check_disturbances(self.disturbances)
        if not isinstance(self.friction_patches, (FrictionPatchRanges, type(None))):
            _check_patches(self.friction_patches)

    @property
    def has_friction_patches(self) -> bool:
        """Whether some episode may have a friction patch."""
        patches = self.friction_patches
        if isinstance(patches, FrictionPatchRanges):
            return patches.count[1] > 0
        return bool(patches)

    @property
    def is_nominal(self) -> bool:
        """Whether every episode is today's robot exactly (nothing to draw)."""
        return (
            not self.has_friction_patches and replace(self, friction_patches=None) == Conditions()
        )

    def draw(
        self,
        rng: np.random.Generator,
        robot: RobotParameters | None = None,
        camera: CameraParameters | None = None,
        track: Track | None = None,
    ) -> World:
        """One world; ``robot`` and ``camera`` are the env's (used when ``robots`` is
        ``"nominal"``), ``track`` the one :class:`FrictionPatchRanges` places patches on
        (needed only then). Every number comes from ``rng``, in a fixed order (the
        patches' last, so that the other draws are those of the same conditions without
        patches).
        """
        member = None
        robot = robot or RobotParameters()
        if self.robots == "ensemble":
            ensemble = load_ensemble()
            member = int(rng.integers(len(ensemble)))
            robot, camera = ensemble[member].robot, ensemble[member].camera
        extra = int(rng.integers(self.extra_latency_frames[0], self.extra_latency_frames[1] + 1))
        robot = replace(
            robot,
            nominal_speed=robot.nominal_speed * _uniform(rng, self.speed_scale),
            motor_time_constant=robot.motor_time_constant * _uniform(rng, self.motor_lag_scale),
            wheel_base=robot.wheel_base * _uniform(rng, self.wheel_base_scale),
            latency_frames=robot.latency_frames + extra,
        )
        return World(
            robot=robot,
            camera=camera,
            member=member,
            asymmetry=float(rng.uniform(-self.asymmetry, self.asymmetry)),
            battery_start=_uniform(rng, self.battery_start),
            battery_sag_per_min=_uniform(rng, self.battery_sag_per_min),
            latency_jitter=self.latency_jitter,
            frame_drop=self.frame_drop,
            measurement_noise_px=_uniform(rng, self.measurement_noise_px),
            disturbances=self.disturbances,
            seed=int(rng.integers(2**63)),
            disturbance_seed=int(rng.integers(2**63)),
            friction_patches=self._draw_patches(rng, track),
        )

    def _draw_patches(
        self, rng: np.random.Generator, track: Track | None
    ) -> tuple[FrictionPatch, ...]:
        patches = self.friction_patches
        if patches is None:
            return ()
        if not isinstance(patches, FrictionPatchRanges):
            return patches
        if track is None:
            raise ValueError("friction patch ranges are placed along a track: pass track=")
        return patches.draw(rng, track)


def resolve_conditions(value) -> Conditions | World | None:
    """The env's ``conditions=`` value as a :class:`Conditions` or a fixed :class:`World`,
    or None when it is nominal (nothing to draw).

    Raises:
        ValueError: for an unknown preset name.
        TypeError: for any other type.
    """
    if isinstance(value, str):
        if value not in PRESETS:
            raise ValueError(
                f"unknown conditions {value!r}: expected one of {', '.join(PRESETS)}, "
                "a Conditions or a World"
            )
        value = PRESETS[value]
    if isinstance(value, World):
        return value
    if not isinstance(value, Conditions):
        raise TypeError(
            f"conditions must be a preset name, a Conditions or a World, got {type(value).__name__}"
        )
    return None if value.is_nominal else value


#: The effects of a condition, as :func:`check_plant` names them.
EFFECTS: tuple[str, ...] = (
    "robot",
    "camera",
    "asymmetry",
    "battery",
    "latency_jitter/frame_drop",
    "measurement_noise_px",
    "disturbances",
    "friction_patches",
)


def condition_effects(
    conditions: Conditions | World,
    robot: RobotParameters | None = None,
    camera: CameraParameters | None = None,
) -> list[str]:
    """The effects (:data:`EFFECTS`) in which ``conditions`` differ from the nominal world
    of an env with ``robot`` and ``camera`` (a World's robot and camera count when they
    differ from those; with ``robot=None`` they are not compared).
    """
    c = conditions
    out = []
    if isinstance(c, World):
        if robot is not None and c.robot != robot:
            out.append("robot")
        if c.camera is not None and c.camera != camera:
            out.append("camera")
    else:
        scales = (c.speed_scale, c.motor_lag_scale, c.wheel_base_scale)
        same = c.robots == "nominal" and all(pair == (1.0, 1.0) for pair in scales)
        if not (same and c.extra_latency_frames == (0, 0)):
            out.append("robot")
    if c.asymmetry != 0.0:
        out.append("asymmetry")
    if isinstance(c, World):
        battery = not c.motors_ideal
        noise = c.measurement_noise_px != 0.0
        patches = bool(c.friction_patches)
    else:
        battery = c.battery_start != (1.0, 1.0) or c.battery_sag_per_min != (0.0, 0.0)
        noise = c.measurement_noise_px != (0.0, 0.0)
        patches = c.has_friction_patches
    if battery:
        out.append("battery")
    if c.latency_jitter or c.frame_drop:
        out.append("latency_jitter/frame_drop")
    if noise:
        out.append("measurement_noise_px")
    if c.disturbances not in (None, "none"):
        out.append("disturbances")
    if patches:
        out.append("friction_patches")
    return out


def check_plant(
    conditions: Conditions | World | None,
    camera: bool,
    supported: tuple[str, ...] | None = None,
    *,
    plant: str | None = None,
    robot: RobotParameters | None = None,
    camera_params: CameraParameters | None = None,
    track: Track | None = None,
) -> None:
    """Raise if a plant is asked for effects it cannot have (or, given ``track``, for
    friction patches that cannot be placed on it).

    Args:
        conditions: the env's resolved conditions (None: nominal).
        camera: whether the plant has motors, frames and an image (``False``: the
            identified plant).
        supported: the effects (:data:`EFFECTS`) the plant applies, if it declares them
            (the dynamic plant); None: a plant without tyre friction, every effect but
            ``friction_patches`` with ``camera``, the robot and the noise without.
        plant: the plant's name, for the message.
        robot: the env's robot, which a World's must equal when ``supported`` lacks
            ``"robot"``.
        camera_params: the env's camera, likewise.
        track: the env's track.
    """
    if conditions is None:
        return
    patches = getattr(conditions, "friction_patches", None)
    if track is not None and isinstance(patches, FrictionPatchRanges):
        patches.check_track(track)
    name = "this plant" if plant is None else f"plant={plant!r}"
    if supported is not None:
        effects = condition_effects(conditions, robot, camera_params)
        unsupported = [e for e in effects if e not in supported]
        if unsupported:
            raise ValueError(
                f"{name} does not apply these conditions: {', '.join(unsupported)} (it "
                f"applies {', '.join(supported)} only; its robot is its own parameter set)"
            )
        return
    effects = condition_effects(conditions)
    if "friction_patches" in effects:
        raise ValueError(
            f"{name} has no tyre friction, so friction_patches do not apply to it: use "
            "plant='dynamic' (or no friction patches)"
        )
    unsupported = [e for e in effects if e not in ("robot", "camera", "measurement_noise_px")]
    if unsupported and not camera:
        raise ValueError(
            "the identified plant has no motors, frames or image: these conditions do not "
            f"apply to it: {', '.join(unsupported)} (it takes the drawn robot and "
            "measurement_noise_px only; use plant='kinematic')"
        )


def _uniform(rng: np.random.Generator, pair: tuple[float, float]) -> float:
    return float(rng.uniform(pair[0], pair[1]))


def _check(name: str, value, lo: float, hi: float) -> None:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if not (ok and math.isfinite(float(value)) and lo <= float(value) <= hi):
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")


def _check_pair(name: str, pair, lo: float, hi: float, integer: bool = False) -> None:
    kind = "integers" if integer else "numbers"
    ok = isinstance(pair, tuple) and len(pair) == 2
    if ok:
        types = (int, np.integer) if integer else (int, float, np.floating, np.integer)
        ok = all(isinstance(x, types) and not isinstance(x, bool) for x in pair)
        ok = ok and all(math.isfinite(float(x)) and lo <= float(x) <= hi for x in pair)
        ok = ok and float(pair[0]) <= float(pair[1])
    if not ok:
        raise ValueError(
            f"{name} must be a (low, high) tuple of {kind} with {lo} <= low <= high <= {hi}, "
            f"got {pair!r}"
        )


def _check_patches(patches) -> None:
    if not (isinstance(patches, tuple) and all(isinstance(p, FrictionPatch) for p in patches)):
        raise TypeError(
            "friction_patches must be a tuple of FrictionPatch (or, in Conditions, a "
            f"FrictionPatchRanges or None), got {patches!r}"
        )


def _check_disturbances(name) -> None:
    if name is not None and not (isinstance(name, str) and name in DISTURBANCE_PRESETS):
        raise ValueError(
            f"unknown disturbances {name!r}: expected None or one of "
            f"{', '.join(DISTURBANCE_PRESETS)}"
        )


#: The named conditions (module doc; the reasons for each number in results/conditions.md).
PRESETS: dict[str, Conditions] = {
    "nominal": Conditions(),
    "randomized": Conditions(
        robots="ensemble",
        asymmetry=0.05,
        battery_start=(0.9, 1.0),
        battery_sag_per_min=(0.0, 0.03),
        latency_jitter=0.1,
        frame_drop=0.05,
        measurement_noise_px=(0.5, 3.0),
        disturbances="paper",
    ),
    "shifted": Conditions(
        robots="ensemble",
        speed_scale=(1.15, 1.3),
        motor_lag_scale=(2.0, 3.0),
        wheel_base_scale=(1.1, 1.25),
        extra_latency_frames=(1, 1),
        asymmetry=0.15,
        battery_start=(0.75, 0.9),
        battery_sag_per_min=(0.03, 0.08),
        latency_jitter=0.25,
        frame_drop=0.15,
        measurement_noise_px=(3.0, 8.0),
        disturbances="strong",
    ),
    # A slippery patch on a curve, for the dynamic plant (results/dynamic/README.md): its
    # mu of 0.02-0.05 (ice, oil on a polished floor) is below the 0.05 g the loop asks for.
    "slippery": Conditions(
        friction_patches=FrictionPatchRanges(
            count=(1, 1),
            length=(2.0, 3.0),
            width=(1.5, 1.5),
            mu_scale=(0.03, 0.08),
            placement="curves",
        ),
    ),
}


__all__ = ["DISTURBANCE_PRESETS", "EFFECTS", "PRESETS", "Conditions", "World", "check_plant"]
__all__ += ["FrictionPatch", "FrictionPatchRanges", "condition_effects", "resolve_conditions"]
__all__ += ["FORMAT_VERSION", "world_from_info"]
