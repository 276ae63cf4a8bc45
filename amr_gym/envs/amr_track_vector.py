"""The native vector env of ``AMRTrack-v0``: N robots stepped in one compiled call."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from amr_gym import paper
from amr_gym.envs import _validation as check
from amr_gym.envs import _vector_conditions as vc
from amr_gym.envs import _vector_info, _vector_tables
from amr_gym.envs._task_random import task_generator
from amr_gym.envs._vector_attrs import SubEnvAttributes
from amr_gym.envs._vector_camera import FRAME_INDEX, FrameCameras
from amr_gym.envs._vector_random import SubEnvRandom
from amr_gym.envs.amr_track import DV_MAX, EFFORT_WEIGHT, FAILURE_REWARD, AMRTrackEnv
from amr_gym.plants import _batch_kernels as bk
from amr_gym.plants import plant_spec
from amr_gym.plants.conditions import Conditions
from amr_gym.world import geometry
from amr_gym.world.disturbances import resolve_disturbances

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2
_WIDTH = float(paper.IMAGE_WIDTH_PX)
#: The reward terms, in the order of the batch kernel's columns.
TERMS = _vector_info.TERMS
_SYNC = 'gym.make_vec("AMRTrack-v0", num_envs, vectorization_mode="sync", ...)'


#: The plants the batch kernels step (:mod:`amr_gym.plants._batch_kernels`). Not the
#: dynamic plant (pymunk), by choice: its own step (Chipmunk's solver and the sub-step
#: loop over it) is about 60% of a dynamic env step (``benchmarks/bench_dynamic.py``: 35
#: of 59 us), so batching everything else around N scalar plants would gain at most
#: about 2x, and many bodies in one pymunk Space would solve them together (one
#: broadphase, one constraint order), which cannot be checked bit for bit against the
#: scalar plant's own Space. No leaderboard tier runs it; ``vectorization_mode="sync"``
#: steps it.
BATCHED_PLANTS: tuple[str, ...] = ("kinematic", "identified")
#: The keys ``reset(options=...)`` takes.
RESET_OPTIONS = frozenset({"reset_mask"})


class AMRTrackVectorEnv(SubEnvAttributes, VectorEnv):
    r"""``num_envs`` copies of :class:`~amr_gym.envs.amr_track.AMRTrackEnv`, stepped together.

    ``gym.make_vec("AMRTrack-v0", num_envs=N, vectorization_mode="vector_entry_point",
    **kwargs)`` builds it (the registration's ``max_episode_steps`` becomes its time limit).

    ## Description
    Every robot of the batch is a row of arrays; one call of a compiled kernel
    (:mod:`amr_gym.plants._batch_kernels`, ``numba.prange`` over robots) steps them all. The
    kernels call the scalar env's own compiled functions (physics sub-steps, projection on
    the track, the camera's fast centroid), so **sub-env i is the scalar env**: with the
    same seed it gives bit-identical observations, rewards, terminations and truncations,
    resets included (``tests/test_vector_env.py``, every built-in track, both plants, noise
    and start offsets on). Resets run the scalar plant's own ``reset``.

    Batched: ``plant="identified"`` and ``plant="kinematic"``. Compiled: the fast
    centroid with ``obs_mode="centroid"`` (one kernel call a step). **The image paths**
    (:mod:`amr_gym.envs._vector_camera`): ``centroid_method="raster"`` or
    ``"threshold"``, explicit ``disturbances=`` (v0's and v1's draw of the episode's
    floor) and ``obs_mode="image"`` (``(N, 60, 80, 1)`` uint8, the image of the frame the
    controller gets): the kernel moves the robots and queues their frames, then each
    frame taken this step is measured by its sub-env's own camera (the scalar plant's of
    the episode, its floor set as the scalar env sets it) at the pose then with its frame
    index: the raster centroid of all robots in one compiled call
    (:class:`~amr_gym.world.raster_batch.CompiledRasterCameras`, OpenCV's fill, outline
    and 2x area downscale reproduced bit for bit, the floor's gaps, flaws, shadows, light
    and noise included; ``results/benchmarks.md``, ``bench_raster``), the threshold
    centroid and the image per robot (the documented per-robot fallback, whose cost is
    the scalar camera's: at N = 64 as many image steps per second as the scalar env,
    within a shared machine's noise, ``benchmarks/bench_vector_images.py``), with
    everything else batched. Sub-env i is the
    scalar env bit for bit there too (``tests/test_vector_env_raster.py``).
    ``render_mode`` and ``plant="dynamic"`` (pymunk, a rigid body per Space; see
    :data:`BATCHED_PLANTS`) raise here: use ``vectorization_mode="sync"`` for them.

    ## Conditions
    ``conditions`` (:mod:`amr_gym.plants.conditions`): a preset, a ``Conditions`` or a
    ``World`` for every sub-env, or a list of them cycled over the sub-envs like
    ``track``. Each sub-env draws its world at each of its resets as the scalar env does
    (a child generator spawned from its ``np_random``; the scalar plant's own ``reset``
    places the robot), and the kernels apply the world's robot, camera, motor asymmetry,
    battery sag, latency, latency jitter, dropped frames and noise with the scalar
    plant's arithmetic: sub-env i stays the scalar env bit for bit, reset ``info
    ["conditions"]`` included. A condition's image disturbances (``"randomized"``,
    ``"shifted"``) change nothing the fast centroid sees, so they are exact too: on the
    compiled path the vector env does not draw their floor (0.1 s a reset), so its reset
    info has no ``"disturbances"`` (the world's ``disturbance_seed`` recreates it); the
    image paths draw it, as the scalar env, and report it. A ``World`` or
    ``Conditions`` field the kernels do not know raises unless it keeps its default.

    ## Spaces
    ``single_action_space = Box(-3.5, 3.5, (1,), float32)``,
    ``single_observation_space = Box(0, 320, (1,), float32)``, batched to ``(N, 1)``.

    >>> env = AMRTrackVectorEnv(num_envs=3, plant="identified")
    >>> env.observation_space, env.action_space
    (Box(0.0, 320.0, (3, 1), float32), Box(-3.5, 3.5, (3, 1), float32))

    ## Tracks
    ``track``: one name or :class:`~amr_gym.world.track.Track` for every sub-env, a list
    cycled over the sub-envs (sub-env i drives ``track[i % len(track)]``), or a family
    ``"generated-A..B"``. Tracks of different point counts share one call (packed tables,
    :mod:`amr_gym.envs._vector_tables`). ``track_sampling="random"`` (training) instead
    draws each episode's track from the list with the sub-env's generator (then sub-env i
    is no longer the scalar env of one track).

    ## Autoreset and info
    ``autoreset_mode``: ``NEXT_STEP`` (default), ``SAME_STEP`` (the final observation and
    info in ``info["final_obs"]`` / ``info["final_info"]``) or ``DISABLED`` (reset with
    ``options={"reset_mask": mask}``); ``metadata["autoreset_mode"]`` says which. ``info``
    follows Gymnasium's vector conventions: every key of the scalar env's info as an array
    of N values with its ``_key`` mask (``reward_terms`` a nested dict of them). An
    evaluation loop that holds its finished sub-envs (:meth:`hold`) can step with
    :meth:`step_without_info` and read :attr:`scored_centroid_px`, :attr:`last_dv` and,
    when an episode ends, :meth:`current_info` (the same values, without building the
    info every step).

    ## Seeding
    ``reset(seed=s)`` seeds sub-env i with ``s + i`` (a list gives one seed each), exactly
    as the scalar env's ``np_random``; every draw (start offset, measurement noise) comes
    from that sub-env's generator, in the scalar env's order (the noise is drawn in
    blocks and rewound at an episode's end: :mod:`amr_gym.envs._vector_random`).

    ## Checks
    Every action, seed and option the scalar env refuses is refused, with its message
    (:mod:`amr_gym.envs._validation`); ``step`` before ``reset`` raises ``ResetNeeded``, and
    ``step``, ``call``, ``get_attr`` and ``set_attr`` after ``close`` raise
    ``ClosedEnvironmentError`` until ``reset``. ``call`` / ``get_attr`` / ``set_attr`` follow
    ``SyncVectorEnv`` (:mod:`amr_gym.envs._vector_attrs`: per sub-env ``track``,
    ``np_random``, ``np_random_seed``; other names are the vector env's, shared).

    ## Arguments
    The scalar env's (``plant``, ``track``, ``laps``, ``start_offset_px``,
    ``measurement_noise_px``, ``robot``, ``obs_mode``, ``camera``, ``centroid_method``,
    ``physics_substeps``, ``conditions``, ``render_mode``), validated by it, plus ``num_envs``,
    ``max_episode_steps`` (None: no time limit), ``autoreset_mode``,
    ``track_sampling`` (``"cycle"`` or ``"random"``) and ``num_threads`` (threads of the
    kernel's ``prange``, default 1; None: numba's setting. More pays only on idle cores:
    on a busy machine, threads that wait for a core cost more than they share;
    ``benchmarks/bench_vector.py`` measures both).

    ## Version History
    - v0 (amr-gym 0.1): first version.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    #: AMRTrack-v1's semantics (:class:`~amr_gym.envs.amr_track_vector_v1.AMRTrackV1VectorEnv`).
    _v1 = False

    def __init__(
        self,
        num_envs: int = 1,
        plant: str = "kinematic",
        track="competition",
        laps: int = 1,
        start_offset_px: float = 0.0,
        measurement_noise_px: float = 0.0,
        robot=None,
        render_mode: str | None = None,
        obs_mode: str = "centroid",
        camera=None,
        centroid_method: str | None = None,
        physics_substeps: int | None = None,
        conditions="nominal",
        disturbances=None,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        track_sampling: str = "cycle",
        num_threads: int | None = 1,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}"
            )
        mode = _vector_info.autoreset_mode(autoreset_mode)
        if track_sampling not in ("cycle", "random"):
            raise ValueError(
                f"unknown track_sampling {track_sampling!r}: expected 'cycle' or 'random'"
            )
        if num_threads is not None and (
            isinstance(num_threads, bool)
            or not isinstance(num_threads, (int, np.integer))
            or not 1 <= num_threads <= numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
        ):
            raise ValueError(
                f"num_threads must be None or an integer in [1, "
                f"{numba.config.NUMBA_NUM_THREADS}], got {num_threads!r}"  # type: ignore[attr-defined]
            )
        self.num_threads = None if num_threads is None else int(num_threads)
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r} is not batched: the vector env renders "
                f"nothing; use {_SYNC} to render sub-envs"
            )
        plant_spec(plant)  # an unknown plant: the registry's error
        if plant not in BATCHED_PLANTS:
            raise ValueError(
                f"plant={plant!r} is not batched (only {', '.join(BATCHED_PLANTS)} have "
                f"compiled batch kernels): use {_SYNC}"
            )
        kwargs = dict(
            plant=plant,
            laps=laps,
            start_offset_px=start_offset_px,
            measurement_noise_px=measurement_noise_px,
            robot=robot,
            obs_mode=obs_mode,
            camera=camera,
            centroid_method=centroid_method,
            physics_substeps=physics_substeps,
        )
        self.num_envs = int(num_envs)
        self.tracks = _vector_tables.track_list(track, self.num_envs)
        self.conditions = vc.conditions_list(conditions, self.num_envs)
        kwargs["disturbances"] = disturbances
        self._packed = _vector_tables.pack_tracks(
            self.tracks, lambda t: AMRTrackEnv(track=t, **kwargs)
        )
        first = self._packed.envs[0]
        for value in vc.distinct(self.conditions):  # the scalar env's checks of each
            if value is not None:
                AMRTrackEnv(track=first.track, conditions=value, **kwargs)
        #: The floor's disturbances (resolved ``disturbances=``; None: the nominal floor).
        self.disturbances = first.disturbances
        self.obs_mode = first.obs_mode
        self.centroid_method = getattr(first.sim, "centroid_method", None)
        self._camera_params = first._camera_params
        self._drawn = np.array([c is not None for c in self.conditions], dtype=np.bool_)
        self.plant_name, self.laps = first.plant_name, first.laps
        self.start_offset_px = first.start_offset_px
        self.measurement_noise_px = first.measurement_noise_px
        self.robot = first.robot
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.autoreset_mode = mode
        self.track_sampling = track_sampling
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._kinematic = self._packed.cameras is not None
        #: The image paths' cameras (raster or threshold centroid, image observations:
        #: :mod:`amr_gym.envs._vector_camera`), else None (the compiled fast path alone).
        self._frame_cameras: FrameCameras | None = None
        if self._kinematic and (self.centroid_method != "fast" or self.obs_mode == "image"):
            self._frame_cameras = FrameCameras(
                self.num_envs, str(self.centroid_method), self.obs_mode == "image"
            )
        self._constants()
        self._allocate()

    # ------------------------------------------------------------------ construction
    def _constants(self) -> None:
        sim = self._packed.envs[0].sim
        self._search = (geometry._LOCAL_HALF_WINDOW, geometry._MAX_WINDOW_SHIFTS)
        self._reward_constants = (
            paper.REFERENCE_PX,
            _HALF_WIDTH,
            EFFORT_WEIGHT,
            DV_MAX,
            FAILURE_REWARD,
        )
        self._kernel_constants: bk.KinematicConstants | bk.IdentifiedConstants
        if self._kinematic:
            self._kernel_constants = bk.KinematicConstants(
                paper.V_NOMINAL, paper.V_MAX, sim.drive.dt, sim.drive.substeps,
                *self._search, paper.TS, self.laps,
            )  # fmt: skip
        else:
            p = sim.plant
            self._kernel_constants = bk.IdentifiedConstants(
                p._a11, p._a12, p._a21, p._a22, p._b1, p._b2, *self._search, paper.TS, self.laps
            )

    def _allocate(self) -> None:
        n = self.num_envs
        self._track_id = self._packed.track_id.copy()
        #: The robot table: a record of arrays (kinematic) or one (N, 4) array (identified).
        self._robots: Any
        if self._kinematic:
            width = vc.UNIFORM_BLOCK if self._drawn.any() else 1
            self._robots = bk.KinematicRobots(
                params=np.zeros((n, 14)),
                frame_state=np.zeros((n, 5), dtype=np.int64),
                uniforms=np.zeros((n, width)),
                footprints=np.zeros((n, 4, 2)),
                planes=np.zeros((n, 4, 3)),
                homographies=np.zeros((n, 3, 3)),
            )
            depth = self.robot.latency_frames + 1
            # The ground truth of the pose now (v1 scores and ends on it).
            columns = bk.FRAME_COLUMNS + (self._frame_cameras is not None)  # + FRAME_INDEX
            self._kinematic_state = bk.KinematicState(
                state=np.zeros((n, 8)),
                frames=np.zeros((n, depth, columns)),
                visible=np.zeros((n, depth), dtype=np.bool_),
                true_centroid=np.zeros(n),
                true_visible=np.ones(n, dtype=np.bool_),
            )
            self._state = self._kinematic_state.state
            self._frame_rngs: list = [None] * n
            self._cameras: list = [None] * n
        else:
            self._state = np.zeros((n, 9))
            self._robots = np.zeros((n, 4))
        self._step_length = np.zeros(n)
        self._noise = np.full(n, self.measurement_noise_px)
        self._normals = vc.EpisodeNormals(n if self._drawn.any() else 0)  # none if nominal
        self._noise_mode = np.zeros(n, dtype=np.int8)  # see bk.finish_step
        self._world_info = np.full(n, None, dtype=object)
        #: Each sub-env's floor (kept from episode to episode as the scalar env's
        #: ``_floor``) and its ``describe()`` for reset's info, when floors are drawn.
        self._floors: list = [None] * n
        self._floor_info = np.full(n, None, dtype=object)
        self._laps = bk.Laps(
            state=np.zeros((n, 4)),
            n_laps=np.zeros(n, dtype=np.int64),
            times=np.full((n, self.laps), np.nan),
            advance=np.zeros(n),
        )
        self._lap, self._n_laps, self._lap_times = self._laps[:3]
        self._lap_tuples = np.empty(n, dtype=object)
        self._lap_tuples[:] = [()] * n
        self._laps_seen = np.zeros(n, dtype=np.int64)  # laps in _lap_tuples
        self._centroid = np.zeros(n)
        self._visible = np.ones(n, dtype=np.bool_)
        self._measured = np.zeros(n)
        self._dv = np.zeros(n)
        self._terms = np.zeros((n, 4))
        self._reward = np.zeros(n)
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._needs_reset = np.zeros(n, dtype=np.bool_)
        self._held = np.zeros(n, dtype=np.bool_)  # see hold()
        self._random = SubEnvRandom(n, self.measurement_noise_px)
        self._two = 2.0
        self._kernel_arguments()

    def _kernel_arguments(self) -> None:
        """The batch kernel's records after ``active, dv, track_id`` (again when one
        changes: :meth:`_frame_depth`).
        """
        records: tuple[Any, ...]
        if self._kinematic:
            records = (self._packed.cameras, self._robots, self._kinematic_state)
        else:
            records = (self._robots, self._state)
        records += (self._laps, self._kernel_constants)
        self._kernel_args = bk.as_arguments(self._packed.tracks, *records)

    def _frame_depth(self, depth: int) -> None:
        """Room for ``depth`` frames per robot (a world with more latency grows it)."""
        ks = self._kinematic_state
        have = ks.frames.shape[1]
        if depth > have:
            pad = ((0, 0), (0, depth - have))
            self._kinematic_state = ks._replace(
                frames=np.pad(ks.frames, (*pad, (0, 0))), visible=np.pad(ks.visible, pad)
            )
            self._kernel_arguments()

    # ------------------------------------------------------------------ properties
    @property
    def np_random_seed(self) -> tuple[int | None, ...]:  # type: ignore[override]
        """The seed each sub-env's generator was last seeded with."""
        return tuple(self._random.seeds)

    @property
    def sub_env_np_random(self) -> tuple[np.random.Generator | None, ...]:
        """Each sub-env's generator (None before its first reset)."""
        return tuple(self._random.generators)

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) each robot's pose ``x, y, theta`` now."""
        cols = [bk.KX, bk.KY, bk.KTHETA] if self._kinematic else [bk.IX, bk.IPY, bk.ITHETA]
        return self._state[:, cols].copy()

    @property
    def per_robot_cameras(self) -> bool:
        """Whether the image paths run (raster or threshold centroid, image observations:
        each frame measured, each image drawn, by its robot's own camera).
        """
        return self._frame_cameras is not None

    def track_of(self, i: int):
        """Sub-env ``i``'s current track."""
        return self._packed.envs[self._track_id[i]].track

    # ------------------------------------------------------------------ reset
    def _reset_one(self, i: int, seed: int | None) -> None:
        rng = self._random.start_episode(i, seed)
        if self.track_sampling == "random":
            self._track_id[i] = int(rng.integers(len(self._packed.envs)))
        env = self._packed.envs[self._track_id[i]]
        if self.disturbances is not None:  # AMRTrackEnv._draw_floor (v1's: a task's)
            child = task_generator(rng, env.track) if self._v1 else rng.spawn(1)[0]
            self._set_floor(i, self.disturbances.draw(child, env.track))
        offset = 0.0
        if self.start_offset_px > 0.0:
            offset = float(rng.uniform(-self.start_offset_px, self.start_offset_px))
        world = self._draw_world(i, rng)
        sim = env.sim
        if world is not None and self._frame_cameras is not None:
            self._floor_from_world(i, world, env.track)
        if self.disturbances is not None or self._frame_cameras is not None:
            sim.set_floor(self._floors[i], centroid_blind=True)  # the plant serves many
        if world is None:
            sim.reset(offset)
        else:
            sim.reset(offset, world)
        local = sim.local
        self._step_length[i] = sim.robot.nominal_speed * paper.TS
        if self._kinematic:
            self._reset_kinematic(i, sim, world)
        else:
            pose = sim.pose
            self._state[i] = (
                sim.s, sim.plant._y, sim.plant._dy, pose.x, pose.y, pose.theta,
                local.s, local.lateral, local.heading_error,
            )  # fmt: skip
            self._robots[i] = vc.identified_row(sim)
        self._centroid[i] = sim.centroid_px
        self._visible[i] = bool(sim.line_visible)
        if self._kinematic and self._v1:
            truth, ks = sim.true_measurement, self._kinematic_state
            ks.true_centroid[i], ks.true_visible[i] = truth.centroid_px, truth.visible
        self._lap[i] = (0.0, env.track.start_s, 0.0, 0.0)
        self._n_laps[i] = 0
        self._lap_times[i] = np.nan
        self._lap_tuples[i] = ()
        self._laps_seen[i] = 0
        self._elapsed[i] = 0
        self._dv[i] = 0.0
        self._terms[i] = 0.0
        self._reward[i] = 0.0
        measured = self._centroid[i]
        self._noise_mode[i] = 0
        if self._drawn[i]:
            self._noise_mode[i] = 2 if self._noise[i] > 0.0 else 0
            if self._noise[i] > 0.0:
                measured += (
                    self._noise[i] * self._normals.take(np.array([i]), self._random.generators)[0]
                )
        elif self.measurement_noise_px > 0.0:
            measured += float(rng.normal(0.0, self.measurement_noise_px))
            self._random.refill(i)
            self._noise_mode[i] = 1
        self._measured[i] = min(max(measured, 0.0), _WIDTH)
        if self._v1 and not self._visible[i]:  # nothing detected yet: hold the reference
            self._measured[i] = paper.REFERENCE_PX

    def _set_floor(self, i: int, floor) -> None:
        self._floors[i] = floor
        self._floor_info[i] = None if floor is None else floor.describe()

    def _floor_from_world(self, i: int, world, track) -> None:
        """``AMRTrackEnv._floor_from_world``: a drawn world's floor, from its seed (the
        image paths only: the fast centroid does not see it).
        """
        if self.disturbances is not None or world.disturbances in (None, "none"):
            return
        params = resolve_disturbances(world.disturbances)
        assert params is not None  # a preset name, not "none"
        self._set_floor(i, params.from_seed(world.disturbance_seed, track))

    def _draw_world(self, i: int, rng: np.random.Generator):
        """Sub-env ``i``'s world of this episode (``AMRTrackEnv._draw_world``), or None."""
        world = self.conditions[i]
        if world is None:
            return None
        if isinstance(world, Conditions):
            child = task_generator(rng, self.track_of(i)) if self._v1 else rng.spawn(1)[0]
            world = world.draw(child, self.robot, self._camera_params)
            vc.check_known(world)
        self._noise[i] = vc.noise_px(self.measurement_noise_px, world)
        self._normals.start(i)
        self._world_info[i] = world.to_info()
        return world

    def _reset_kinematic(self, i: int, sim, world) -> None:
        """Sub-env ``i``'s rows from its kinematic plant, just reset."""
        pose, drive, local = sim.drive.pose, sim.drive, sim.local
        self._state[i] = (
            pose.x, pose.y, pose.theta, drive.v_right, drive.v_left,
            local.s, local.lateral, local.heading_error,
        )  # fmt: skip
        robots = self._robots
        row, frame_state = vc.kinematic_row(sim, world)
        robots.params[i], robots.frame_state[i] = row, frame_state
        latency, ideal = frame_state[bk.FS_LATENCY], frame_state[bk.FS_IDEAL]
        self._frame_depth(latency + 1 if ideal else latency + 3)
        ks, m = self._kinematic_state, sim.measurement
        ks.frames[i, : latency + 1 if ideal else 1, : bk.FRAME_COLUMNS] = (
            pose.x, pose.y, pose.theta, local.s, m.centroid_px, -1.0,
        )  # fmt: skip
        ks.visible[i] = m.visible
        camera = sim.camera
        if self._frame_cameras is not None:  # its own camera, the reset's frame index 0
            ks.frames[i, :, FRAME_INDEX] = 0.0
            camera = self._frame_cameras.reset(i, sim)
            if self._frame_cameras.images:
                self._frame_cameras.draw([i], ks.frames)
        args = camera._kernel_args
        robots.footprints[i], robots.planes[i], robots.homographies[i] = args[5:8]
        self._cameras[i] = camera
        if not ideal:
            self._frame_rngs[i] = np.random.default_rng(world.seed)
            robots.uniforms[i] = self._frame_rngs[i].random(vc.UNIFORM_BLOCK)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every sub-env (or those of ``options["reset_mask"]``); see Seeding."""
        seeds = check.vector_seeds(seed, self.num_envs)
        check.check_reset_options(options, RESET_OPTIONS)
        mask = np.ones(self.num_envs, dtype=np.bool_)
        if options and "reset_mask" in options:
            mask = check.check_reset_mask(options["reset_mask"], self.num_envs)
        self.closed = False
        self._phase = "running"
        for i in np.flatnonzero(mask):
            self._reset_one(int(i), seeds[i])
        self._needs_reset[mask] = False
        self._held[mask] = False
        return self._obs(), self._info(mask, reset=mask)

    def hold(self, mask) -> None:
        """Stop stepping the sub-envs of ``mask`` (a bool array of N) until their next
        ``reset``: ``step`` leaves them as they are (no physics, no camera, no autoreset;
        reward 0, neither terminated nor truncated; their observation and info stale).
        For an evaluation whose episodes end at different steps
        (:func:`amr_gym.bench.batched.run_batched`): a finished episode then costs
        nothing, where autoreset would start and simulate a new one (on the image paths,
        a raster centroid or image per robot and step). The other sub-envs are unchanged.
        """
        self._held |= self._check_mask("hold(mask): mask must be", mask)

    def _check_mask(self, what: str, mask) -> np.ndarray:
        """``mask`` if it is a numpy bool array of N, else a TypeError saying ``what``."""
        if not (
            isinstance(mask, np.ndarray)
            and mask.dtype == np.bool_
            and mask.shape == (self.num_envs,)
        ):
            raise TypeError(
                f"{what} a numpy bool array of shape ({self.num_envs},), got "
                f"{type(mask).__name__} {getattr(mask, 'dtype', '')} {getattr(mask, 'shape', '')}"
            )
        return mask

    # ------------------------------------------------------------------ step
    def _actions(self, actions) -> np.ndarray:
        if self._phase != "running":
            raise check.lifecycle_error("step", self._phase, type(self).__name__)
        dv = check.actions_to_dv(actions, self.num_envs)
        dv = np.where(-DV_MAX > dv, -DV_MAX, dv)  # min(max(dv, -DV_MAX), DV_MAX)
        return np.where(DV_MAX < dv, DV_MAX, dv)

    def _simulate(self, active: np.ndarray, dv: np.ndarray) -> None:
        if self.num_threads == 1:  # the serial twins: no thread pool to launch
            self._kernels(active, dv, parallel=False)
            return
        before = numba.get_num_threads()
        if self.num_threads is None or before == self.num_threads:
            self._kernels(active, dv)
            return
        numba.set_num_threads(self.num_threads)
        try:
            self._kernels(active, dv)
        finally:
            numba.set_num_threads(before)

    def _kernels(self, active: np.ndarray, dv: np.ndarray, parallel: bool = True) -> None:
        if not self._kinematic:
            step = bk.identified_step if parallel else bk.identified_step_serial
            step(active, dv, self._track_id, *self._kernel_args)
            c = paper.REFERENCE_PX + self._state[:, bk.IY]
            self._centroid[active] = c[active]
            self._visible[active] = ((c >= 0.0) & (c <= paper.IMAGE_WIDTH_PX))[active]
            return
        robots, ks = self._robots, self._kinematic_state
        if self._drawn.any():
            spent = np.flatnonzero(robots.frame_state[:, bk.FS_UPOS] >= vc.UNIFORM_BLOCK)
            for i in spent:  # the scalar plant's next block of 256
                robots.uniforms[i] = self._frame_rngs[i].random(vc.UNIFORM_BLOCK)
            robots.frame_state[spent, bk.FS_UPOS] = 0
        cameras = self._frame_cameras
        taken = None if cameras is None else cameras.taken(active, robots)
        step = bk.kinematic_step if parallel else bk.kinematic_step_serial
        step(active, dv, self._track_id, *self._kernel_args)
        if cameras is not None and taken is not None:  # the raster (threshold) centroid
            cameras.measure(taken, robots, ks)
        if self._v1:
            truth = ks.true_centroid
            for i in np.flatnonzero(active & np.isnan(truth)):  # lost: the episode ends
                x, y, theta = self._state[i, :3]
                pose = geometry.Pose(x, y, theta)
                truth[i] = self._cameras[i].measure(pose, self._state[i, bk.KS]).centroid_px
        centroid = ks.frames[:, 0, 4]
        visible = ks.visible[:, 0]
        for i in np.flatnonzero(active & np.isnan(centroid)):
            centroid[i] = self._lost_centroid(int(i))
        self._centroid[active] = centroid[active]
        self._visible[active] = visible[active]
        if cameras is not None and cameras.images:
            cameras.draw(np.flatnonzero(active), ks.frames)

    def _lost_centroid(self, i: int) -> float:
        """The scalar camera's centroid of a frame without the line (rare: the episode
        ends with it).
        """
        x, y, theta, s = self._kinematic_state.frames[i, 0, :4]
        return self._cameras[i].measure(geometry.Pose(x, y, theta), s).centroid_px

    def _finish(self, active: np.ndarray, dv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rewards, observations, terminations and truncations of the active sub-envs,
        in one compiled call (:func:`amr_gym.plants._batch_kernels.finish_step`).
        """
        if self._noise_mode.any():
            self._random.refill_spent(active & (self._noise_mode == 1))
            if self._drawn.any():
                spent = active & (self._noise_mode == 2)
                self._normals.refill_spent(spent, self._random.generators)
        terminated = np.empty(self.num_envs, dtype=np.bool_)
        truncated = np.empty(self.num_envs, dtype=np.bool_)
        limit = 0 if self.max_episode_steps is None else self.max_episode_steps
        centroid, visible = self._scored()
        bk.finish_step(
            active, self._laps.advance, self._step_length, centroid, dv, visible,
            self._reward_constants, self._two, self._noise_mode, self._noise,
            self._random.block, self._random.pos, self._normals.block, self._normals.left,
            _WIDTH, self._n_laps, self.laps, self._elapsed, limit, self._centroid,
            self._visible, self._v1, self._terms, self._reward, self._dv, self._measured,
            terminated, truncated,
        )  # fmt: skip
        return terminated, truncated

    def _scored(self) -> tuple[np.ndarray, np.ndarray]:
        """The centroid and visibility that score and end an episode: v0 the frame the
        controller gets; v1 the ground truth of the pose now (identified: its centroid).
        """
        if self._v1 and self._kinematic:
            return self._kinematic_state.true_centroid, self._kinematic_state.true_visible
        return self._centroid, self._visible

    def step(self, actions):
        """Apply ``dV = actions[i, 0]`` to every robot for 0.05 s (see Autoreset)."""
        return self._step(actions, True)

    def step_without_info(self, actions):
        """:meth:`step` without its ``info``: ``(obs, reward, terminated, truncated)``,
        for a loop that reads the few values it needs itself (an evaluation,
        :func:`amr_gym.bench.batched.run_batched`: building the info's 30-odd arrays is
        about a quarter of a small batch's step). Everything else is :meth:`step`'s;
        only while no sub-env is due an autoreset (each finished one :meth:`hold` -ed or
        reset), since a reset's info would be lost.

        Raises:
            RuntimeError: a sub-env would be reset by this step (its ``NEXT_STEP``
                autoreset), or the env resets in the step itself (``SAME_STEP``).
        """
        return self._step(actions, False)[:4]

    def _step(self, actions, with_info: bool):
        dv = self._actions(actions)
        mode = self.autoreset_mode
        held = self._held.any()
        if held:
            self._needs_reset &= ~self._held
        if mode == AutoresetMode.DISABLED and self._needs_reset.any():
            raise RuntimeError(
                "autoreset_mode=DISABLED: reset the finished sub-envs with "
                "reset(options={'reset_mask': mask}) before stepping them again"
            )
        restart = self._needs_reset.copy() if mode == AutoresetMode.NEXT_STEP else None
        if not with_info and mode == AutoresetMode.SAME_STEP:
            raise RuntimeError(
                "step_without_info: autoreset_mode=SAME_STEP resets in the step itself; "
                "call step(), or build the env with NEXT_STEP or DISABLED"
            )
        if not with_info and restart is not None and restart.any():
            raise RuntimeError(
                f"step_without_info: sub-envs {np.flatnonzero(restart).tolist()} finished "
                "and would be reset here; hold(mask) them or reset them first, or call step()"
            )
        active = ~restart if restart is not None else np.ones(self.num_envs, dtype=np.bool_)
        if held:
            active &= ~self._held
        self._simulate(active, dv)
        terminated, truncated = self._finish(active, dv)
        for i in np.flatnonzero(self._n_laps != self._laps_seen):
            # Whole periods, rounded as the scalar env's info["lap_times"].
            self._lap_tuples[i] = tuple(
                round(x, 9) for x in self._lap_times[i, : self._n_laps[i]].tolist()
            )
            self._laps_seen[i] = self._n_laps[i]
        reward = self._reward.copy()
        done = terminated | truncated
        if restart is not None:
            for i in np.flatnonzero(restart):
                self._reset_one(int(i), None)
            self._needs_reset = done
            info = self._info(reset=restart) if with_info else None
            return self._obs(), reward, terminated, truncated, info
        if mode == AutoresetMode.SAME_STEP and done.any():
            final_obs, final_info = self._obs(), self._info(done)
            for i in np.flatnonzero(done):
                self._reset_one(int(i), None)
            info = self._info(reset=done)
            objs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                objs[i] = final_obs[i]
            info.update(final_obs=objs, _final_obs=done.copy())
            info.update(final_info=final_info, _final_info=done.copy())
            return self._obs(), reward, terminated, truncated, info
        self._needs_reset = done
        return self._obs(), reward, terminated, truncated, self._info() if with_info else None

    # ------------------------------------------------------------------ obs and info
    def _obs(self) -> np.ndarray:
        if self._frame_cameras is not None and self._frame_cameras.images:
            return self._frame_cameras.obs.copy()
        return self._measured.astype(np.float32)[:, None]

    def current_info(self, mask: np.ndarray | None = None) -> dict[str, Any]:
        """The info :meth:`step` returned last (of every sub-env, or of those of ``mask``,
        a bool array of N): for a loop of :meth:`step_without_info` at an episode's end.
        """
        if mask is not None:
            self._check_mask("current_info(mask): mask must be None or", mask)
        return self._info(mask)

    @property
    def scored_centroid_px(self) -> np.ndarray:
        """(N,) ``info["centroid_px"]`` now (a copy)."""
        return self._scored()[0].copy()

    @property
    def last_dv(self) -> np.ndarray:
        """(N,) ``info["dv"]`` now (a copy): the dV each robot applied in the last step."""
        return self._dv.copy()

    def _info(self, mask: np.ndarray | None = None, reset=None) -> dict[str, Any]:
        """The scalar env's info of every sub-env (or those of ``mask``), batched; the
        sub-envs of ``reset`` have just been reset (their ``conditions``, if drawn).
        """
        return _vector_info.batched_info(self, mask, reset)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no processes, no renderer); ``step``, ``call``,
        ``get_attr`` and ``set_attr`` then raise ``ClosedEnvironmentError`` until ``reset()``.
        """
        self._phase = "closed"
