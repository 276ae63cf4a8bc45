"""The Gymnasium environments: one module per env, thin, built from :mod:`amr_gym.world`
and :mod:`amr_gym.plants`.

- :mod:`~amr_gym.envs.amr_track`: ``AMRTrack-v0`` (:class:`AMRTrackEnv`).

May import: :mod:`amr_gym.paper`, :mod:`amr_gym.world`, :mod:`amr_gym.plants`,
gymnasium. Registration lives in :mod:`amr_gym` itself.
"""
