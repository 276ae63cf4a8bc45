"""The README's note on vectorised envs started by spawn / forkserver (issue 10, item 22)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import sys
    import gymnasium as gym
    {top_import}

    def main():
        envs = gym.vector.AsyncVectorEnv(
            [lambda: gym.make({env_id!r}) for _ in range(2)], context={context!r}
        )
        obs, _ = envs.reset(seed=0)
        envs.close()
        print("ok", obs.ravel().tolist())

    if __name__ == "__main__":
        main()
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("context", ["spawn", "forkserver"])
@pytest.mark.parametrize(
    "top_import, env_id, works",
    [
        ("import amr_gym  # noqa: F401", "AMRTrack-v0", True),
        ("", "amr_gym:AMRTrack-v0", True),
        ("", "AMRTrack-v0", False),
    ],
)
def test_spawned_workers_need_the_import_or_the_module_id(
    tmp_path, context, top_import, env_id, works
):
    script = tmp_path / "vec.py"
    script.write_text(SCRIPT.format(top_import=top_import, env_id=env_id, context=context))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300
    )
    if works:
        assert out.returncode == 0 and "ok [160.0, 160.0]" in out.stdout, out.stderr
    else:
        assert out.returncode != 0 and "AMRTrack" in out.stderr
