"""Results are reproducible across installs (issue 23, item 3): the environment is pinned
(constraints.txt, used by run.sh and so by CI), every result set records it, and v0's
rollout digests, recorded with the locked environment, are rerun here: when they differ
the message names the package versions that are not the locked ones."""

from __future__ import annotations

import hashlib
import json
import platform
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import amr_gym  # noqa: F401  (registers the env)
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.utils import atomic, environment

#: v0 rollout digests recorded with the locked environment (tests/data/v0_digests.json:
#: the digests and the versions of the packages they depend on).
RECORDED = Path(__file__).parent / "data" / "v0_digests.json"
#: The rollouts: the default robot on both plants, noise and start offsets on.
ROLLOUTS = {
    "kinematic-competition": dict(plant="kinematic", track="competition"),
    "kinematic-generated-3": dict(plant="kinematic", track="generated-3"),
    "identified-oval": dict(plant="identified", track="oval"),
}


def rollout_digest(kwargs: dict, steps: int = 400, seed: int = 11) -> str:
    """sha256 of the observations, rewards and ends of the lead compensator's rollout."""
    env = gym.make("AMRTrack-v0", start_offset_px=5.0, measurement_noise_px=1.0, **kwargs)
    lead, digest = LeadCompensator(), hashlib.sha256()
    obs, _ = env.reset(seed=seed)
    lead.reset()
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(lead.act(obs))
        digest.update(obs.tobytes() + np.float64(reward).tobytes())
        digest.update(np.float64(info["lateral_error_m"]).tobytes())
        if terminated or truncated:
            digest.update(b"end")
            obs, _ = env.reset()
            lead.reset()
    return digest.hexdigest()


def explain(name: str, got: str, want: str, lock: Path) -> str:
    """Why a digest differs: the packages that are not the locked ones, or the code."""
    head = f"v0 rollout {name!r}: digest {got[:16]}... is not the recorded {want[:16]}...; "
    diff = environment.lock_differences(lock)
    if diff:
        return head + f"the environment is not the locked one ({lock.name}): " + "; ".join(diff)
    return head + f"the environment is the locked one ({lock.name}), so the code changed v0"


@pytest.fixture(scope="module")
def recorded():
    return json.loads(RECORDED.read_text())


@pytest.mark.parametrize("name", list(ROLLOUTS))
def test_v0_rollouts_are_the_recorded_ones(name, recorded):
    got, want = rollout_digest(ROLLOUTS[name]), recorded["digests"][name]
    assert got == want, explain(name, got, want, environment.LOCK_FILE)


def test_the_digests_were_recorded_with_the_locked_versions(recorded):
    lock = environment.read_lock()
    for package, version in recorded["packages"].items():
        assert lock[package] == version, f"{package}: recorded {version}, locked {lock[package]}"


def test_a_different_environment_is_named_in_the_message(tmp_path):
    have = environment.installed()
    lock = tmp_path / "constraints.txt"
    lock.write_text(f"# a lock\nnumpy==0.0.1\ngymnasium=={have['gymnasium']}\nnot-a-pkg==1.0\n")
    message = explain("x", "a" * 64, "b" * 64, lock)
    assert f"numpy {np.__version__} (locked: 0.0.1)" in message
    assert "not-a-pkg not installed (locked: 1.0)" in message and "gymnasium" not in message
    lock.write_text(f"numpy=={np.__version__}\n")
    assert "so the code changed v0" in explain("x", "a" * 64, "b" * 64, lock)


def test_the_lock_file_pins_every_package_of_the_run_sh_install():
    pins = environment.read_lock()
    for package in ("numpy", "numba", "gymnasium", "scipy", "torch", "stable-baselines3"):
        assert package in pins, package
    assert pins["torch"].startswith("2.13.0")
    assert "amr-gym" not in pins
    assert "-c constraints.txt" in (environment.LOCK_FILE.parent / "run.sh").read_text()


@pytest.mark.parametrize("line", ["numpy>=1", "numpy", "-e .", "numpy==1.0 extra"])
def test_a_lock_line_that_is_not_a_pin_is_refused(tmp_path, line):
    lock = tmp_path / "c.txt"
    lock.write_text(f"# header\n{line}\n")
    with pytest.raises(ValueError, match=r"c.txt:2: expected 'name==version'"):
        environment.read_lock(lock)


def test_every_result_set_records_its_environment(tmp_path):
    with atomic.result_set(tmp_path / "set") as rs:
        rs.write_text("a.md", "hello")
    env = json.loads((tmp_path / "set" / atomic.MANIFEST).read_text())["environment"]
    assert env["python"] == platform.python_version()
    assert env["platform"] == platform.platform() and env["machine"] == platform.machine()
    assert env["packages"]["numpy"] == np.__version__
    assert env["packages"]["gymnasium"] == gym.__version__
    assert env["packages"]["amr-gym"] == amr_gym.__version__
    assert atomic.verify(tmp_path / "set")["environment"] == env
