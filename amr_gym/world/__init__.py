"""The simulated world: track geometry, the built-in tracks, the camera and the renderer.

- :mod:`~amr_gym.world.geometry`: poses, polylines, local coordinates;
- :mod:`~amr_gym.world.track`: a road (:class:`~amr_gym.world.track.Track`) and its lap counter;
- :mod:`~amr_gym.world.tracks`: the built-in and generated tracks (``make_track``);
- :mod:`~amr_gym.world.families`: the seeded track families (``"<family>-<seed>"``);
- :mod:`~amr_gym.world.roads`: their building blocks, validity rules and statistics;
- :mod:`~amr_gym.world.camera`: the pinhole webcam and the line's centroid;
- :mod:`~amr_gym.world.friction`: floor patches where the tyres grip less (a condition);
- :mod:`~amr_gym.world.render`: the top-down picture;
- :mod:`~amr_gym.world._kernels`: the compiled hot paths of the camera and the projection.

May import: :mod:`amr_gym.paper` and this package. Imports no gymnasium, no plant, no env.
"""
