"""The Gymnasium environment ``AMRTrack-v0``."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from amr_gym import paper
from amr_gym.envs import _validation as check
from amr_gym.plants import PLANTS as _PLANT_SPECS
from amr_gym.plants import RobotParameters, make_plant, plant_spec
from amr_gym.plants.conditions import Conditions, World, check_plant, resolve_conditions
from amr_gym.plants.drivetrain import DynamicParameters
from amr_gym.plants.kinematic import DEFAULT_SUBSTEPS
from amr_gym.world.camera import METHODS, CameraParameters
from amr_gym.world.disturbances import DisturbanceParameters, resolve_disturbances
from amr_gym.world.track import LapCounter, Track
from amr_gym.world.tracks import make_track

#: Largest |dV| the env applies: both wheel voltages stay within +-V_max.
DV_MAX = paper.DV_MAX

#: The registered plants' names (:data:`amr_gym.plants.PLANTS`).
PLANTS: tuple[str, ...] = tuple(_PLANT_SPECS)
OBS_MODES: tuple[str, ...] = ("centroid", "image")
#: (width, height) of the image observation: the 320 x 240 camera image drawn at a quarter
#: of its size, enough for SB3's NatureCNN (which needs at least 36 x 36).
IMAGE_OBS_SIZE: tuple[int, int] = (80, 60)

#: Reward on the step the line is lost.
FAILURE_REWARD = -10.0
#: Weight of the squared, DV_MAX-normalised action in the reward.
EFFORT_WEIGHT = 0.1
#: Steps of history the rendered frame draws (the trail and the centroid plot): the last
#: 120 s at 20 Hz, more than three laps of ``competition``. Older points are dropped, so a
#: frame costs the same and the history the same memory however long the episode.
RENDER_HISTORY = 2400
#: Largest ``physics_substeps`` (a step of 10^9 sub-steps would run for minutes).
MAX_SUBSTEPS = 1000
#: Keys ``reset(options=...)`` accepts: none yet.
RESET_OPTIONS: frozenset[str] = frozenset()

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2
_IMAGE_WIDTH = float(paper.IMAGE_WIDTH_PX)
_TS = paper.TS
_FLOAT32 = np.dtype(np.float32)


class AMRTrackEnv(gym.Env):
    r"""A camera-guided differential-drive robot following the outer limit line of a road.

    ## Description
    The robot of "Identification and Control of an Autonomous Mobile Robot" drives at a
    nominal voltage ``V_nominal = 0.3 V_max`` on both motors; the controller adds ``dV`` to
    the right motor and subtracts it from the left one, once every ``Ts = 0.05`` s, from the
    horizontal pixel position of the followed line's centroid in a 320-pixel-wide image
    (reference: 160).

    With ``plant="kinematic"`` (the default) the robot is the nonlinear one of
    :mod:`amr_gym.plants.kinematic`: unicycle kinematics driven by two motors with dead-zone,
    saturation and lag, integrated with ``physics_substeps`` sub-steps per control step,
    seen through the pinhole webcam of :mod:`amr_gym.world.camera`, whose image gives the
    centroid (fast exact polygon path by default, ``centroid_method="raster"`` draws and
    thresholds the image). Its parameters are calibrated so that its linearisation matches
    the paper's ``G_ol(jw)`` (:mod:`amr_gym.workflow.calibration`). With ``plant="identified"`` the
    response of the centroid to ``dV`` is the paper's identified ``G_ol(s)`` sampled by
    zero-order hold, and the track's curvature enters as the differential voltage the curve
    itself demands (see :mod:`amr_gym.plants.identified`).

    ## Action Space
    ``Box(-3.5, 3.5, (1,), float32)``: ``dV`` in volts. ``3.5 = V_max - V_nominal`` is the
    largest ``|dV|`` for which both ``V_nominal + dV`` and ``V_nominal - dV`` stay within
    ``[-V_max, V_max]``. Actions outside the box are clipped to it (the clipped value is
    ``info["dv"]``). An action is a real number: a Python or numpy int or float, or an
    array (list, tuple) of shape ``(1,)`` or ``()`` of an integer or floating dtype.
    Anything else (None, str, bytes, bool, complex, datetime, object or masked arrays,
    ``range``) raises ``TypeError``; another shape, NaN or infinity raises ``ValueError``.

    >>> env = AMRTrackEnv()
    >>> env.action_space
    Box(-3.5, 3.5, (1,), float32)

    ## Observation Space
    ``obs_mode="centroid"`` (default): ``Box(0, 320, (1,), float32)``:

    | index | meaning                              | unit  | min | max |
    |-------|--------------------------------------|-------|-----|-----|
    | 0     | horizontal centroid of the line      | pixel | 0   | 320 |

    >>> env.observation_space
    Box(0.0, 320.0, (1,), float32)

    ``obs_mode="image"`` (kinematic plant only): the grayscale camera image as
    ``Box(0, 255, (60, 80, 1), uint8)``, the 320 x 240 image drawn at 80 x 60 (white paint
    on a dark floor, every marking in view); the centroid stays in ``info``.

    >>> AMRTrackEnv(obs_mode="image").observation_space
    Box(0, 255, (60, 80, 1), uint8)

    ## Rewards
    Four terms, returned in ``info["reward_terms"]``, which sum to the reward:
    ``progress`` (arc length gained along the line over the nominal step length: about 1
    per step at nominal speed, negative when going backwards), ``tracking``
    (``-min((error / 160)^2, 1)``, error = centroid - 160 in pixels), ``effort``
    (``-0.1 (dV / 3.5)^2``) and ``failure`` (``-10`` on the step the line is lost, else 0).

    ## Starting State
    On the reference line at the track's start, plant at rest (kinematic: heading along
    the line, both wheels at the nominal speed): with the default arguments the first
    observation is 160 (the start of ``competition`` is on a straight). ``start_offset_px >
    0`` draws the initial centroid offset uniformly from ``[-start_offset_px,
    start_offset_px]`` (kinematic: a lateral offset of that many ``metres_per_pixel``).

    ## Episode End
    Termination: the lap count is reached (success) or the line leaves the image (failure):
    identified, the centroid leaves ``[0, 320]``; kinematic, fewer than
    ``CameraParameters.min_line_pixels`` of the line are in the frame. Truncation: only by
    the time limit of the registration, ``max_episode_steps=6000`` (300 s, nine nominal
    laps of the ``competition`` track; pass ``max_episode_steps`` to ``gym.make`` for
    more). After termination, ``step`` raises ``gymnasium.error.ResetNeeded`` until
    ``reset()`` (``render`` still draws the last frame); so do ``step`` and ``render``
    before the first ``reset()``, and ``ClosedEnvironmentError`` after ``close()``.
    ``reset(options=...)`` takes None or a dict of the keys in :data:`RESET_OPTIONS`
    (none yet). The rendered trail and centroid plot show the last
    :data:`RENDER_HISTORY` steps. ``info["lap_times"]`` are whole control periods,
    rounded to 1e-9 s.

    ## Arguments
    | argument               | default         | meaning                                      |
    |------------------------|-----------------|----------------------------------------------|
    | ``plant``              | ``"kinematic"`` | the plant model (see ``PLANTS``)             |
    | ``track``              | ``"competition"``| a track name (``make_track``) or a ``Track``|
    | ``laps``               | ``1``           | laps that complete the episode               |
    | ``start_offset_px``    | ``0.0``         | half-width of the uniform start offset, px   |
    | ``measurement_noise_px``| ``0.0``        | std of Gaussian noise on the centroid, px    |
    | ``robot``              | ``None``        | :class:`RobotParameters` or a dict of its    |
    |                        |                 | fields; ``None``: the defaults               |
    | ``render_mode``        | ``None``        | ``None`` or ``"rgb_array"``                  |
    | ``obs_mode``           | ``"centroid"``  | ``"centroid"`` or ``"image"`` (kinematic)    |
    | ``camera``             | ``None``        | :class:`CameraParameters` or a dict of its   |
    |                        |                 | fields, ``width_px`` 320 (kinematic)         |
    | ``centroid_method``    | ``None``        | ``"fast"`` (if None), ``"raster"``,          |
    |                        |                 | ``"threshold"`` (kinematic)                  |
    | ``physics_substeps``   | ``None``        | integrator sub-steps per 0.05 s, 1 to 1000,  |
    |                        |                 | 10 if None (kinematic)                       |

    | ``conditions``         | ``"nominal"``   | a preset, ``Conditions`` or ``World`` (below)|
    | ``disturbances``       | ``None``        | floor disturbances: a preset name or params  |
    | ``dynamics``           | ``None``        | ``DynamicParameters`` or a dict of its       |
    |                        |                 | fields (``plant="dynamic"`` only)            |
    ``None`` for the last three means the plant's default; a plant without a camera
    (``"identified"``) refuses them. ``laps > 1`` needs a closed track. Integers may be
    Python or numpy integers, never ``bool``. ``camera.width_px`` must be the paper's 320:
    the observation space ``[0, 320]`` and the reference 160 are the paper's, and a
    policy for this benchmark sees that image (a wider camera would need another space
    and another reference, i.e. another env).

    Conditions (:mod:`amr_gym.plants.conditions`): ``"nominal"`` is today's robot, and
    draws nothing. Any other value draws a world at every reset from a child generator of
    ``np_random`` (the start offset and noise draws are unchanged): a robot of the
    calibration ensemble, motor asymmetry, battery sag, latency jitter, dropped frames,
    noise; reset's ``info["conditions"]`` then holds what was drawn, and
    ``conditions=world_from_info(info)`` replays it. With ``robots="ensemble"`` the
    robot and camera come from the ensemble: passing ``robot`` or ``camera`` too is an
    error. The identified plant takes the drawn robot (curvature voltage, speed, pixel
    scale) and the noise; asymmetry, battery, jitter, drops and disturbances raise there.
    A condition's disturbance preset (``randomized``: ``"paper"``, ``shifted``:
    ``"strong"``) is drawn into the floor from the world's ``disturbance_seed``: the image
    observation, the raster and threshold centroids and ``render()`` see it; the fast
    centroid does not (then only ``obs_mode="image"`` and ``render()`` show them).
    The dynamic plant applies friction patches (``Conditions(friction_patches=...)``, a
    ``World``'s ``friction_patches``, the preset ``"slippery"``: floor regions where the
    tyres grip less, :mod:`amr_gym.world.friction`) and the noise, and refuses every other
    effect; the kinematic and identified plants, which have no tyre friction, refuse
    friction patches.

    ``dynamics`` (``plant="dynamic"``, opt-in): the rigid-body robot's physical parameters
    (:class:`~amr_gym.plants.drivetrain.DynamicParameters`: mass, inertia, motors,
    friction...); None is its defaults.

    ``disturbances`` (kinematic, opt-in): ``None`` (the nominal floor), a name of
    :data:`~amr_gym.world.disturbances.DISTURBANCE_PRESETS` (``"none"``, ``"mild"``,
    ``"paper"``, ``"strong"``) or a
    :class:`~amr_gym.world.disturbances.DisturbanceParameters`: shadows, bright floor
    flaws, worn paint, illumination and pixel noise, drawn at every ``reset`` from a
    generator spawned from ``np_random`` and described in reset's
    ``info["disturbances"]`` (with the ``seed`` that
    :meth:`~amr_gym.world.disturbances.DisturbanceParameters.from_seed` recreates it from).
    They appear in the image observation, the raster and threshold centroids and
    ``render()``; the fast centroid does not see them, so disturbances that change the
    image need ``centroid_method="raster"`` (or ``"threshold"``), else ``ValueError``.

    ## Version History
    - v0 (amr-gym 0.1): the calibrated kinematic plant is the default: differential
      drive (wheel base 0.44 m, 1.15 m/s at ``V_nominal``), motors with a 0.1 V dead-zone,
      35 ms lag and saturation, a 50-degree webcam with two frames (100 ms) of latency,
      centroid by polygon moments; the paper's identified plant stays as
      ``plant="identified"``, with the curvature disturbance
      ``kappa b (V_nominal - dead_zone) / 2`` of the same robot. Observations: the
      centroid, or the camera image (``obs_mode="image"``). Built-in and generated tracks.
      (Before release, v0 meant the identified plant alone, then a kinematic calibration
      at 0.4 m/s on which P completed the lap; neither was published.)
      Opt-in, same version (the default rollouts are unchanged bit for bit): the
      ``conditions`` keyword (robots of the calibration ensemble, motor asymmetry,
      battery sag, latency jitter, dropped frames, noise), the ``disturbances`` keyword
      (shadows, floor flaws, worn paint, light, pixel noise), ``plant="dynamic"`` with
      its ``dynamics`` keyword and friction patches (``conditions="slippery"``); and
      stricter inputs (actions and arguments that are not what the spaces and tables
      say raise; stepping a finished or closed env raises ``ResetNeeded`` /
      ``ClosedEnvironmentError``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / paper.TS)}

    def __init__(
        self,
        plant: str = "kinematic",
        track: str | Track = "competition",
        laps: int = 1,
        start_offset_px: float = 0.0,
        measurement_noise_px: float = 0.0,
        robot: RobotParameters | dict | None = None,
        render_mode: str | None = None,
        obs_mode: str = "centroid",
        camera: CameraParameters | dict | None = None,
        centroid_method: str | None = None,
        physics_substeps: int | None = None,
        conditions: str | Conditions | World = "nominal",
        disturbances: str | DisturbanceParameters | None = None,
        dynamics: DynamicParameters | dict | None = None,
    ) -> None:
        spec = plant_spec(plant)
        self.conditions = resolve_conditions(conditions)
        if self.conditions is not None and not spec.conditions:
            raise ValueError(
                f"plant={plant!r} takes no conditions yet (its robot is its own parameter "
                "set, not RobotParameters): use conditions='nominal', or plant='kinematic'"
            )
        if (
            isinstance(self.conditions, Conditions)
            and self.conditions.robots == "ensemble"
            and (robot is not None or camera is not None)
        ):
            raise ValueError(
                "conditions with robots='ensemble' draw the robot and camera: "
                "do not pass robot= or camera= as well"
            )
        if obs_mode not in OBS_MODES:
            raise ValueError(
                f"unknown obs_mode {obs_mode!r}: expected one of {', '.join(OBS_MODES)}"
            )
        if obs_mode == "image" and not spec.camera:
            raise ValueError(f"obs_mode='image' needs a plant with a camera, got plant={plant!r}")
        options = _plant_options(spec, camera, centroid_method, physics_substeps)
        if dynamics is not None:
            if plant != "dynamic":
                raise ValueError(
                    "dynamics= sets the dynamic plant's DynamicParameters: it needs "
                    f"plant='dynamic', got plant={plant!r}"
                )
            options["params"] = check.parameters("dynamics", dynamics, DynamicParameters)
        #: The camera the conditions perturb (None: the plant's default).
        self._camera_params = options.get("camera")
        if isinstance(track, str):
            track = make_track(track)
        elif not isinstance(track, Track):
            raise TypeError(f"track must be a name or a Track, got {type(track).__name__}")
        laps = check.check_integer("laps", laps, 1)
        if laps > 1 and not track.closed:
            raise ValueError(
                f"laps={laps} on the open track {track.name!r}: an open road is driven once, "
                "so laps must be 1"
            )
        check.check_range("start_offset_px", start_offset_px, 0.0, _HALF_WIDTH, upper_open=True)
        check.check_range("measurement_noise_px", measurement_noise_px, 0.0, math.inf)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}: expected None or "
                f"{', '.join(self.metadata['render_modes'])}"
            )
        self.plant_name = plant
        self.track = track
        self.laps = laps
        self.start_offset_px = float(start_offset_px)
        self.measurement_noise_px = float(measurement_noise_px)
        self._noise_px = self.measurement_noise_px
        self.robot = check.parameters("robot", robot, RobotParameters) or RobotParameters()
        check_plant(
            self.conditions,
            spec.camera,
            spec.effects,
            plant=plant,
            robot=self.robot,
            camera_params=self._camera_params or CameraParameters(),
            track=track,
        )
        self.render_mode = render_mode
        self.obs_mode = obs_mode

        self.action_space = spaces.Box(-DV_MAX, DV_MAX, shape=(1,), dtype=np.float32)
        if obs_mode == "image":
            width, height = IMAGE_OBS_SIZE
            self.observation_space = spaces.Box(0, 255, shape=(height, width, 1), dtype=np.uint8)
        else:
            self.observation_space = spaces.Box(
                0.0, float(paper.IMAGE_WIDTH_PX), shape=(1,), dtype=np.float32
            )
        # The plant behind its interface (amr_gym.plants.base.Plant): the env uses nothing
        # else of it.
        self._has_camera = spec.camera
        # Any: the camera plants add image(), set_floor()... to the Plant protocol.
        self.sim: Any = make_plant(plant, track, self.robot, paper.TS, **options)
        self.lap_counter = LapCounter(track, self.laps)
        #: Arc length of one step at the nominal speed: the unit of the progress term.
        self._nominal_step_length = self.robot.nominal_speed * paper.TS
        self._renderer = None
        #: Lifecycle: "new" (before the first reset), "running", "ended" (terminated),
        #: "closed". Only "running" steps.
        self._phase = "new"
        self._init_disturbances(disturbances, spec.camera, options.get("centroid_method"))
        self._reset_state()

    def _init_disturbances(
        self, disturbances, has_camera: bool, centroid_method: str | None
    ) -> None:
        """Validate ``disturbances`` (see the class docstring) and keep its parameters."""
        self.disturbances = resolve_disturbances(disturbances)
        self._floor: Any = None  # the floor drawn at the last reset
        if self.disturbances is None:
            return
        if not has_camera:
            raise ValueError(
                f"disturbances need a plant with a camera, got plant={self.plant_name!r}"
            )
        if self.disturbances.active and centroid_method == "fast":
            raise ValueError(
                "disturbances are on but centroid_method='fast' does not see them (it takes "
                "polygon moments of the painted line): use centroid_method='raster' (or "
                "'threshold')"
            )

    def _draw_floor(self) -> None:
        """Draw this episode's floor from a generator spawned from ``np_random`` (the
        env's own draws stay the same) and give it to the plant.
        """
        assert self.disturbances is not None  # called only with disturbances=
        self._floor = self.disturbances.draw(self.np_random.spawn(1)[0], self.track)
        self.sim.set_floor(self._floor)

    def _reset_state(self) -> None:
        self._steps = 0
        self.time = 0.0
        self._lap_times_seen: tuple[float, ...] = ()
        self._s = self.track.start_s
        self._trail: deque[tuple[float, float]] = deque(maxlen=RENDER_HISTORY)
        self._centroids: deque[float] = deque(maxlen=RENDER_HISTORY)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a new episode; see the class docstring for the starting state.

        ``options`` must be None or a dict of the keys in :data:`RESET_OPTIONS` (none yet).
        """
        check.check_reset_options(options, RESET_OPTIONS)
        super().reset(seed=check.check_seed(seed))
        if self.disturbances is not None:
            self._draw_floor()
        offset = 0.0
        if self.start_offset_px > 0.0:
            offset = float(self.np_random.uniform(-self.start_offset_px, self.start_offset_px))
        world = self._draw_world()
        if world is None:
            self.sim.reset(offset)
        else:
            self._floor_from_world(world)
            self.sim.reset(offset, world)
        self.lap_counter.reset()
        self._reset_state()
        self._phase = "running"
        local = self.sim.local
        self._s = local.s
        terms = {"progress": 0.0, "tracking": 0.0, "effort": 0.0, "failure": 0.0}
        obs, info = self._observe(
            local, 0.0, terms, bool(self.sim.line_visible), self.sim.centroid_px
        )
        if world is not None:
            info["conditions"] = world.to_info()
        if self._floor is not None:
            info["disturbances"] = self._floor.describe()
        return obs, info

    def _floor_from_world(self, world: World) -> None:
        """The floor of a drawn world's disturbance preset, recreated from its seed (an
        explicit ``disturbances=`` keyword takes precedence).
        """
        if self.disturbances is not None or world.disturbances in (None, "none"):
            return
        params = resolve_disturbances(world.disturbances)
        assert params is not None  # a preset name, not "none"
        self._floor = params.from_seed(world.disturbance_seed, self.track)
        self.sim.set_floor(self._floor, centroid_blind=True)

    def _draw_world(self) -> World | None:
        """This episode's world (None when nominal), its noise and progress unit."""
        if self.conditions is None:
            return None
        world = self.conditions
        if isinstance(world, Conditions):
            world = world.draw(
                self.np_random.spawn(1)[0], self.robot, self._camera_params, self.track
            )
        self._noise_px = math.hypot(self.measurement_noise_px, world.measurement_noise_px)
        self._normals: list[float] = []
        self._nominal_step_length = world.robot.nominal_speed * paper.TS
        return world

    def step(self, action):
        """Apply ``dV = action[0]`` volts for one period of 0.05 s."""
        if self._phase != "running":
            self._refuse("step")
        dv = self._validate_action(action)
        sim = self.sim
        sim.step(dv)
        self._steps += 1
        # From the step count, not a running sum, so that no rounding accumulates.
        self.time = self._steps * _TS
        local = sim.local
        self._s = local.s
        advance = self.lap_counter.update(local.s, self.time)
        visible = bool(sim.line_visible)
        centroid = sim.centroid_px
        error = centroid - paper.REFERENCE_PX
        # The terms in plain floats; their sum, in this order, is the reward.
        progress = advance / self._nominal_step_length
        tracking = -min((error / _HALF_WIDTH) ** 2, 1.0)
        effort = -EFFORT_WEIGHT * (dv / DV_MAX) ** 2
        failure = 0.0 if visible else FAILURE_REWARD
        terms = {"progress": progress, "tracking": tracking, "effort": effort, "failure": failure}
        obs, info = self._observe(local, dv, terms, visible, centroid)
        terminated = self.lap_counter.done or not visible
        if terminated:
            self._phase = "ended"
        return obs, progress + tracking + effort + failure, terminated, False, info

    def _refuse(self, what: str) -> None:
        """Raise the error of calling ``what`` outside a running episode."""
        raise check.lifecycle_error(what, self._phase, "AMRTrackEnv")

    def _validate_action(self, action) -> float:
        if (
            type(action) is np.ndarray
            and action.shape == (1,)
            and (action.dtype is _FLOAT32 or action.dtype.kind in "fiu")
        ):  # the common case (a float32 array from the action space or a policy), fast
            dv = float(action.item())
            if math.isfinite(dv):
                return min(max(dv, -DV_MAX), DV_MAX)
        dv = check.action_to_dv(action)
        return min(max(dv, -DV_MAX), DV_MAX)

    def _observe(
        self, local, dv: float, terms: dict[str, float], visible: bool, true_centroid: float
    ):
        """The observation and the info dict of the state now: ``terms`` becomes
        ``info["reward_terms"]``; ``visible`` and ``true_centroid`` are the plant's
        ``line_visible`` and ``centroid_px``.
        """
        measured = true_centroid
        if self._noise_px > 0.0:
            if self.conditions is None:
                measured += float(self.np_random.normal(0.0, self._noise_px))
            else:  # drawn in blocks (one numpy call per 256 steps), also from np_random
                if not self._normals:
                    self._normals = self.np_random.standard_normal(256).tolist()
                measured += self._noise_px * self._normals.pop()
        measured = min(max(measured, 0.0), _IMAGE_WIDTH)
        if self.render_mode is not None:  # history for the picture only
            pose = self.sim.pose
            self._trail.append((pose.x, pose.y))
            self._centroids.append(measured)
        if self.obs_mode == "image":
            obs = self.sim.image(IMAGE_OBS_SIZE)[:, :, None]
        else:
            obs = np.array([measured], dtype=np.float32)
        laps = self.lap_counter
        info = {
            "centroid_px": true_centroid,
            "tracking_error_px": true_centroid - paper.REFERENCE_PX,
            "lateral_error_m": local.lateral,
            "heading_error_rad": local.heading_error,
            "s_m": local.s,
            "line_visible": visible,
            "lap_progress": laps.lap_progress,
            "total_progress": laps.total_progress,
            "laps_completed": len(laps.lap_times),
            "lap_times": self._lap_times(),
            "dv": dv,
            "reward_terms": terms,
        }
        return obs, info

    def _lap_times(self) -> tuple[float, ...]:
        """The lap times so far, rounded to 1e-9 s: whole control periods, printed as such
        (``33.9``, not the ``33.90000000000021`` of a difference of sums).
        """
        times = self.lap_counter.lap_times
        if len(times) != len(self._lap_times_seen):
            self._lap_times_seen = tuple(round(t, 9) for t in times)
        return self._lap_times_seen

    def render(self):
        """An RGB top-down frame (``render_mode="rgb_array"``), else None. Works after the
        episode ended (for the last frame), not before the first reset nor after close.
        """
        if self._phase in ("new", "closed"):
            self._refuse("render")
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from amr_gym.world.render import TopDownRenderer

            self._renderer = TopDownRenderer(self.track)
        if not self._has_camera:
            return self._renderer.draw(self.sim.pose, self._trail, self._centroids)
        sim = self.sim
        return self._renderer.draw(
            sim.pose,
            self._trail,
            self._centroids,
            footprint=sim.camera.footprint_world(sim.pose),
            camera_image=sim.image(),
            camera_centroid=sim.measurement,
            floor=self._floor,
        )

    def close(self) -> None:
        """Release the renderer; ``step`` and ``render`` then raise until ``reset()``."""
        self._renderer = None
        self._phase = "closed"
        super().close()


def _plant_options(spec, camera, centroid_method, physics_substeps) -> dict[str, Any]:
    """The plant's constructor options from the env's camera arguments (``None``: the
    plant's default); a plant without a camera takes none of them.
    """
    given = {
        name: value
        for name, value in (
            ("camera", camera),
            ("centroid_method", centroid_method),
            ("physics_substeps", physics_substeps),
        )
        if value is not None
    }
    if not spec.camera:
        if given:
            names = ", ".join(f"{name}={value!r}" for name, value in given.items())
            raise ValueError(
                f"plant={spec.name!r} has no camera and no physics sub-steps: it takes none "
                f"of camera, centroid_method, physics_substeps (got {names})"
            )
        return {}
    method = "fast" if centroid_method is None else centroid_method
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(
            f"unknown centroid_method {method!r}: expected one of {', '.join(METHODS)}"
        )
    substeps = DEFAULT_SUBSTEPS
    if physics_substeps is not None:
        substeps = check.check_integer("physics_substeps", physics_substeps, 1, MAX_SUBSTEPS)
    camera = check.parameters("camera", camera, CameraParameters)
    if camera is not None and camera.width_px != paper.IMAGE_WIDTH_PX:
        raise ValueError(
            f"camera width_px must be the paper's {paper.IMAGE_WIDTH_PX} (the observation "
            f"space is [0, {paper.IMAGE_WIDTH_PX}] px and the reference "
            f"{paper.REFERENCE_PX:g} px), got {camera.width_px}"
        )
    return dict(camera=camera, substeps=substeps, centroid_method=method)
