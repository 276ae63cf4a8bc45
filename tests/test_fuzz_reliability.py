"""Fuzzing issue 23's surfaces with Hypothesis (slow suite): the native vector env's
actions, world replay, model zips and built-in entry names. Each test counts anomalies
over its examples and asserts there are none:

- vector actions: a batch accepted that an independent oracle (every row a finite real
  number, not a bool, in an array or list of shape (N, 1) or (N,)) refuses, or refused
  when the oracle accepts it, or any exception but ``TypeError`` / ``ValueError``, or an
  applied ``dV`` that is not the row's value clipped to +-3.5 V;
- world replay: a mutated ``info["conditions"]`` (a field dropped, added, or given a
  random value) that replays as a world whose ``to_info()`` is not the mutated info (a
  field silently defaulted, dropped or cast), or an exception but ``ValueError`` /
  ``TypeError``, or a message that does not name the mutated field;
- model zips: any exception but the loader's own (``UnsafeModelError``, of which
  ``ZipLimitError`` is one) for zips with random members, declared sizes beyond the limits
  (a lying central directory included), corrupted ``data`` and truncated files;
- entry names: a built-in name in any case is that entry.

The deterministic before/after counts (main against this branch) come from
``benchmarks/reliability_counts.py``.
"""

from __future__ import annotations

import io
import json
import math
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

from amr_gym.envs.amr_track_vector import AMRTrackVectorEnv  # noqa: E402
from amr_gym.plants.conditions import world_from_info  # noqa: E402

N = 3
SETTINGS = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
pytestmark = pytest.mark.slow

# ------------------------------------------------------------------ vector actions
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(),
    st.text(max_size=3),
    st.binary(max_size=3),
    st.sampled_from([np.float32(1.5), np.int8(-3), np.bool_(True), np.datetime64(3, "s")]),
)
ROWS = st.one_of(
    SCALARS,
    st.lists(SCALARS, min_size=0, max_size=2),
    st.tuples(SCALARS),
    hnp.arrays(hnp.scalar_dtypes(), st.sampled_from([(1,), (), (2,)])),
)
DTYPES = st.one_of(
    hnp.scalar_dtypes(), st.just(np.dtype(object)), hnp.unicode_string_dtypes(max_len=3)
)
BATCHES = st.one_of(
    st.lists(ROWS, min_size=N - 1, max_size=N + 1),
    st.lists(ROWS, min_size=N, max_size=N).map(tuple),
    hnp.arrays(DTYPES, st.sampled_from([(N, 1), (N,), (N, 2), (1, N), (N + 1, 1), ()])),
    SCALARS,
)


def _real(x) -> float | None:
    """The oracle's value of one real number, or None."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        return None
    try:
        value = float(x)
    except OverflowError:
        return None
    return value if math.isfinite(value) else None


def oracle(batch) -> list[float] | None:
    """Each sub-env's dV if ``batch`` is a valid batch of N real numbers, else None."""
    if isinstance(batch, np.ma.MaskedArray):
        return None
    if isinstance(batch, np.ndarray):
        if batch.dtype.kind not in "iuf" or batch.shape not in ((N, 1), (N,)):
            return None
        values = [_real(v) for v in batch.reshape(N).tolist()]
        return None if None in values else values
    if not isinstance(batch, (list, tuple)) or len(batch) != N:
        return None
    out = []
    for row in batch:
        if isinstance(row, np.ndarray):
            if row.dtype.kind not in "iuf" or row.shape not in ((1,), ()):
                return None
            row = row.reshape(()).item()
        elif isinstance(row, (list, tuple)):
            if len(row) != 1:
                return None
            row = row[0]
        value = _real(row)
        if value is None:
            return None
        out.append(value)
    return out


@pytest.fixture(scope="module")
def vector():
    env = AMRTrackVectorEnv(num_envs=N, plant="identified", track="oval")
    env.reset(seed=0)
    return env


def test_fuzz_vector_actions(vector):
    anomalies: list[str] = []
    seen = {"accepted": 0, "refused": 0}

    @settings(max_examples=1500, **SETTINGS)
    @given(batch=BATCHES)
    def check(batch):
        want = oracle(batch)
        try:
            _, _, terminated, truncated, info = vector.step(batch)
        except (TypeError, ValueError) as exc:
            seen["refused"] += 1
            if want is not None:
                anomalies.append(f"refused a valid batch {batch!r}: {exc}")
            return
        except Exception as exc:  # noqa: BLE001 (counted)
            anomalies.append(f"raw {type(exc).__name__} for {batch!r}: {exc}")
            return
        seen["accepted"] += 1
        if want is None:
            anomalies.append(f"accepted a bad batch {batch!r}")
        elif not np.array_equal(info["dv"], np.clip(want, -3.5, 3.5)):
            anomalies.append(f"dV {info['dv']} for {batch!r}")
        if (terminated | truncated).any():
            vector.reset(seed=0)

    check()
    assert seen["accepted"] > 20 and seen["refused"] > 200, seen
    assert anomalies == [], f"{len(anomalies)} anomalies, e.g. {anomalies[:5]}"


# ------------------------------------------------------------------ world replay
RECORDED = json.loads((Path(__file__).parent / "data" / "world_format_v1.json").read_text())
RECORDED["friction_patches"] = [
    {"x": 1.0, "y": 0.5, "heading": 0.3, "length": 1.0, "width": 1.0, "mu_scale": 0.1}
]
VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.sampled_from(["paper", "mild", "strong", "none", 0, 1, 0.5, [], {}, [1], {"a": 1}]),
)


def _paths(data, prefix=()):
    out = []
    for key, value in data.items() if isinstance(data, dict) else enumerate(data):
        out.append((*prefix, key))
        if isinstance(value, (dict, list)):
            out += _paths(value, (*prefix, key))
    return out


PATHS = _paths(RECORDED)


@st.composite
def mutations(draw):
    info = json.loads(json.dumps(RECORDED))
    edits = []
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        node = info
        try:
            for key in path[:-1]:
                node = node[key]
            kind = draw(st.sampled_from(["drop", "set", "add"]))
            if kind == "drop" and isinstance(node, dict) and path[-1] in node:
                del node[path[-1]]
            elif kind == "add" and isinstance(node, dict):
                node[draw(st.sampled_from(["wind", "extra", "Robot"]))] = draw(VALUES)
                path = (*path[:-1], "unknown")
            elif isinstance(node, (dict, list)):
                node[path[-1]] = draw(VALUES)
            edits.append((kind, path))
        except (KeyError, IndexError, TypeError):
            continue
    return info, edits


def test_fuzz_world_replay():
    anomalies: list[str] = []
    seen = {"accepted": 0, "refused": 0}

    @settings(max_examples=2000, **SETTINGS)
    @given(mutation=mutations())
    def check(mutation):
        info, edits = mutation
        try:
            world = world_from_info(info)
        except (TypeError, ValueError) as exc:
            seen["refused"] += 1
            if "info" not in str(exc) and "conditions" not in str(exc):
                anomalies.append(f"{edits}: a message without the field's place: {exc}")
            return
        except Exception as exc:  # noqa: BLE001 (counted)
            anomalies.append(f"{edits}: raw {type(exc).__name__}: {exc}")
            return
        seen["accepted"] += 1
        want = {"format_version": 1, **info}  # documented: no version is version 1
        if json.loads(json.dumps(world.to_info())) != want:
            anomalies.append(f"{edits}: replayed as another world (a field defaulted or cast)")

    check()
    assert seen["refused"] > 1000 and seen["accepted"] > 20, seen
    assert anomalies == [], f"{len(anomalies)} anomalies, e.g. {anomalies[:5]}"


# ------------------------------------------------------------------ model zips
def _shipped_members() -> dict[str, bytes]:
    from amr_gym.baselines.ppo import SHIPPED_MODEL

    with zipfile.ZipFile(SHIPPED_MODEL) as z:
        return {i.filename: z.read(i.filename) for i in z.infolist()}


def _lie_about_sizes(data: bytes, size: int) -> bytes:
    """The zip ``data`` with every central-directory entry's uncompressed size set to
    ``size`` (what a hostile zip may claim; the members stay as they are)."""
    out = bytearray(data)
    at = out.find(b"PK\x01\x02")
    while at != -1:
        struct.pack_into("<I", out, at + 24, size)
        at = out.find(b"PK\x01\x02", at + 4)
    return bytes(out)


@st.composite
def zips(draw):
    members = dict(_shipped_members())
    kind = draw(st.sampled_from(["extra members", "lying sizes", "bad data", "truncated"]))
    if kind == "extra members":
        for i in range(draw(st.integers(0, 80))):
            members[f"x{i}"] = draw(st.binary(max_size=8))
    if kind == "bad data":
        text = bytearray(members["data"])
        for _ in range(draw(st.integers(1, 20))):
            text[draw(st.integers(0, len(text) - 1))] = draw(st.integers(0, 255))
        members["data"] = bytes(text)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in members.items():
            z.writestr(name, content)
    data = buffer.getvalue()
    if kind == "lying sizes":
        data = _lie_about_sizes(data, draw(st.integers(2**28 + 1, 2**32 - 1)))
    if kind == "truncated":
        data = data[: draw(st.integers(0, len(data) - 1))]
    return kind, data


def test_fuzz_model_zips(tmp_path):
    pytest.importorskip("stable_baselines3")
    from amr_gym.baselines.ppo import load_model
    from amr_gym.baselines.sb3_zip import UnsafeModelError, ZipLimitError

    anomalies: list[str] = []
    seen: dict[str, int] = {}

    @settings(max_examples=120, **SETTINGS)
    @given(case=zips())
    def check(case):
        kind, data = case
        path = tmp_path / "model.zip"
        path.write_bytes(data)
        try:
            load_model(path)
            outcome = "loaded"
        except ZipLimitError:
            outcome = "limit"
        except UnsafeModelError:
            outcome = "refused"
        except Exception as exc:  # noqa: BLE001 (counted)
            anomalies.append(f"{kind}: raw {type(exc).__name__}: {exc}")
            return
        seen[f"{kind}: {outcome}"] = seen.get(f"{kind}: {outcome}", 0) + 1
        if kind == "lying sizes" and outcome != "limit":
            anomalies.append(f"a zip that claims more than the limit was {outcome}")

    check()
    assert seen.get("lying sizes: limit", 0) > 5 and seen.get("extra members: limit", 0) > 5
    assert anomalies == [], f"{len(anomalies)} anomalies, e.g. {anomalies[:5]}"


# ------------------------------------------------------------------ entry names
@settings(max_examples=300, **SETTINGS)
@given(data=st.data())
def test_fuzz_builtin_names_in_any_case(data):
    from amr_gym.baselines.loader import builtin_entries, canonical_spec

    name = data.draw(st.sampled_from(list(builtin_entries())))
    flips = data.draw(st.lists(st.booleans(), min_size=len(name), max_size=len(name)))
    typed = "".join(c.swapcase() if f else c for c, f in zip(name, flips, strict=True))
    assert canonical_spec(typed) == name


def test_mypy_is_clean():
    import shutil
    import subprocess
    import sys

    mypy = shutil.which("mypy", path=str(Path(sys.executable).parent))
    if mypy is None:
        pytest.skip("mypy is not installed (extra dev)")
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([mypy, "amr_gym"], cwd=root, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:]
