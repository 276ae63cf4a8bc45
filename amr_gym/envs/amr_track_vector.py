"""The native vector env of ``AMRTrack-v0``: N robots stepped in one compiled call."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from amr_gym import paper
from amr_gym.envs import _vector_conditions as vc
from amr_gym.envs import _vector_info, _vector_tables
from amr_gym.envs._task_random import task_generator
from amr_gym.envs._vector_random import SubEnvRandom
from amr_gym.envs.amr_track import DV_MAX, EFFORT_WEIGHT, FAILURE_REWARD, AMRTrackEnv
from amr_gym.plants import _batch_kernels as bk
from amr_gym.plants import plant_spec
from amr_gym.plants.conditions import Conditions
from amr_gym.world import geometry

_HALF_WIDTH = paper.IMAGE_WIDTH_PX / 2
_WIDTH = float(paper.IMAGE_WIDTH_PX)
#: The reward terms, in the order of the batch kernel's columns.
TERMS = _vector_info.TERMS
_SYNC = 'gym.make_vec("AMRTrack-v0", num_envs, vectorization_mode="sync", ...)'


#: The plants the batch kernels step (:mod:`amr_gym.plants._batch_kernels`).
BATCHED_PLANTS: tuple[str, ...] = ("kinematic", "identified")


class AMRTrackVectorEnv(VectorEnv):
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

    Batched: ``plant="identified"`` and ``plant="kinematic"`` with ``obs_mode="centroid"``
    and ``centroid_method="fast"``. The image observation, the raster and threshold
    centroids, explicit ``disturbances=`` and rendering draw images one robot at a time:
    they raise here; use ``vectorization_mode="sync"`` for them.

    ## Conditions
    ``conditions`` (:mod:`amr_gym.plants.conditions`): a preset, a ``Conditions`` or a
    ``World`` for every sub-env, or a list of them cycled over the sub-envs like
    ``track``. Each sub-env draws its world at each of its resets as the scalar env does
    (a child generator spawned from its ``np_random``; the scalar plant's own ``reset``
    places the robot), and the kernels apply the world's robot, camera, motor asymmetry,
    battery sag, latency, latency jitter, dropped frames and noise with the scalar
    plant's arithmetic: sub-env i stays the scalar env bit for bit, reset ``info
    ["conditions"]`` included. A condition's image disturbances (``"randomized"``,
    ``"shifted"``) change nothing the fast centroid sees, so they are exact too; the
    vector env does not draw their floor (0.1 s a reset), so its reset info has no
    ``"disturbances"`` (the world's ``disturbance_seed`` recreates it). A ``World`` or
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
    of N values with its ``_key`` mask (``reward_terms`` a nested dict of them).

    ## Seeding
    ``reset(seed=s)`` seeds sub-env i with ``s + i`` (a list gives one seed each), exactly
    as the scalar env's ``np_random``; every draw (start offset, measurement noise) comes
    from that sub-env's generator, in the scalar env's order (the noise is drawn in
    blocks and rewound at an episode's end: :mod:`amr_gym.envs._vector_random`).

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
            or not 1 <= num_threads <= numba.config.NUMBA_NUM_THREADS
        ):
            raise ValueError(
                f"num_threads must be None or an integer in [1, "
                f"{numba.config.NUMBA_NUM_THREADS}], got {num_threads!r}"
            )
        self.num_threads = None if num_threads is None else int(num_threads)
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r} is not batched: the vector env renders "
                f"nothing; use {_SYNC} to render sub-envs"
            )
        if obs_mode != "centroid":
            raise ValueError(
                f"obs_mode={obs_mode!r} is not batched (images are drawn one robot at a "
                f"time): use {_SYNC}"
            )
        plant_spec(plant)  # an unknown plant: the registry's error
        if plant not in BATCHED_PLANTS:
            raise ValueError(
                f"plant={plant!r} is not batched (only {', '.join(BATCHED_PLANTS)} have "
                f"compiled batch kernels): use {_SYNC}"
            )
        if disturbances is not None:
            raise ValueError(
                f"disturbances={disturbances!r} is not batched (a floor is seen only by the "
                f"raster and threshold centroids and images): use {_SYNC}"
            )
        if plant == "kinematic" and centroid_method not in (None, "fast"):
            raise ValueError(
                f"centroid_method={centroid_method!r} is not batched (it draws an image per "
                f"robot): use centroid_method='fast' or {_SYNC}"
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
        self._packed = _vector_tables.pack_tracks(
            self.tracks, lambda t: AMRTrackEnv(track=t, **kwargs)
        )
        first = self._packed.envs[0]
        for value in vc.distinct(self.conditions):  # the scalar env's checks of each
            if value is not None:
                AMRTrackEnv(track=first.track, conditions=value, **kwargs)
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
        self._kinematic = self._packed.camera is not None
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
        if self._kinematic:
            self._motor = (paper.V_NOMINAL, paper.V_MAX)
            self._dt, self._substeps = sim.drive.dt, sim.drive.substeps
        else:
            p = sim.plant
            self._model = (p._a11, p._a12, p._a21, p._a22, p._b1, p._b2)

    def _allocate(self) -> None:
        n = self.num_envs
        self._track_id = self._packed.track_id.copy()
        if self._kinematic:
            self._state = np.zeros((n, 8))
            self._robots = np.zeros((n, 14))
            self._frame_state = np.zeros((n, 5), dtype=np.int64)
            depth = self.robot.latency_frames + 1
            self._frames = np.zeros((n, depth, bk.FRAME_COLUMNS))
            self._visible_frames = np.zeros((n, depth), dtype=np.bool_)
            self._footprints = np.zeros((n, 4, 2))
            self._planes = np.zeros((n, 4, 3))
            self._homographies = np.zeros((n, 3, 3))
            width = vc.UNIFORM_BLOCK if self._drawn.any() else 1
            self._uniforms = np.zeros((n, width))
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
        self._lap = np.zeros((n, 4))
        self._n_laps = np.zeros(n, dtype=np.int64)
        self._lap_times = np.full((n, self.laps), np.nan)
        self._lap_tuples = np.empty(n, dtype=object)
        self._lap_tuples[:] = [()] * n
        self._laps_seen = np.zeros(n, dtype=np.int64)  # laps in _lap_tuples
        self._advance = np.zeros(n)
        self._centroid = np.zeros(n)
        self._visible = np.ones(n, dtype=np.bool_)
        # The ground truth of the pose now (kinematic; v1 scores and ends on it).
        self._true_centroid = np.zeros(n)
        self._true_visible = np.ones(n, dtype=np.bool_)
        self._measured = np.zeros(n)
        self._dv = np.zeros(n)
        self._terms = np.zeros((n, 4))
        self._reward = np.zeros(n)
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._needs_reset = np.zeros(n, dtype=np.bool_)
        self._random = SubEnvRandom(n, self.measurement_noise_px)
        self._two = 2.0

    def _frame_depth(self, depth: int) -> None:
        """Room for ``depth`` frames per robot (a world with more latency grows it)."""
        have = self._frames.shape[1]
        if depth > have:
            pad = ((0, 0), (0, depth - have))
            self._frames = np.pad(self._frames, (*pad, (0, 0)))
            self._visible_frames = np.pad(self._visible_frames, pad)

    # ------------------------------------------------------------------ properties
    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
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

    def track_of(self, i: int):
        """Sub-env ``i``'s current track."""
        return self._packed.envs[self._track_id[i]].track

    # ------------------------------------------------------------------ reset
    def _reset_one(self, i: int, seed: int | None) -> None:
        rng = self._random.start_episode(i, seed)
        if self.track_sampling == "random":
            self._track_id[i] = int(rng.integers(len(self._packed.envs)))
        env = self._packed.envs[self._track_id[i]]
        offset = 0.0
        if self.start_offset_px > 0.0:
            offset = float(rng.uniform(-self.start_offset_px, self.start_offset_px))
        world = self._draw_world(i, rng)
        sim = env.sim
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
            truth = sim.true_measurement
            self._true_centroid[i], self._true_visible[i] = truth.centroid_px, truth.visible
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
        row, frame_state = vc.kinematic_row(sim, world)
        self._robots[i], self._frame_state[i] = row, frame_state
        latency, ideal = frame_state[bk.FS_LATENCY], frame_state[bk.FS_IDEAL]
        self._frame_depth(latency + 1 if ideal else latency + 3)
        m = sim.measurement
        self._frames[i, : latency + 1 if ideal else 1] = (
            pose.x, pose.y, pose.theta, local.s, m.centroid_px, -1.0,
        )  # fmt: skip
        self._visible_frames[i] = m.visible
        camera = sim.camera
        args = camera._kernel_args
        self._footprints[i], self._planes[i], self._homographies[i] = args[5], args[6], args[7]
        self._cameras[i] = camera
        if not ideal:
            self._frame_rngs[i] = np.random.default_rng(world.seed)
            self._uniforms[i] = self._frame_rngs[i].random(vc.UNIFORM_BLOCK)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every sub-env (or those of ``options["reset_mask"]``); see Seeding."""
        if seed is None:
            seeds: list = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"a list of seeds needs one per sub-env ({self.num_envs}), got {len(seeds)}"
                )
        mask = np.ones(self.num_envs, dtype=np.bool_)
        options = dict(options or {})
        if "reset_mask" in options:
            mask = options.pop("reset_mask")
            if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_):
                raise TypeError("options['reset_mask'] must be a numpy bool array")
            if mask.shape != (self.num_envs,) or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must have shape ({self.num_envs},) and a True value"
                )
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}: only 'reset_mask'")
        for i in np.flatnonzero(mask):
            self._reset_one(int(i), seeds[i])
        self._needs_reset[mask] = False
        return self._obs(), self._info(mask, reset=mask)

    # ------------------------------------------------------------------ step
    def _actions(self, actions) -> np.ndarray:
        arr = np.asarray(actions, dtype=np.float64)
        if arr.shape == (self.num_envs,):
            arr = arr[:, None]
        if arr.shape != (self.num_envs, 1):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 1) (dV in volts), got {arr.shape}"
            )
        dv = arr[:, 0]
        bad = ~np.isfinite(dv)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"actions must be finite, got {float(dv[i])!r} for sub-env {i}")
        dv = np.where(-DV_MAX > dv, -DV_MAX, dv)  # min(max(dv, -DV_MAX), DV_MAX)
        return np.where(DV_MAX < dv, DV_MAX, dv)

    def _simulate(self, active: np.ndarray, dv: np.ndarray) -> None:
        if self.num_threads == 1:  # the serial twins: no thread pool to launch
            self._kernels(active, dv, bk.kinematic_step_serial, bk.identified_step_serial)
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

    def _kernels(
        self,
        active: np.ndarray,
        dv: np.ndarray,
        kinematic_step=bk.kinematic_step,
        identified_step=bk.identified_step,
    ) -> None:
        pk = self._packed
        tables = (pk.vertices, pk.segments, pk.vertex_off, pk.segment_off, pk.closed, pk.length)
        tables += (pk.lap_length,)
        if self._kinematic:
            if self._drawn.any():
                spent = np.flatnonzero(self._frame_state[:, bk.FS_UPOS] >= vc.UNIFORM_BLOCK)
                for i in spent:  # the scalar plant's next block of 256
                    self._uniforms[i] = self._frame_rngs[i].random(vc.UNIFORM_BLOCK)
                self._frame_state[spent, bk.FS_UPOS] = 0
            kinematic_step(
                active, dv, self._track_id, *tables, *pk.camera[:7], self._footprints,
                self._planes, self._homographies, self._robots, self._frame_state,
                self._uniforms, self._motor, self._dt, self._substeps, self._search,
                paper.TS, self.laps, self._state, self._frames, self._visible_frames,
                self._lap, self._n_laps, self._lap_times, self._advance,
                self._true_centroid, self._true_visible,
            )  # fmt: skip
            if self._v1:
                truth = self._true_centroid
                for i in np.flatnonzero(active & np.isnan(truth)):  # lost: the episode ends
                    x, y, theta = self._state[i, :3]
                    pose = geometry.Pose(x, y, theta)
                    truth[i] = self._cameras[i].measure(pose, self._state[i, bk.KS]).centroid_px
            centroid = self._frames[:, 0, 4]
            visible = self._visible_frames[:, 0]
            for i in np.flatnonzero(active & np.isnan(centroid)):
                centroid[i] = self._lost_centroid(int(i))
            self._centroid[active] = centroid[active]
            self._visible[active] = visible[active]
        else:
            identified_step(
                active, dv, self._track_id, *tables, self._model, self._robots,
                self._search, paper.TS, self.laps, self._state, self._lap, self._n_laps,
                self._lap_times, self._advance,
            )  # fmt: skip
            c = paper.REFERENCE_PX + self._state[:, bk.IY]
            self._centroid[active] = c[active]
            self._visible[active] = ((c >= 0.0) & (c <= paper.IMAGE_WIDTH_PX))[active]

    def _lost_centroid(self, i: int) -> float:
        """The scalar camera's centroid of a frame without the line (rare: the episode
        ends with it).
        """
        x, y, theta, s = self._frames[i, 0, :4]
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
            active, self._advance, self._step_length, centroid, dv, visible,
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
            return self._true_centroid, self._true_visible
        return self._centroid, self._visible

    def step(self, actions):
        """Apply ``dV = actions[i, 0]`` to every robot for 0.05 s (see Autoreset)."""
        dv = self._actions(actions)
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._needs_reset.any():
            raise RuntimeError(
                "autoreset_mode=DISABLED: reset the finished sub-envs with "
                "reset(options={'reset_mask': mask}) before stepping them again"
            )
        restart = self._needs_reset.copy() if mode == AutoresetMode.NEXT_STEP else None
        active = ~restart if restart is not None else np.ones(self.num_envs, dtype=np.bool_)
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
            return self._obs(), reward, terminated, truncated, self._info(reset=restart)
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
        return self._obs(), reward, terminated, truncated, self._info()

    # ------------------------------------------------------------------ obs and info
    def _obs(self) -> np.ndarray:
        return self._measured.astype(np.float32)[:, None]

    def _info(self, mask: np.ndarray | None = None, reset=None) -> dict[str, Any]:
        """The scalar env's info of every sub-env (or those of ``mask``), batched; the
        sub-envs of ``reset`` have just been reset (their ``conditions``, if drawn).
        """
        return _vector_info.batched_info(self, mask, reset)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no processes, no renderer)."""
