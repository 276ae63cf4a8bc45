"""The plain modules (STYLE: dynamics, geometry, camera, scoring) import no gymnasium."""

import subprocess
import sys

import pytest

PLAIN = [
    "_kernels",
    "geometry",
    "track",
    "tracks",
    "plant",
    "robot",
    "camera",
    "render",
    "scoring",
    "calibration",
    "identification",
    "design",
    "paper",
]

# ``amr_gym/__init__`` registers the env and so imports gymnasium: load the package as a
# bare namespace, then the module, and look at what came with it.
_PROBE = """
import importlib, importlib.util, pathlib, sys, types
root = pathlib.Path(importlib.util.find_spec("amr_gym").origin).parent
package = types.ModuleType("amr_gym")
package.__path__ = [str(root)]
sys.modules["amr_gym"] = package
importlib.import_module("amr_gym." + sys.argv[1])
print("gymnasium" in sys.modules)
"""


@pytest.mark.parametrize("module", PLAIN)
def test_plain_module_imports_no_gymnasium(module):
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, module], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False", f"amr_gym.{module} imports gymnasium"


def test_the_env_module_does_import_gymnasium():
    """The probe can fail: the env module is not plain."""
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, "env"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "True"
