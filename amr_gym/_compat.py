"""Old import paths of amr-gym 0.1, kept for one release: importing one warns with a
``DeprecationWarning`` and gives the module that now holds its code (the same object, so
``amr_gym.env.AMRTrackEnv is amr_gym.envs.amr_track.AMRTrackEnv``). Removed in 0.3.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: old module -> the module that holds its code now.
MOVED: dict[str, str] = {
    "amr_gym.env": "amr_gym.envs.amr_track",
    "amr_gym.geometry": "amr_gym.world.geometry",
    "amr_gym.track": "amr_gym.world.track",
    "amr_gym.tracks": "amr_gym.world.tracks",
    "amr_gym.camera": "amr_gym.world.camera",
    "amr_gym.render": "amr_gym.world.render",
    "amr_gym._kernels": "amr_gym.world._kernels",
    "amr_gym.plant": "amr_gym.plants.identified",
    "amr_gym.robot": "amr_gym.plants.kinematic",
    "amr_gym.identification": "amr_gym.workflow.identification",
    "amr_gym.design": "amr_gym.workflow.design",
    "amr_gym.experiments": "amr_gym.workflow.experiments",
    "amr_gym.calibration": "amr_gym.workflow.calibration",
    "amr_gym.calibration_report": "amr_gym.workflow.calibration_report",
    "amr_gym.paper_figures": "amr_gym.workflow.paper_figures",
    "amr_gym.scoring": "amr_gym.bench.scoring",
    "amr_gym.evaluation": "amr_gym.bench.evaluation",
    "amr_gym.protocol": "amr_gym.bench.protocol",
    "amr_gym.leaderboard": "amr_gym.bench.leaderboard",
    "amr_gym.commands": "amr_gym.cli",
    "amr_gym.commands.evaluate": "amr_gym.cli.evaluate",
    "amr_gym.commands.paper_check": "amr_gym.cli.paper_check",
    "amr_gym.commands.leaderboard": "amr_gym.cli.leaderboard",
    "amr_gym.commands.paper_figures": "amr_gym.cli.paper_figures",
    "amr_gym.commands.record_video": "amr_gym.cli.record_video",
    "amr_gym.commands.calibrate": "amr_gym.cli.calibrate",
    # The checkout's top-level folders (not installed by the wheel).
    "baselines.base": "amr_gym.baselines.base",
    "baselines.classical": "amr_gym.baselines.classical",
    "baselines.pid": "amr_gym.baselines.pid",
    "baselines.ppo": "amr_gym.baselines.ppo",
    "baselines.loader": "amr_gym.baselines.loader",
    "train.wrappers": "amr_gym.train.wrappers",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec):
        return None

    def exec_module(self, module) -> None:
        warnings.warn(
            f"{module.__name__} moved to {self.target} in amr-gym 0.2; the old path goes in "
            f"0.3: import {self.target}",
            DeprecationWarning,
            stacklevel=2,
        )
        # The import system returns what sys.modules holds after exec_module.
        sys.modules[module.__name__] = importlib.import_module(self.target)


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds the old paths of :data:`MOVED` (after every other finder has had its turn)."""

    def find_spec(self, fullname, path, target=None):
        if fullname in MOVED:
            return importlib.util.spec_from_loader(fullname, _Alias(MOVED[fullname]))
        return None


def install() -> None:
    """Put the finder at the end of ``sys.meta_path``, once."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedModuleFinder())
