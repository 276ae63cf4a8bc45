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

import numpy as np
from numba import typed

from amr_gym.world import _raster_camera as rc
from amr_gym.world._kernels import njit
from amr_gym.world.geometry import Pose
from amr_gym.world.painted import FLOOR_GRAY

#: How a robot is measured.
MODE_UNSET, MODE_NOMINAL, MODE_FLOOR, MODE_PYTHON = 0, 1, 2, 3
#: Line tables kept (by the SampledLine they come from), oldest dropped first.
_TABLE_CACHE = 64


@njit
def _measure_all(params, tables, mode, x, y, theta, s, active, area, cu, cv, scratch, rmin, rmax):
    """The compiled robots' ``(area, u, v)`` into ``area``, ``cu``, ``cv``."""
    for i in range(mode.shape[0]):
        if not active[i] or mode[i] != MODE_NOMINAL:
            continue
        area[i], cu[i], cv[i] = rc.nominal(
            params[i], tables[i], x[i], y[i], theta[i], s[i], scratch, rmin, rmax
        )


class CompiledRasterCameras:
    """The raster centroid of ``num_envs`` sub-envs' cameras, one compiled call per step.

    Args:
        num_envs: the number of sub-envs (robots).
    """

    def __init__(self, num_envs: int) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        n = int(num_envs)
        self.num_envs = n
        self._cameras: list = [None] * n
        self._mode = np.zeros(n, np.int64)
        self._params = np.zeros((n, rc.P_SIZE))
        self._tables = typed.List([np.zeros((0, 8)) for _ in range(n)])
        self._cache: dict[int, tuple[object, np.ndarray]] = {}
        self._area = np.zeros(n)
        self._cu = np.zeros(n)
        self._cv = np.zeros(n)
        self._centroid = np.zeros(n)
        self._visible = np.zeros(n, bool)
        self._scratch = np.zeros((0, 0), np.uint8)
        self._rmin = np.zeros(0, np.int64)
        self._rmax = np.zeros(0, np.int64)

    @property
    def fallback(self) -> np.ndarray:
        """Which robots are measured by ``camera.measure`` in Python (bool, N)."""
        return self._mode == MODE_PYTHON

    @property
    def compiled(self) -> np.ndarray:
        """Which robots are measured by the compiled kernel (bool, N)."""
        return (self._mode == MODE_NOMINAL) | (self._mode == MODE_FLOOR)

    def _table(self, line) -> np.ndarray:
        hit = self._cache.get(id(line))
        if hit is not None and hit[0] is line:
            return hit[1]
        table = rc.line_table(line)
        if len(self._cache) >= _TABLE_CACHE:
            self._cache.pop(next(iter(self._cache)))
        self._cache[id(line)] = (line, table)
        return table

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
        if k != 2:
            self._mode[i] = MODE_PYTHON
        elif camera.floor is None:
            self._mode[i] = MODE_NOMINAL
            self._tables[i] = self._table(camera.line)
        else:
            self._mode[i] = MODE_PYTHON
        self._fit_scratch(camera.params.width_px, camera.params.height_px, pad, k)

    def _fit_scratch(self, w: int, h: int, pad: int, k: int) -> None:
        rows, cols = k * (h + 2 * pad), k * (w + 2 * pad)
        if self._scratch.shape[0] >= rows and self._scratch.shape[1] >= cols:
            return
        rows, cols = max(rows, self._scratch.shape[0]), max(cols, self._scratch.shape[1])
        self._scratch = np.full((rows, cols), FLOOR_GRAY, np.uint8)
        self._rmin = np.full(rows, rc.UNTOUCHED, np.int64)
        self._rmax = np.full(rows, -1, np.int64)

    def measure(self, x, y, theta, s, lateral, frame, active):
        """For every ``i`` with ``active[i]``: ``camera_i.measure(Pose(x[i], y[i],
        theta[i]), s[i], lateral[i], method="raster", frame=int(frame[i]))`` as three
        arrays of length N (centroid_px float64, area float64, visible bool); inactive
        entries keep their previous values (0/False at first).
        """
        n = self.num_envs
        x, y, theta, s = (
            _vector("x", x, n),
            _vector("y", y, n),
            _vector("theta", theta, n),
            _vector("s", s, n),
        )
        lateral = _vector("lateral", lateral, n)
        frame = np.asarray(frame)
        active = np.asarray(active)
        if frame.shape != (n,) or active.shape != (n,):
            raise ValueError(
                f"frame and active must have shape ({n},), got {frame.shape} and {active.shape}"
            )
        active = active.astype(bool)
        unset = active & (self._mode == MODE_UNSET)
        if unset.any():
            raise RuntimeError(
                f"sub-envs {np.flatnonzero(unset).tolist()} have no camera: call "
                "set(i, camera) first"
            )
        _measure_all(
            self._params,
            self._tables,
            self._mode,
            x,
            y,
            theta,
            s,
            active,
            self._area,
            self._cu,
            self._cv,
            self._scratch,
            self._rmin,
            self._rmax,
        )
        for i in np.flatnonzero(active).tolist():
            camera = self._cameras[i]
            if self._mode[i] == MODE_PYTHON:
                m = camera.measure(
                    Pose(float(x[i]), float(y[i]), float(theta[i])),
                    float(s[i]),
                    float(lateral[i]),
                    method="raster",
                    frame=int(frame[i]),
                )
                self._centroid[i], self._area[i], self._visible[i] = (
                    m.centroid_px,
                    m.area_px,
                    m.visible,
                )
                continue
            area = self._area[i]
            if area >= self._params[i, rc.P_MIN_PIXELS]:
                self._centroid[i], self._visible[i] = self._cu[i], True
            else:
                pose = Pose(float(x[i]), float(y[i]), float(theta[i]))
                self._centroid[i] = camera._lost_centroid(pose, float(s[i]))
                self._visible[i] = False
        return self._centroid.copy(), self._area.copy(), self._visible.copy()


def _vector(name: str, value, n: int) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {array.shape}")
    return np.ascontiguousarray(array)
