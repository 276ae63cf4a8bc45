import warnings

import pytest


@pytest.fixture
def no_warnings():
    """Turn every warning into an error inside the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


@pytest.fixture
def outputs_across_processes():
    """Run a Python script in fresh interpreters with different hash seeds; returns the
    set of their stripped stdouts (one element when the script is deterministic)."""
    import os
    import subprocess
    import sys

    def run(script: str, *args: str, hash_seeds=("1", "2")) -> set[str]:
        outputs = set()
        for hash_seed in hash_seeds:
            out = subprocess.run(
                [sys.executable, "-c", script, *args],
                env={**os.environ, "PYTHONHASHSEED": hash_seed},
                capture_output=True,
                text=True,
                check=True,
            )
            outputs.add(out.stdout.strip())
        return outputs

    return run
