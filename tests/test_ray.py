"""The Ray path's seams without a cluster: the local path loads no Ray, bad addresses and
a missing extra fail with a message, a worker without the entry's file runs the bytes
it was sent. (The runs on Ray are in test_ray_cluster.py.)"""

import subprocess
import sys
from pathlib import Path

import pytest

from amr_gym.utils import engine

ROOT = Path(__file__).resolve().parents[1]

NO_RAY = """
import sys
import amr_gym, train.seeds, train.sweep
import amr_gym.bench.leaderboard, amr_gym.train.seeds, amr_gym.train.sweep
from amr_gym.bench import leaderboard
from amr_gym.bench.protocol import tiny_protocol
from amr_gym.cli import build_parser
from amr_gym.utils import engine

build_parser().parse_args(["leaderboard", "--protocol", "tiny"])
rows = leaderboard.run(["P"], tiny_protocol(), None, progress=False).rows
assert len(rows) == 2, rows
assert engine.local_map(abs, [-1, 2]) == [1, 2]
print("ray" in sys.modules)
"""


def test_the_local_path_imports_no_ray():
    out = subprocess.run(
        [sys.executable, "-c", NO_RAY], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False", "the local path imported ray"


def test_local_map_keeps_order_and_reports_each_result():
    seen = []
    assert engine.local_map(str, [3, 1, 2], on_result=lambda i, r: seen.append((i, r))) == [
        "3",
        "1",
        "2",
    ]
    assert seen == [(0, "3"), (1, "1"), (2, "2")]


@pytest.mark.parametrize("address", ["", "nohost", "host:port", "http://x:1", "a b:1", 6379])
def test_a_malformed_address_is_refused(address):
    with pytest.raises(ValueError, match="Ray address .*expected 'local', 'auto', HOST:PORT"):
        engine.check_address(address)


@pytest.mark.parametrize("address", [None, "local", "auto", "10.0.0.1:6379", "ray://head:10001"])
def test_well_formed_addresses_pass(address):
    expected = None if address in (None, "local") else address
    assert engine.check_address(address) == expected


def test_no_cluster_at_the_address_fails_fast():
    pytest.importorskip("ray")
    with pytest.raises(engine.EngineError, match=r"no Ray cluster at '127\.0\.0\.1:1'.*ray start"):
        with engine.ray_session("127.0.0.1:1"):
            pass


def test_a_missing_ray_extra_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` does when it is absent
    with pytest.raises(engine.EngineError, match=r"pip install 'amr-gym\[ray\]'"):
        engine.ray_map(abs, [1])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["leaderboard", "--protocol", "tiny", "--ray=nonsense"], "Ray address 'nonsense'"),
        (["leaderboard", "--protocol", "tiny", "--ray=127.0.0.1:1"], "no Ray cluster at"),
    ],
)
def test_leaderboard_cli_errors(argv, message, capsys, tmp_path):
    pytest.importorskip("ray")
    from amr_gym.cli import main

    with pytest.raises(SystemExit) as exc:
        main([*argv, "--no-progress", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "leaderboard").exists()


@pytest.mark.parametrize(
    "module, argv, message",
    [
        ("amr_gym.train.seeds", ["--ray=nonsense", "--train-only"], "Ray address 'nonsense'"),
        ("amr_gym.train.seeds", ["--ray=127.0.0.1:1", "--train-only"], "no Ray cluster at"),
        ("amr_gym.train.sweep", ["--ray=127.0.0.1:1"], "no Ray cluster at"),
        ("amr_gym.train.sweep", ["--max-steps", "10", "--eval-every", "20"], "exceeds"),
        ("amr_gym.train.sweep", ["--trials", "0"], "--trials must be >= 1"),
    ],
)
def test_seeds_and_sweep_cli_errors(module, argv, message, tmp_path):
    pytest.importorskip("ray")
    out = subprocess.run(
        [sys.executable, "-m", module, *argv, "--runs", str(tmp_path / "runs")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out.stderr
    assert message in out.stderr
    assert not (tmp_path / "runs").exists()


def test_sweep_space_holds_the_shipped_values():
    """The first trial is the shipped config: its values must lie in the space."""
    from amr_gym.train import sweep
    from amr_gym.train.ppo import load_config

    base = load_config()
    assert sweep.base_point(base) == {key: sweep._get(base, key) for key in sweep.SPACE}
    with pytest.raises(ValueError, match=r"ppo.n_epochs = 2 is outside .*one of \[5, 10, 20\]"):
        sweep.base_point(sweep.with_values(base, {"ppo.n_epochs": 2}))
    with pytest.raises(ValueError, match=r"ppo.gamma = 0.5 is outside .*in \[0.97, 0.995\]"):
        sweep.base_point(sweep.with_values(base, {"ppo.gamma": 0.5}))
    other = 20 if base["ppo"]["n_epochs"] != 20 else 5
    changed = sweep.with_values(base, {"ppo.n_epochs": other})
    assert changed["ppo"]["n_epochs"] == other and base["ppo"]["n_epochs"] != other
    with pytest.raises(KeyError, match="no key 'learning_rat'"):
        sweep.with_values(base, {"ppo.learning_rat": 1e-3})
    assert sweep.score({"completed": 1.0, "rms_error_px": 5.0}) > sweep.score(
        {"completed": 0.5, "rms_error_px": 1.0}
    )


def test_the_sweep_entry_point_runs():
    out = subprocess.run(
        [sys.executable, "-m", "train.sweep", "--help"], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert "usage: python -m amr_gym.train.sweep" in out.stdout and "--ray" in out.stdout
