"""The layout's rules: the path tells the layer, a layer imports only the layers its
package docstring allows, nothing imports in a circle, the plain layers import no
gymnasium, and the old paths of 0.1 still work (with a DeprecationWarning)."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "amr_gym"

#: What each layer may import of the package, besides itself (the docstrings say the same).
ALLOWED: dict[str, set[str]] = {
    "paper": set(),
    "_compat": set(),
    "utils": set(),
    "world": {"paper", "utils"},
    "plants": {"paper", "world", "utils"},
    "envs": {"paper", "world", "plants", "utils"},
    "baselines": {"paper", "world", "plants", "utils"},
    "bench": {"paper", "world", "plants", "envs", "baselines", "utils"},
    "workflow": {"paper", "world", "plants", "envs", "baselines", "bench", "utils"},
    "train": {"paper", "world", "plants", "envs", "baselines", "bench", "utils"},
    "classroom": {"paper", "world", "plants", "envs", "baselines", "bench", "workflow"} | {"utils"},
    "cli": {"paper", "world", "plants", "envs", "baselines", "bench", "workflow", "train"}
    | {"classroom", "utils"},
}
#: Layers that import no gymnasium (STYLE: the parts without Gymnasium).
PLAIN = ("paper", "world", "plants", "workflow.identification", "workflow.design")
PLAIN += ("workflow.calibration", "bench.scoring", "utils")
PLAIN += ("bench.stats", "bench.report")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every amr_gym module a file imports, at module level or inside a function."""
    tree = ast.parse(path.read_text())
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return {m for m in found if m == "amr_gym" or m.startswith("amr_gym.")}


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _existing(module: str) -> str | None:
    """The module a dotted import name refers to (``a.b.name`` -> ``a.b``)."""
    while module and module not in MODULES:
        module = module.rpartition(".")[0]
    return module or None


def _graph() -> dict[str, set[str]]:
    return {
        name: {m for m in map(_existing, _imports(path)) if m and m != name}
        for name, path in MODULES.items()
    }


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_lives_in_a_layer():
    top_level = sorted(n for n in MODULES if n.count(".") == 1 and _layer(n) not in ALLOWED)
    assert top_level == [], f"modules outside every layer: {top_level}"


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layer_imports_only_what_it_may(layer):
    bad = []
    for name, deps in _graph().items():
        if _layer(name) != layer:
            continue
        for dep in deps:
            dep_layer = _layer(dep)
            if dep == "amr_gym" and name.startswith("amr_gym."):
                continue  # the package itself: registration, __version__
            if dep_layer != layer and dep_layer not in ALLOWED[layer]:
                bad.append(f"{name} -> {dep}")
    assert bad == [], f"{layer} may import only {sorted(ALLOWED[layer])}: {bad}"


def test_package_docstrings_say_what_a_layer_holds_and_may_import():
    for layer in ALLOWED:
        path = PACKAGE / layer / "__init__.py"
        if not path.exists():
            continue
        doc = ast.get_docstring(ast.parse(path.read_text()))
        assert doc, f"amr_gym.{layer} has no docstring"
        assert "May import" in doc, f"amr_gym.{layer}: say what the layer may import"


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every back edge of a depth-first search, as the circle it closes."""
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep) :] + [dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return cycles


def test_no_import_circles():
    graph = {k: {d for d in v if d != "amr_gym"} for k, v in _graph().items()}
    assert _cycles(graph) == []


def test_the_cycle_check_can_fail():
    fake = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(fake) == [["a", "b", "c", "a"]]
    # and the import parser follows imports inside functions
    deps = _imports(PACKAGE / "bench" / "entries.py")
    assert any(d.startswith("amr_gym.baselines") for d in deps)


# ``amr_gym/__init__`` registers the env and so imports gymnasium: load the package as a
# bare namespace, then the module, and look at what came with it.
_PROBE = """
import importlib, importlib.util, pathlib, sys, types
root = pathlib.Path(importlib.util.find_spec("amr_gym").origin).parent
package = types.ModuleType("amr_gym")
package.__path__ = [str(root)]
sys.modules["amr_gym"] = package
for name in sys.argv[1:]:
    importlib.import_module("amr_gym." + name)
print("gymnasium" in sys.modules)
"""


def _plain_modules() -> list[str]:
    names = []
    for name in MODULES:
        rest = name.partition(".")[2]
        if any(rest == p or rest.startswith(p + ".") for p in PLAIN):
            names.append(rest)
    return sorted(names)


def test_plain_layers_import_no_gymnasium():
    names = _plain_modules()
    assert "world.camera" in names and "plants.kinematic" in names
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, *names], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False", f"one of {names} imports gymnasium"


def test_the_env_module_does_import_gymnasium():
    """The probe can fail: the env module is not plain."""
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, "envs.amr_track"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "True"


# --------------------------------------------------------------------------- old paths


@pytest.mark.parametrize(
    "old, new, name",
    [
        ("amr_gym.env", "amr_gym.envs.amr_track", "AMRTrackEnv"),
        ("amr_gym.plant", "amr_gym.plants.identified", "IdentifiedRobot"),
        ("amr_gym.robot", "amr_gym.plants.kinematic", "KinematicRobot"),
        ("amr_gym.tracks", "amr_gym.world.tracks", "make_track"),
        ("amr_gym.leaderboard", "amr_gym.bench.leaderboard", "run"),
        ("baselines.classical", "amr_gym.baselines.classical", "LeadCompensator"),
    ],
)
def test_old_module_paths_warn_and_give_the_same_objects(old, new, name):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
        module = importlib.import_module(old)
    assert getattr(module, name) is getattr(importlib.import_module(new), name)


def test_plant_parameters_keep_their_old_path():
    sys.modules.pop("amr_gym.plant", None)
    with pytest.warns(DeprecationWarning):
        from amr_gym.plant import RobotParameters
    from amr_gym.plants import RobotParameters as new

    assert RobotParameters is new


def test_the_documented_imports_work_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        import gymnasium as gym

        import amr_gym  # noqa: F401
        from amr_gym.baselines import LeadCompensator, PController, PIDController  # noqa: F401
        from baselines import LeadCompensator as checkout_lead

        gym.make("AMRTrack-v1").close()
    assert checkout_lead is LeadCompensator


@pytest.mark.parametrize("module", ["train.ppo", "train.seeds", "assignments.grade"])
def test_checkout_entry_points_run(module):
    out = subprocess.run(
        [sys.executable, "-m", module, "--help"], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert "usage:" in out.stdout


def test_a_third_plant_is_one_registry_line(monkeypatch):
    """The env takes any registered plant; nothing else names the built-in ones."""
    import gymnasium as gym

    from amr_gym import plants

    spec = plants.PlantSpec(
        "identified-copy", "amr_gym.plants.identified:IdentifiedRobot", False, "test"
    )
    monkeypatch.setitem(plants.PLANTS, spec.name, spec)
    a = gym.make("AMRTrack-v0", plant="identified-copy", max_episode_steps=50)
    b = gym.make("AMRTrack-v0", plant="identified", max_episode_steps=50)
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    assert oa == ob
    for _ in range(40):
        ra = a.step([0.2])
        rb = b.step([0.2])
        assert ra[0] == rb[0] and ra[1] == rb[1]
        assert ra[2] == rb[2]
        if ra[2]:  # the line is lost at step 12: a new episode, the same again
            assert a.reset(seed=2)[0] == b.reset(seed=2)[0]
    assert isinstance(a.unwrapped.sim, plants.Plant)
