"""A read-only install (issue 10, item 20): numba finds no cache directory, the env still
works, compiling its kernels without caching.

Running as root, a read-only directory is still writable, so the test blocks numba's
cache locations the way that holds for any user: numba tries ``NUMBA_CACHE_DIR`` (unset
here), then ``__pycache__`` beside the kernel's module, then the user's cache directory
(``$XDG_CACHE_HOME/numba``), each with ``os.makedirs`` and a temporary file in it. In a
copy of the package each kernel module's ``__pycache__`` is a regular file, and
``XDG_CACHE_HOME`` and ``HOME`` are a regular file too: no directory can be made under
them, by anyone. That is the failure of a read-only install: ``RuntimeError: cannot cache
function ...: no locator available``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import amr_gym

SCRIPT = """
import gymnasium as gym
import numpy as np
import amr_gym
assert amr_gym.__file__.startswith({root!r}), amr_gym.__file__
for plant in ("kinematic", "identified"):
    env = gym.make("AMRTrack-v0", plant=plant)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(np.array([0.2], np.float32))
    assert np.isfinite(obs).all() and np.isfinite(reward) and not terminated
print("ok")
"""


def _blocked_copy(tmp_path: Path) -> tuple[Path, dict]:
    root = tmp_path / "site"
    shutil.copytree(
        Path(amr_gym.__file__).parent,
        root / "amr_gym",
        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
    )
    for sub in ("world", "plants"):
        (root / "amr_gym" / sub / "__pycache__").write_text("not a directory\n")
    blocker = tmp_path / "no-home"
    blocker.write_text("not a directory\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(
        PYTHONPATH=str(root),
        PYTHONDONTWRITEBYTECODE="1",
        HOME=str(blocker),
        XDG_CACHE_HOME=str(blocker),
    )
    return root, env


def _run(code: str, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_env_runs_where_numba_cannot_cache(tmp_path):
    root, env = _blocked_copy(tmp_path)
    # The blockade is real: numba itself refuses to cache a function of that package.
    probe = (
        "import numba, amr_gym.world.geometry as g\n"
        "try:\n"
        "    numba.njit(cache=True)(g.wrap_angle)\n"
        "except RuntimeError as exc:\n"
        "    print('refused:', exc)\n"
    )
    probed = _run(probe, tmp_path, env)
    assert "no locator available" in probed.stdout, probed.stdout + probed.stderr
    result = _run(SCRIPT.format(root=str(root)), tmp_path, env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("ok")
