"""The native vector env of ``AMRTrack-v1``: N robots stepped in one compiled call, with
v1's ground truth, blind frames and world per task.
"""

from __future__ import annotations

from amr_gym.envs.amr_track_vector import AMRTrackVectorEnv


class AMRTrackV1VectorEnv(AMRTrackVectorEnv):
    r"""``num_envs`` copies of :class:`~amr_gym.envs.amr_track_v1.AMRTrackV1Env`, stepped
    together: ``gym.make_vec("AMRTrack-v1", num_envs=N,
    vectorization_mode="vector_entry_point", **kwargs)``.

    ## Description
    :class:`~amr_gym.envs.amr_track_vector.AMRTrackVectorEnv` (its arguments, plants,
    tracks, seeding, autoreset modes, image paths and batching limits) with
    ``AMRTrack-v1``'s semantics, sub-env ``i`` bit for bit the scalar v1 env seeded ``seed + i``
    (``tests/test_vector_env_v1.py``):

    - **ground truth**: the batch kernel computes, for every robot and step, the fast
      centroid of the frame of its pose *now* (the frame the camera takes, or would take
      if the frame is dropped: :func:`amr_gym.plants._batch_kernels.kinematic_step`'s
      ``true_centroid``, ``true_visible``); it scores (``tracking``, ``failure``) and ends
      the episode. Identified plant: its centroid, as in the scalar v1;
    - **blind frames**: a frame the controller gets without the line keeps the last
      detected observation (160 before the first), ``info["line_detected"]`` False
      (:func:`amr_gym.plants._batch_kernels.finish_step`'s ``hold``). With the fast
      centroid the frame the controller gets is the ground truth of an earlier pose of
      the episode, so a blind frame comes only after ground truth has ended the episode;
      with the raster or threshold centroid on a disturbed floor (a shadow, worn paint)
      frames go blind while ground truth still sees the line, as in the scalar v1
      (``tests/test_vector_env_raster.py``);
    - **info**: ``centroid_px``, ``tracking_error_px``, ``line_visible`` the ground truth,
      plus ``sensor_centroid_px`` and ``line_detected``;
    - **a world per task**: a sub-env's drawn world comes from its generator's next child
      mixed with its track's digest (:func:`amr_gym.envs._task_random.task_generator`), as
      in the scalar v1; so is a ``disturbances=`` floor.

    >>> env = AMRTrackV1VectorEnv(num_envs=2)
    >>> env.observation_space
    Box(0.0, 320.0, (2, 1), float32)

    ## Version History
    - v1 (amr-gym 0.2): the scalar v1's changes (ground-truth termination and scores,
      blind frames held, a world per (track, seed)); see
      :class:`~amr_gym.envs.amr_track_v1.AMRTrackV1Env`.
    - v0 (amr-gym 0.1): :class:`~amr_gym.envs.amr_track_vector.AMRTrackVectorEnv`.
    """

    _v1 = True
