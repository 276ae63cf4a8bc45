"""The raster centroid of N cameras in one compiled call: :class:`CompiledRasterCameras`,
bit-identical to N calls of :meth:`TrackCamera.measure(..., method="raster", frame=...)
<amr_gym.world.camera.TrackCamera.measure>`.

The contract (``RasterCameras`` of the vector env): :meth:`CompiledRasterCameras.set` takes
sub-env ``i``'s camera (after its floor is set), :meth:`CompiledRasterCameras.measure` the
poses of all sub-envs and returns ``(centroid_px, area, visible)``.

What runs compiled (:mod:`amr_gym.world._raster_camera`, :mod:`amr_gym.world._raster_floor`,
drawing with :mod:`amr_gym.world._raster_kernels`):

- the nominal floor (no floor set, or an empty one);
- a drawn floor (:class:`~amr_gym.world.disturbances.FloorDisturbances`): paint gaps,
  flaws, shadows, uniform or graded light and pixel noise, as :meth:`FloorView.raster`.

A camera outside that (a supersampling other than 2, a camera with roll under a drawn
floor) is measured by calling ``camera.measure`` in Python, for that robot only
(:attr:`CompiledRasterCameras.fallback` says which). The lost line's centroid
(:meth:`TrackCamera._lost_centroid`, a frame without enough pixels) is also computed in
Python, for the robots that lost it: exact by construction, and rare.

This module imports no gymnasium.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import typed

from amr_gym.world import _raster_camera as rc
from amr_gym.world import _raster_floor as rf
from amr_gym.world._kernels import njit
from amr_gym.world.geometry import Pose
from amr_gym.world.painted import FLOOR_GRAY

#: How a robot is measured.
MODE_UNSET, MODE_NOMINAL, MODE_FLOOR, MODE_PYTHON = 0, 1, 2, 3
#: Line and floor tables kept (by the object they come from), oldest dropped first.
_CACHE = 64
#: The floor arrays of a robot without a drawn floor (the types of rf.floor_arrays).
_NO_FLOOR = (
    np.zeros((0, 8)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(1, np.int64),
    np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 4)),
    np.zeros((2, 1, 1), np.float32), np.zeros((1, 2), np.int64), np.zeros((0, 3)),
    np.zeros((0, 5)),
)  # fmt: skip


@njit
def _measure_one(data, i, t, scratch):
    """Robot ``i``'s ``(area, u, v)`` into column ``i`` of ``out``, on thread ``t``'s
    scratch buffers (each scratch array's first axis is the thread); ``data`` is
    ``(params, tables, floors, fpar, mode, x, y, theta, s, frame, out)``.
    """
    params, tables, floors, fpar, mode, x, y, theta, s, frame, out = data
    paint, prmin, prmax, flaw, frmin, frmax, shade, srmin, srmax = scratch[:9]
    gains, grmin, grmax, mask, mrmin, mrmax = scratch[9:]
    if mode[i] == MODE_NOMINAL:
        out[0, i], out[1, i], out[2, i] = rc.nominal(
            params[i], tables[i], x[i], y[i], theta[i], s[i], paint[t], prmin[t], prmax[t]
        )
    elif mode[i] == MODE_FLOOR:
        window, gaps, pxy, pstart, pkind, pvalue, boxes, noise, offsets, vtab, stab = floors[i]
        out[0, i], out[1, i], out[2, i] = rf.floor_raster(
            params[i], tables[i], fpar[i], window, gaps, pxy, pstart, pkind, pvalue, boxes,
            noise, offsets, vtab, stab, x[i], y[i], theta[i], s[i], frame[i],
            paint[t], prmin[t], prmax[t], flaw[t], frmin[t], frmax[t], shade[t], srmin[t],
            srmax[t], gains[t], grmin[t], grmax[t], mask[t], mrmin[t], mrmax[t],
        )  # fmt: skip


# The entry points take every array as its own argument: numba types a tuple argument in
# Python, at about a millisecond a call (arrays and typed lists it types in C).
@njit
def _measure_serial(
    params, tables, floors, fpar, mode, x, y, theta, s, frame, out, active,
    paint, prmin, prmax, flaw, frmin, frmax, shade, srmin, srmax,
    gains, grmin, grmax, mask, mrmin, mrmax,
):  # fmt: skip
    """The compiled robots' ``(area, u, v)`` into the columns of ``out``, one at a time."""
    data = (params, tables, floors, fpar, mode, x, y, theta, s, frame, out)
    scratch = (
        paint, prmin, prmax, flaw, frmin, frmax, shade, srmin, srmax,
        gains, grmin, grmax, mask, mrmin, mrmax,
    )  # fmt: skip
    for i in range(active.shape[0]):
        if active[i]:
            _measure_one(data, i, 0, scratch)


@njit(parallel=True)
def _measure_parallel(
    params, tables, floors, fpar, mode, x, y, theta, s, frame, out, active,
    paint, prmin, prmax, flaw, frmin, frmax, shade, srmin, srmax,
    gains, grmin, grmax, mask, mrmin, mrmax,
):  # fmt: skip
    """:func:`_measure_serial` with the robots spread over numba's threads (each robot's
    result is the same whichever thread computes it).
    """
    data = (params, tables, floors, fpar, mode, x, y, theta, s, frame, out)
    scratch = (
        paint, prmin, prmax, flaw, frmin, frmax, shade, srmin, srmax,
        gains, grmin, grmax, mask, mrmin, mrmax,
    )  # fmt: skip
    for i in numba.prange(active.shape[0]):
        if active[i]:
            _measure_one(data, i, np.int64(numba.get_thread_id()), scratch)


class CompiledRasterCameras:
    """The raster centroid of ``num_envs`` sub-envs' cameras, one compiled call per step.

    Args:
        num_envs: the number of sub-envs (robots).
        parallel: spread the robots over numba's threads (``numba.prange``, each thread
            with its own scratch canvases); else one thread. The results are the same
            either way. Off by default: on the shared 2-core machine it was slower
            (``benchmarks/bench_raster.py`` measures both).
    """

    def __init__(self, num_envs: int, parallel: bool = False) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        n = int(num_envs)
        self.num_envs = n
        self.parallel = bool(parallel)
        self._threads = numba.config.NUMBA_NUM_THREADS if self.parallel else 1  # type: ignore[attr-defined]
        self._cameras: list = [None] * n
        self._mode = np.zeros(n, np.int64)
        self._params = np.zeros((n, rc.P_SIZE))
        self._fpar = np.zeros((n, rf.F_SIZE))
        self._tables = typed.List([np.zeros((0, 8)) for _ in range(n)])
        self._floors = typed.List([_NO_FLOOR for _ in range(n)])
        self._cache: dict[int, tuple[object, object]] = {}
        self._out = np.zeros((3, n))
        self._centroid = np.zeros(n)
        self._area = np.zeros(n)
        self._visible = np.zeros(n, bool)
        self._scratch: tuple = ()
        self._scratch_size = (0, 0)

    @property
    def fallback(self) -> np.ndarray:
        """Which robots are measured by ``camera.measure`` in Python (bool, N)."""
        return self._mode == MODE_PYTHON

    @property
    def compiled(self) -> np.ndarray:
        """Which robots are measured by the compiled kernel (bool, N)."""
        return (self._mode == MODE_NOMINAL) | (self._mode == MODE_FLOOR)

    def _cached(self, key, make):
        """``make(key)``, kept per object (by identity) for the next set()."""
        hit = self._cache.get(id(key))
        if hit is not None and hit[0] is key:
            return hit[1]
        value = make(key)
        if len(self._cache) >= _CACHE:
            self._cache.pop(next(iter(self._cache)))
        self._cache[id(key)] = (key, value)
        return value

    def set(self, i: int, camera) -> None:
        """Sub-env ``i``'s camera from now on (after ``camera.set_floor(...)``)."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"i must be an int, got {type(i).__name__}")
        if not 0 <= i < self.num_envs:
            raise IndexError(f"sub-env {i} out of range: there are {self.num_envs}")
        from amr_gym.world import camera as camera_module

        if not isinstance(camera, camera_module.TrackCamera):
            raise TypeError(f"camera must be a TrackCamera, got {type(camera).__name__}")
        self._cameras[i] = camera
        k, pad = camera_module.RASTER_SUPERSAMPLE, camera_module._RASTER_PAD
        self._params[i] = rc.camera_vector(camera, pad, k, camera_module._BOTTOM_EDGE)
        self._mode[i] = MODE_PYTHON
        if k != 2:
            return  # the kernels average 2x2 blocks
        self._tables[i] = self._cached(camera.line, rc.line_table)
        if camera.floor is None:
            self._mode[i] = MODE_NOMINAL
        else:
            try:
                view = camera._floor_view()
            except NotImplementedError:  # (a camera with roll: the scalar path says so)
                return
            arrays = self._cached(view, rf.floor_arrays)
            self._fpar[i] = arrays[0]
            self._floors[i] = arrays[1:]
            self._mode[i] = MODE_FLOOR
        self._fit_scratch(camera.params.width_px, camera.params.height_px, pad, k)

    def _fit_scratch(self, w: int, h: int, pad: int, k: int) -> None:
        """Scratch canvases for images up to ``w`` by ``h`` (they only grow)."""
        w, h = max(w, self._scratch_size[0]), max(h, self._scratch_size[1])
        if (w, h) == self._scratch_size:
            return
        self._scratch_size = (w, h)
        rows, cols = k * (h + 2 * pad), k * (w + 2 * pad)

        t = self._threads

        def canvas(r, c, value, dtype):  # one per thread
            return (
                np.full((t, r, c), value, dtype),
                np.full((t, r), rc.UNTOUCHED, np.int64),
                np.full((t, r), -1, np.int64),
            )

        self._scratch = (
            canvas(rows, cols, FLOOR_GRAY, np.uint8)
            + canvas(k * h, k * w, 0, np.uint8)
            + canvas(k * h, k * w, 255, np.uint8)
            + canvas(h, w, 1.0, np.float64)
            + canvas(h, w, 0, np.uint8)
        )

    def measure(self, x, y, theta, s, lateral, frame, active):
        """For every ``i`` with ``active[i]``: ``camera_i.measure(Pose(x[i], y[i],
        theta[i]), s[i], lateral[i], method="raster", frame=int(frame[i]))`` as three
        arrays of length N (centroid_px float64, area float64, visible bool); inactive
        entries keep their previous values (0/False at first).
        """
        n = self.num_envs
        x, y, theta = _vector("x", x, n), _vector("y", y, n), _vector("theta", theta, n)
        s, lateral = _vector("s", s, n), _vector("lateral", lateral, n)
        frame, active = np.asarray(frame), np.asarray(active)
        if frame.shape != (n,) or active.shape != (n,):
            raise ValueError(
                f"frame and active must have shape ({n},), got {frame.shape} and {active.shape}"
            )
        if not np.issubdtype(frame.dtype, np.integer):
            raise TypeError(f"frame must hold integers, got dtype {frame.dtype}")
        frame = np.ascontiguousarray(frame, dtype=np.int64)
        active = np.ascontiguousarray(active, dtype=bool)
        unset = active & (self._mode == MODE_UNSET)
        if unset.any():
            raise RuntimeError(
                f"sub-envs {np.flatnonzero(unset).tolist()} have no camera: call "
                "set(i, camera) first"
            )
        out = self._out
        if self._scratch:
            kernel = _measure_parallel if self.parallel else _measure_serial
            data = (self._params, self._tables, self._floors, self._fpar, self._mode)
            kernel(*data, x, y, theta, s, frame, out, active, *self._scratch)
        compiled = active & ((self._mode == MODE_NOMINAL) | (self._mode == MODE_FLOOR))
        seen = out[0] >= self._params[:, rc.P_MIN_PIXELS]
        self._area[compiled] = out[0, compiled]
        self._visible[compiled] = seen[compiled]
        self._centroid[compiled & seen] = out[1, compiled & seen]
        for i in np.flatnonzero(compiled & ~seen).tolist():  # lost: where it went
            pose = Pose(float(x[i]), float(y[i]), float(theta[i]))
            self._centroid[i] = self._cameras[i]._lost_centroid(pose, float(s[i]))
        for i in np.flatnonzero(active & (self._mode == MODE_PYTHON)).tolist():
            pose = Pose(float(x[i]), float(y[i]), float(theta[i]))
            m = self._cameras[i].measure(
                pose, float(s[i]), float(lateral[i]), method="raster", frame=int(frame[i])
            )
            self._centroid[i], self._area[i], self._visible[i] = m.centroid_px, m.area_px, m.visible
        return self._centroid.copy(), self._area.copy(), self._visible.copy()


def _vector(name: str, value, n: int) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {array.shape}")
    return np.ascontiguousarray(array)
