"""The vector env's cameras of the image paths: the raster and threshold centroids, the
floor's disturbances and the image observation, one sub-env at a time.

The compiled batch step (:func:`amr_gym.plants._batch_kernels.kinematic_step`) moves the
robots, projects them on their tracks, queues each step's frame with its fast centroid
(v1's ground truth) and delivers the frames that arrive. With ``centroid_method="raster"``
or ``"threshold"``, or ``obs_mode="image"``, :class:`FrameCameras` then measures the frame
each robot took this step with its episode's own :class:`~amr_gym.world.camera.TrackCamera`
(the scalar plant's, floor included) at the pose then, with its frame index, and writes the
result into that frame's queue slot, before the frame the controller gets is read; and
draws the image of the frame the controller gets (its pose, its frame index): what
:class:`~amr_gym.plants.kinematic.KinematicRobot` does in ``_frame`` and ``image``, so
sub-env ``i`` stays the scalar env bit for bit (``tests/test_vector_env_raster.py``).

:class:`RasterCameras` is the raster centroid of N cameras in one call, as a loop over
:meth:`TrackCamera.measure` (the reference, bit-identical by construction). The vector env
measures with its compiled twin of the same interface,
:class:`~amr_gym.world.raster_batch.CompiledRasterCameras` (one compiled call for every
robot; a camera it does not cover is measured per robot inside it), bit for bit the same
(``tests/test_raster_batch.py``, ``tests/test_vector_env_raster.py``).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from amr_gym.envs.amr_track import IMAGE_OBS_SIZE
from amr_gym.plants import _batch_kernels as bk
from amr_gym.world.camera import TrackCamera
from amr_gym.world.geometry import Pose
from amr_gym.world.raster_batch import CompiledRasterCameras

#: The frame table's extra column: the frame's index in its episode (after the kernel's
#: :data:`~amr_gym.plants._batch_kernels.FRAME_COLUMNS`; the kernel copies it along).
FRAME_INDEX = bk.FRAME_COLUMNS


class RasterCameras:
    """The raster centroid of N sub-envs' cameras, one call per step.

    The per-robot reference: :meth:`measure` loops over :meth:`TrackCamera.measure`
    (bit-identical to the scalar plant by construction; about 0.1-0.3 ms a robot, the
    scalar plant's own cost).

    Args:
        num_envs: the number of sub-envs N.
    """

    def __init__(self, num_envs: int) -> None:
        self.num_envs = int(num_envs)
        self._cameras: list[TrackCamera | None] = [None] * self.num_envs
        self._centroid = np.zeros(self.num_envs)
        self._area = np.zeros(self.num_envs)
        self._visible = np.zeros(self.num_envs, dtype=np.bool_)

    def set(self, i: int, camera: TrackCamera) -> None:
        """Sub-env i's camera from now on (called at each reset of sub-env i, after
        ``camera.set_floor(...)`` for the episode's floor, and whenever its camera changes).
        """
        self._cameras[i] = camera

    def measure(
        self,
        x: np.ndarray,
        y: np.ndarray,
        theta: np.ndarray,
        s: np.ndarray,
        lateral: np.ndarray,
        frame: np.ndarray,
        active: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every ``i`` with ``active[i]``: ``camera_i.measure(Pose(x[i], y[i],
        theta[i]), s[i], lateral[i], method="raster", frame=int(frame[i]))``, as three
        arrays (centroid_px float64, area float64, visible bool) of length N; entries
        where ``active[i]`` is False are left unchanged from the previous call (or 0/False).
        """
        for i in np.flatnonzero(active):
            camera = self._cameras[i]
            assert camera is not None  # set at the sub-env's reset
            m = camera.measure(
                Pose(float(x[i]), float(y[i]), float(theta[i])),
                float(s[i]),
                float(lateral[i]),
                "raster",
                int(frame[i]),
            )
            self._centroid[i], self._area[i], self._visible[i] = m.centroid_px, m.area_px, m.visible
        return self._centroid, self._area, self._visible


class FrameCameras:
    """Each sub-env's camera of its episode, its floor and frame count, for the centroid
    ``method`` (``"fast"``, ``"raster"``, ``"threshold"``) and, if ``images``, the image
    observation (:data:`~amr_gym.envs.amr_track.IMAGE_OBS_SIZE`, ``(N, H, W, 1)`` uint8).

    Args:
        num_envs: N.
        method: the centroid method of the scalar plant.
        images: whether the observation is the camera image.
    """

    def __init__(self, num_envs: int, method: str, images: bool) -> None:
        n = int(num_envs)
        self.method, self.images = method, images
        self.cameras: list[Any] = [None] * n
        #: The index the next frame of sub-env i gets (the scalar plant's ``_frame_index``).
        self.next_frame = np.zeros(n, dtype=np.int64)
        self.raster = CompiledRasterCameras(n) if method == "raster" else None
        width, height = IMAGE_OBS_SIZE
        self.obs = np.zeros((n if images else 0, height, width, 1), dtype=np.uint8)

    def reset(self, i: int, sim) -> TrackCamera:
        """Sub-env ``i``'s camera after its plant's reset (a copy of the plant's episode
        camera, sharing its tables and the floor set on it: the plant serves other
        sub-envs after this one); returns it.
        """
        camera = copy.copy(sim.camera)
        self.cameras[i] = camera
        self.next_frame[i] = 1  # the reset took frame 0
        if self.raster is not None:
            self.raster.set(i, camera)
        return camera

    def taken(self, active: np.ndarray, robots: bk.KinematicRobots) -> np.ndarray:
        """Which active robots take a frame in the coming step (before the kernel: an
        ideal robot always, any other when its next uniform draw is not a drop).
        """
        fs = robots.frame_state
        u = robots.uniforms[np.arange(fs.shape[0]), fs[:, bk.FS_UPOS]]
        ideal = fs[:, bk.FS_IDEAL] != 0
        return active & (ideal | (u >= robots.params[:, bk.RP_DROP]))

    def measure(self, taken: np.ndarray, robots: bk.KinematicRobots, ks: bk.KinematicState):
        """After the kernel: the frames taken this step measured with ``method`` at the
        pose then, with their frame index, written into their queue slots (an ideal robot's
        newest frame is in slot ``latency``; any other's in slot ``pending``, which is 0 if
        it arrived at once).
        """
        fs = robots.frame_state
        slot = np.where(fs[:, bk.FS_IDEAL] != 0, fs[:, bk.FS_LATENCY], fs[:, bk.FS_PENDING])
        rows = np.flatnonzero(taken)
        st = ks.state
        frames = ks.frames
        frames[rows, slot[rows], FRAME_INDEX] = self.next_frame[rows]
        if self.method == "raster":
            assert self.raster is not None
            c, _, seen = self.raster.measure(
                st[:, bk.KX], st[:, bk.KY], st[:, bk.KTHETA], st[:, bk.KS], st[:, bk.KLAT],
                self.next_frame, taken,
            )  # fmt: skip
            frames[rows, slot[rows], 4] = c[rows]
            ks.visible[rows, slot[rows]] = seen[rows]
        elif self.method == "threshold":
            for i in rows:
                m = self.cameras[i].measure(
                    Pose(float(st[i, bk.KX]), float(st[i, bk.KY]), float(st[i, bk.KTHETA])),
                    float(st[i, bk.KS]),
                    float(st[i, bk.KLAT]),
                    "threshold",
                    int(self.next_frame[i]),
                )
                frames[i, slot[i], 4], ks.visible[i, slot[i]] = m.centroid_px, m.visible
        self.next_frame[rows] += 1

    def draw(self, rows, frames: np.ndarray) -> None:
        """The image observation of sub-envs ``rows``: the camera image of the frame the
        controller gets (slot 0: its pose and frame index), one
        :meth:`TrackCamera.image` per robot (the documented fallback of the batched image).
        """
        for i in rows:
            f = frames[i, 0]
            pose = Pose(float(f[0]), float(f[1]), float(f[2]))
            self.obs[i, :, :, 0] = self.cameras[i].image(pose, IMAGE_OBS_SIZE, int(f[FRAME_INDEX]))
