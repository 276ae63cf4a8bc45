"""The plants: the robot on a track, behind one interface (:class:`~amr_gym.plants.base.Plant`).

- :mod:`~amr_gym.plants.base`: :class:`RobotParameters`, shared by every plant, and the
  :class:`Plant` / :class:`CameraPlant` protocols;
- :mod:`~amr_gym.plants.identified`: the paper's ``G_ol(s)`` under zero-order hold;
- :mod:`~amr_gym.plants.kinematic`: the differential drive with motors and the camera;
- :mod:`~amr_gym.plants.dynamic`: the rigid-body robot in pymunk (parameters and closed
  forms in :mod:`~amr_gym.plants.drivetrain`);
- :mod:`~amr_gym.plants._kernels`: the compiled physics sub-steps.

:data:`PLANTS` is the registry the env looks plants up in: a new plant is one module and
one line there. Entry points are strings, so importing this package imports no plant.

May import: :mod:`amr_gym.paper`, :mod:`amr_gym.world` and this package. Imports no
gymnasium, no env.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from amr_gym.plants.base import CameraPlant, Plant, RobotParameters


@dataclass(frozen=True)
class PlantSpec:
    """One registered plant.

    Args:
        name: the env's ``plant=`` value.
        entry_point: ``"module:Class"`` of a :class:`Plant`, constructed as
            ``Class(track, robot, ts=ts, **options)``.
        camera: whether it sees through the camera (:class:`CameraPlant`): it then takes
            the options ``camera``, ``substeps`` and ``centroid_method``, and supports
            ``obs_mode="image"``.
        summary: one line for tables and error messages.
        conditions: whether it takes the worlds of ``conditions=``
            (:mod:`amr_gym.plants.conditions`) at reset; a plant that does not raises
            for any conditions but ``"nominal"``.
        effects: the condition effects it applies (names of
            :data:`amr_gym.plants.conditions.EFFECTS`), if it declares them; None: every
            effect but ``friction_patches`` with a camera, the robot and the noise without
            (:func:`amr_gym.plants.conditions.check_plant`).
    """

    name: str
    entry_point: str
    camera: bool
    summary: str
    conditions: bool = True
    effects: tuple[str, ...] | None = None

    def load(self) -> type:
        """The plant class."""
        module, _, attr = self.entry_point.partition(":")
        return getattr(importlib.import_module(module), attr)


#: The registered plants, in the order the docs list them (the first is the default).
PLANTS: dict[str, PlantSpec] = {
    spec.name: spec
    for spec in (
        PlantSpec(
            "kinematic",
            "amr_gym.plants.kinematic:KinematicRobot",
            camera=True,
            summary="differential drive with motor dead-zone, lag and saturation, and a webcam",
        ),
        PlantSpec(
            "identified",
            "amr_gym.plants.identified:IdentifiedRobot",
            camera=False,
            summary="the paper's G_ol(s) under zero-order hold",
        ),
        PlantSpec(
            "dynamic",
            "amr_gym.plants.dynamic:DynamicRobot",
            camera=True,
            summary="rigid body in pymunk: DC motors, Coulomb friction, tyres that slip",
            effects=("measurement_noise_px", "friction_patches"),
        ),
    )
}


def plant_spec(name: str) -> PlantSpec:
    """The registered plant ``name``; a clear error for any other value."""
    if not isinstance(name, str) or name not in PLANTS:
        raise ValueError(f"unknown plant {name!r}: expected one of {', '.join(PLANTS)}")
    return PLANTS[name]


def make_plant(name: str, track, robot: RobotParameters, ts: float, **options) -> Plant:
    """Construct the registered plant ``name`` on ``track``."""
    return plant_spec(name).load()(track, robot, ts=ts, **options)


__all__ = ["PLANTS", "CameraPlant", "Plant", "PlantSpec", "RobotParameters"]
__all__ += ["make_plant", "plant_spec"]
