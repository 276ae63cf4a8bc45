"""The counts of issue 23 (reliability round 2), measured on the code importable as
``amr_gym``: run it on main and on a branch to compare.

- ``bad_vector_actions_accepted``: of :data:`BAD_VECTOR_ACTIONS` (each an action the
  scalar env refuses, batched, plus wrong shapes), how many the native vector env's
  ``step`` takes;
- ``bad_vector_seeds_accepted``: reset seeds the scalar env would refuse, taken;
- ``vector_lifecycle_wrong``: of step before reset, step after close, ``call``,
  ``get_attr``, ``set_attr``, how many do not behave as Gymnasium's vector envs;
- ``raw_exceptions``: malformed inputs (vector env and :func:`world_from_info`) that
  raise something other than a ``ValueError`` / ``TypeError`` / Gymnasium error, or one
  whose message does not name what was wrong;
- ``world_fields_silently_defaulted``: fields of a world's info that can be dropped and
  the world still replays;
- ``malformed_worlds_accepted``: malformed world infos (wrong types, out of range,
  unknown fields) that replay;
- ``mypy_errors``: ``mypy amr_gym`` (None when mypy is not installed).

Usage: ``python benchmarks/reliability_counts.py [--no-mypy]`` (prints JSON).
"""

from __future__ import annotations

import argparse
import copy
import datetime
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

N = 3


def _batched(value, n: int = N):
    """``value`` as an (n, 1) object list, the batch of an action the scalar env refuses."""
    return [[value] for _ in range(n)]


#: (label, actions): every one is refused by the scalar env when it is a sub-env's action.
BAD_VECTOR_ACTIONS: list[tuple[str, object]] = [
    ("None", None),
    ("str", "1.0"),
    ("list of str", _batched("1.0")),
    ("array of str", np.array(_batched("1.0"))),
    ("bytes array", np.array(_batched(b"1.0"))),
    ("bool", True),
    ("list of bool", _batched(True)),
    ("bool array", np.ones((N, 1), dtype=bool)),
    ("object array", np.array(_batched(1.0), dtype=object)),
    ("masked array", np.ma.masked_array(np.zeros((N, 1)), mask=False)),
    ("masked array (masked)", np.ma.masked_array(np.zeros((N, 1)), mask=True)),
    ("datetime64 array", np.full((N, 1), np.datetime64(5, "s"))),
    ("timedelta64 array", np.full((N, 1), np.timedelta64(5, "s"))),
    ("complex array", np.full((N, 1), 1.0 + 0j)),
    ("complex with imaginary part", np.full((N, 1), 1.0 + 2j)),
    ("list of complex", _batched(1 + 2j)),
    ("NaN", np.full((N, 1), np.nan)),
    ("inf", np.full((N, 1), np.inf)),
    ("huge int", _batched(10**400)),
    ("dict", {"dv": 1.0}),
    ("range", range(N)),
    ("shape (N, 2)", np.zeros((N, 2))),
    ("shape (N + 1, 1)", np.zeros((N + 1, 1))),
    ("shape ()", np.float64(1.0)),
    ("shape (1, N)", np.zeros((1, N))),
    ("ragged list", [[1.0], [1.0, 2.0], [1.0]]),
    ("list of None", _batched(None)),
    ("mixed str and float", [[1.0], ["1.0"], [1.0]]),
]

#: Reset seeds the scalar env refuses (a seed is a non-negative Python int there).
BAD_VECTOR_SEEDS: list[tuple[str, object]] = [
    ("True", True),
    ("np.bool_", np.True_),
    ("tuple", (1, 2, 3)),
    ("float", 1.5),
    ("str", "3"),
    ("negative", -1),
    ("list with a bool", [0, True, 2]),
    ("list with a float", [0, 1.5, 2]),
    ("list with a negative", [0, -1, 2]),
    ("list of the wrong length", [0, 1]),
    ("dict", {"seed": 1}),
    ("array", np.arange(N)),
]


def _vector_env():
    return gym.make_vec(
        "AMRTrack-v0", num_envs=N, vectorization_mode="vector_entry_point", plant="identified"
    )


def _clear(exc: BaseException, words: tuple[str, ...]) -> bool:
    """Whether ``exc`` is a documented error whose message names one of ``words``."""
    documented = isinstance(exc, (ValueError, TypeError, gym.error.Error))
    return documented and any(w.lower() in str(exc).lower() for w in words)


def vector_counts() -> dict[str, object]:
    """The vector env's counts (module docstring)."""
    accepted, raw, wrong = [], [], []
    env = _vector_env()
    env.reset(seed=0)
    for label, action in BAD_VECTOR_ACTIONS:
        try:
            env.step(action)
        except Exception as exc:  # noqa: BLE001 (classified)
            if not _clear(exc, ("action",)):
                raw.append(f"action {label}: {type(exc).__name__}: {exc}")
        else:
            accepted.append(label)
    seeds_accepted = []
    for label, seed in BAD_VECTOR_SEEDS:
        try:
            env.reset(seed=seed)
        except Exception as exc:  # noqa: BLE001
            if not _clear(exc, ("seed",)):
                raw.append(f"seed {label}: {type(exc).__name__}: {exc}")
        else:
            seeds_accepted.append(label)
    fresh = _vector_env()
    try:
        fresh.step(np.zeros((N, 1)))
    except Exception as exc:  # noqa: BLE001
        if not (isinstance(exc, gym.error.Error) and "reset" in str(exc)):
            wrong.append(f"step before reset: {type(exc).__name__}: {exc}")
    else:
        wrong.append("step before reset: accepted")
    closed = _vector_env()
    closed.reset(seed=0)
    closed.close()
    try:
        closed.step(np.zeros((N, 1)))
    except gym.error.ClosedEnvironmentError:
        pass
    except Exception as exc:  # noqa: BLE001
        wrong.append(f"step after close: {type(exc).__name__}: {exc}")
    else:
        wrong.append("step after close: accepted")
    env.reset(seed=0)
    checks = {
        "call": lambda: env.call("np_random_seed") == (0, 1, 2) or None,
        "get_attr": lambda: env.get_attr("laps") == (1, 1, 1) or None,
        "set_attr": lambda: (
            env.set_attr("level", [0, 1, 2]) or env.get_attr("level") == (0, 1, 2) or None
        ),
    }
    for name, check in checks.items():
        try:
            ok = check()
        except Exception as exc:  # noqa: BLE001
            wrong.append(f"{name}: {type(exc).__name__}: {exc}")
        else:
            if ok is None:
                wrong.append(f"{name}: wrong result")
    return {
        "bad_vector_actions": len(BAD_VECTOR_ACTIONS),
        "bad_vector_actions_accepted": len(accepted),
        "accepted_actions": accepted,
        "bad_vector_seeds": len(BAD_VECTOR_SEEDS),
        "bad_vector_seeds_accepted": len(seeds_accepted),
        "accepted_seeds": seeds_accepted,
        "vector_lifecycle_wrong": len(wrong),
        "lifecycle": wrong,
        "vector_raw_exceptions": len(raw),
        "vector_raw": raw,
    }


def _recorded_world() -> dict:
    """A reset's ``info["conditions"]`` of the randomized preset, through JSON."""
    env = gym.make("AMRTrack-v0", conditions="randomized")
    _, info = env.reset(seed=3)
    return json.loads(json.dumps(info["conditions"]))


#: Values that no field of a world's info takes, and the fields that take them anyway.
BAD_VALUES: list[tuple[str, object]] = [
    ("None", None),
    ("str", "x"),
    ("bool", True),
    ("nan", math.nan),
    ("inf", math.inf),
    ("-5", -5),
    ("1e300", 1e300),
    ("list", []),
    ("dict", {}),
]
#: (field, value label) pairs that are valid: camera and disturbances may be None, a
#: patch's centre and heading any finite number, member None, no friction patches.
VALID = {("member", "None"), ("camera", "None"), ("disturbances", "None")}
VALID |= {("friction_patches", "list")}
VALID |= {(f"friction_patches.0.{k}", v) for k in ("x", "y", "heading") for v in ("-5", "1e300")}


def _leaves(data: dict, prefix: str = "") -> list[str]:
    out = []
    for key, value in data.items():
        path = f"{prefix}{key}"
        out.append(path)
        if isinstance(value, dict):
            out += _leaves(value, path + ".")
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    out += _leaves(item, f"{path}.{i}.")
    return out


def _edit(data: dict, path: str, value=None, delete: bool = False) -> dict:
    out = copy.deepcopy(data)
    keys = path.split(".")
    node = out
    for key in keys[:-1]:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if delete:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return out


def world_inputs() -> list[tuple[str, object, bool, tuple[str, ...]]]:
    """(label, info, valid, words a clear message names): the malformed inputs."""
    from amr_gym.world.friction import FrictionPatch

    base = _recorded_world()
    patch = {"x": 1.0, "y": 0.5, "heading": 0.3, "length": 1.0, "width": 1.0, "mu_scale": 0.1}
    assert FrictionPatch(**patch)
    base["friction_patches"] = [patch]
    base.pop("format_version", None)
    cases: list[tuple[str, object, bool, tuple[str, ...]]] = []
    for path in _leaves(base):
        last = path.split(".")[-1]
        cases.append((f"drop {path}", _edit(base, path, delete=True), False, (last,)))
        for label, value in BAD_VALUES:
            ok = (path, label) in VALID
            cases.append((f"{path}={label}", _edit(base, path, value), ok, (last,)))
    for where in ("", "robot.", "camera.", "friction_patches.0."):
        cases.append((f"unknown {where}extra", _edit(base, where + "extra", 1), False, ("extra",)))
    for label, value in [("None", None), ("list", []), ("str", "x"), ("int", 5)]:
        cases.append((f"info={label}", value, False, ("info", "conditions", "dict")))
        cases.append(
            (f"conditions={label}", {"conditions": value}, False, ("info", "conditions", "dict"))
        )
    cases.append(("format_version=999", base | {"format_version": 999}, False, ("format",)))
    return cases


def world_counts() -> dict[str, object]:
    """The world replay's counts (module docstring)."""
    from amr_gym.plants.conditions import world_from_info

    defaulted, accepted, raw = [], [], []
    cases = world_inputs()
    for label, info, valid, words in cases:
        try:
            world_from_info(info)
        except Exception as exc:  # noqa: BLE001 (classified)
            if valid or not _clear(exc, words):
                raw.append(f"{label}: {type(exc).__name__}: {exc}")
        else:
            if label.startswith("drop "):
                defaulted.append(label[5:])
            elif not valid:
                accepted.append(label)
    return {
        "malformed_worlds": sum(not c[2] for c in cases),
        "world_fields_silently_defaulted": len(defaulted),
        "defaulted": defaulted,
        "malformed_worlds_accepted": len(accepted) + len(defaulted),
        "accepted_worlds": accepted,
        "world_raw_exceptions": len(raw),
        "world_raw": raw,
    }


def mypy_errors(root: Path) -> int | None:
    """``mypy amr_gym``'s error count, or None without mypy."""
    mypy = shutil.which("mypy", path=str(Path(sys.executable).parent)) or shutil.which("mypy")
    if mypy is None:
        return None
    command = [mypy, "amr_gym"]
    if "[tool.mypy]" not in (root / "pyproject.toml").read_text():
        command.append("--ignore-missing-imports")  # no config: the third-party stubs
    out = subprocess.run(command, cwd=root, capture_output=True, text=True).stdout
    found = re.search(r"Found (\d+) errors?", out)
    return int(found.group(1)) if found else 0


def main(argv: list[str] | None = None) -> dict[str, object]:
    """Measure and print the counts as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-mypy", action="store_true")
    args = parser.parse_args(argv)
    import amr_gym

    root = Path(amr_gym.__file__).resolve().parents[1]
    out: dict[str, object] = {"measured": datetime.date.today().isoformat(), "code": str(root)}
    out |= vector_counts()
    out |= world_counts()
    out["raw_exceptions"] = out["vector_raw_exceptions"] + out["world_raw_exceptions"]
    out["mypy_errors"] = None if args.no_mypy else mypy_errors(root)
    print(json.dumps(out, indent=1, default=str))
    return out


if __name__ == "__main__":
    main()
