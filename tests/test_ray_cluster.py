"""Runs on a local Ray instance (``ray.init(num_cpus=2)``, shut down after, pass or fail):
the leaderboard's files are byte for byte the local run's, a killed worker loses
nothing, a seed's retry resumes from its checkpoint, the sweep writes a config the
trainer reads."""

import json
import os
import shutil
import signal
import textwrap
import threading
import time
from pathlib import Path

import pytest

from amr_gym.bench import leaderboard, remote
from amr_gym.bench.protocol import tiny_protocol

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]

POLICY = textwrap.dedent("""
    import numpy as np

    def policy(obs):
        return np.array([0.01 * (float(obs[0]) - 160.0)], dtype=np.float32)
""")

# First call of the first attempt: leave a mark with the pid and hang (the test kills the
# Ray worker running it); the retry finds the mark and acts like POLICY.
HANGS_ONCE = textwrap.dedent("""
    import os, pathlib, time
    import numpy as np

    MARK = pathlib.Path({mark!r})

    def policy(obs):
        try:  # one winner, even with both tracks' tasks running at once
            fd = os.open(MARK, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            time.sleep(300)
        return np.array([0.01 * (float(obs[0]) - 160.0)], dtype=np.float32)
""")


@pytest.fixture(scope="module")
def ray_local():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _specs(tmp_path: Path, policy: str = POLICY) -> list[str]:
    entry = tmp_path / "mine.py"
    entry.write_text(policy)
    model = tmp_path / "zipped.zip"
    shutil.copy(ROOT / "amr_gym" / "baselines" / "weights" / "ppo.zip", model)
    return ["P", "lead", "PPO", f"{entry}:policy", str(model)]


def test_leaderboard_on_ray_is_byte_identical_to_the_local_run(ray_local, tmp_path):
    specs = _specs(tmp_path)
    here = leaderboard.run(specs, tiny_protocol(), tmp_path / "local", progress=False)
    there = leaderboard.run(
        specs, tiny_protocol(), tmp_path / "ray", progress=False, ray_address="local"
    )
    assert not here.failures and not there.failures
    assert len(there.rows) == 5 * len(tiny_protocol().episodes)
    local, ray = (
        _files(tmp_path / "local" / "leaderboard"),
        _files(tmp_path / "ray" / "leaderboard"),
    )
    assert set(local) == {
        "MANIFEST.json",
        "leaderboard.csv",
        "leaderboard.md",
        "leaderboard.png",
        "leaderboard_episodes.csv",
    }
    assert ray == local


def test_a_worker_without_the_entry_file_runs_the_bytes_it_was_sent(tmp_path, monkeypatch):
    """A remote node: the file is not at the driver's path, the job's bytes are used."""
    (tmp_path / "driver").mkdir()
    (tmp_path / "driver" / "mine.py").write_text(POLICY)
    protocol = tiny_protocol()
    monkeypatch.chdir(tmp_path / "driver")
    [job] = remote.jobs(["mine.py:policy"], protocol)[:1]
    expected = remote.score_job(job, leaderboard.run_entry)
    shutil.rmtree(tmp_path / "driver")  # the "worker" has neither the file nor the directory
    monkeypatch.chdir(tmp_path)
    moved = remote.score_job(job, leaderboard.run_entry)
    assert expected["error"] is None and moved["error"] is None
    assert moved["rows"] == expected["rows"]
    assert {r["source"] for r in moved["rows"]} == {"mine.py:policy"}
    assert not (tmp_path / "mine.py").exists()


def _ancestor_ray_worker(pid: int) -> int:
    """The Ray worker process above ``pid`` (its command line starts with ``ray::``)."""
    while pid > 1:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        if cmdline.startswith(b"ray::"):
            return pid
        stat = Path(f"/proc/{pid}/stat").read_text()
        pid = int(stat.rpartition(")")[2].split()[1])
    raise AssertionError("no Ray worker above the entry's process")


def test_leaderboard_survives_a_killed_worker(ray_local, tmp_path):
    mark = tmp_path / "attempted"
    specs = _specs(tmp_path, HANGS_ONCE.format(mark=str(mark)))
    killed: list[int] = []

    def kill_the_worker() -> None:
        deadline = time.monotonic() + 600
        while not mark.exists() or not mark.read_text():
            if time.monotonic() > deadline:
                return
            time.sleep(0.05)
        child = int(mark.read_text())
        worker = _ancestor_ray_worker(child)
        server = int(Path(f"/proc/{child}/stat").read_text().rpartition(")")[2].split()[1])
        os.kill(worker, signal.SIGKILL)  # the worker first: Ray retries the task
        killed.append(worker)
        for pid in (child, server):  # and the isolated entry it left behind
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    killer = threading.Thread(target=kill_the_worker, daemon=True)
    killer.start()
    there = leaderboard.run(
        specs, tiny_protocol(), tmp_path / "ray", progress=False, ray_address="local"
    )
    killer.join(10)
    assert killed, "the test never killed a worker"
    here = leaderboard.run(specs, tiny_protocol(), tmp_path / "local", progress=False)
    assert not there.failures and not here.failures
    assert _files(tmp_path / "ray" / "leaderboard") == _files(tmp_path / "local" / "leaderboard")


TINY_TRAINING = [
    "n_envs=8",
    "ppo.n_steps=64",
    "ppo.batch_size=128",
    "ppo.n_epochs=2",
    "checkpoint_every=1024",
    "eval_every=100000",
    "eval.tracks=1",
    "env.train_tracks=4",
]


def test_a_seed_killed_after_a_checkpoint_resumes_from_it(ray_local, tmp_path):
    from amr_gym.train import seeds
    from amr_gym.train.ppo import latest_checkpoint

    total = 16384
    run = tmp_path / "runs" / "seed3"
    killed: list[int] = []

    def kill_after_first_checkpoint() -> None:
        deadline = time.monotonic() + 600
        while latest_checkpoint(run) is None:
            if time.monotonic() > deadline:
                return
            time.sleep(0.05)
        pid = json.loads((run / "attempts.jsonl").read_text().splitlines()[0])["pid"]
        killed.append(latest_checkpoint(run)[1])
        os.kill(pid, signal.SIGKILL)

    killer = threading.Thread(target=kill_after_first_checkpoint, daemon=True)
    killer.start()
    seeds.train_seeds_ray(
        [3],
        tmp_path / "runs",
        str(seeds.DEFAULT_CONFIG),
        [*TINY_TRAINING, f"total_timesteps={total}"],
        "local",
        memory_gb=0.5,
    )
    killer.join(10)
    assert killed, "the test never killed the training"
    attempts = [json.loads(line) for line in (run / "attempts.jsonl").read_text().splitlines()]
    assert len(attempts) == 2
    assert attempts[0]["resumed_from"] == 0
    # the retry started from a checkpoint written before the kill, not from scratch
    assert 1024 <= attempts[1]["resumed_from"] < total
    assert attempts[1]["resumed_from"] >= killed[0]
    assert attempts[1]["pid"] != attempts[0]["pid"]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["resumed"] is True and summary["timesteps"] >= total
    assert (run / f"resume_{attempts[1]['resumed_from']}.monitor.csv").exists()
    assert (
        f"resuming from ckpt_{attempts[1]['resumed_from']}_steps.zip"
        in (run / "train.log").read_text()
    )


def test_the_sweep_writes_a_config_the_trainer_reads(ray_local, tmp_path):
    from amr_gym.train import ppo, sweep

    base = tmp_path / "base.json"
    config = ppo.load_config(overrides=[*TINY_TRAINING, "ppo.n_epochs=5"])  # in the space
    base.write_text(json.dumps(config))
    rows = sweep.sweep(
        trials=2,
        max_steps=2048,
        eval_every=1024,
        reduction_factor=2,
        base_config=base,
        runs=tmp_path / "runs",
    )
    assert len(rows) == 2 and rows[0]["score"] >= rows[1]["score"]
    # the first trial is the base config itself
    assert any(all(r[k] == sweep._get(config, k) for k in sweep.SPACE) for r in rows), (
        "the shipped point was not evaluated"
    )
    path = sweep.write(rows, tmp_path / "out", base)
    best = json.loads(path.read_text())
    for key in sweep.SPACE:
        assert sweep._get(best, key) == rows[0][key]
    assert (
        ppo.main(
            ["--config", str(path), "--out", str(tmp_path / "run"), "--total-timesteps", "512"]
            + ["--no-progress"]
        )
        == 0
    )
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["timesteps"] >= 512


def test_protocol_v2_on_ray_is_byte_identical_to_the_local_run(ray_local, tmp_path):
    """Protocol v2's built-in entries as Ray tasks (one per entry and block), a user entry
    isolated on the driver: every file of the result set is the local run's."""
    from amr_gym.bench import leaderboard_v2

    entry = tmp_path / "mine.py"
    entry.write_text(POLICY)
    specs = ["P", "PID", "PPO", f"mine={entry}:policy"]
    tiers = ("a", "d", "e")
    kw = {"scale": 0.01, "progress": False, "reps": 50}
    here = leaderboard_v2.run(specs, tiers, tmp_path / "local", **kw)
    there = leaderboard_v2.run(specs, tiers, tmp_path / "ray", ray_address="local", **kw)
    assert not here.failures and not there.failures
    assert {r["policy"] for r in there.rows} == {"P", "PID", "PPO", "mine"}
    local = _files(tmp_path / "local" / "leaderboard_v2")
    assert _files(tmp_path / "ray" / "leaderboard_v2") == local
    assert "episodes.csv" in local and len(there.rows) == len(here.rows) > 0


def test_protocol_v3_on_ray_is_byte_identical_to_the_local_run(ray_local, tmp_path):
    """Protocol v3 on Ray, screened, tiers (c) (a world per task, raster camera, networks
    per episode) and (e) (the paper's experiment), a user entry isolated on the driver:
    every file of the result set is the local run's."""
    from amr_gym.bench import runner
    from amr_gym.bench.protocols import protocol_by_name

    entry = tmp_path / "mine.py"
    entry.write_text(POLICY)
    specs = ["P", "LQG-delay", "PPO-DR", f"mine={entry}:policy"]
    v3 = protocol_by_name("v3")
    kw = {"scale": 0.02, "progress": False, "reps": 50}
    here = runner.run(v3, specs, ("c", "e"), tmp_path / "local", **kw)
    there = runner.run(v3, specs, ("c", "e"), tmp_path / "ray", ray_address="local", **kw)
    assert not here.failures and not there.failures
    assert {r["policy"] for r in there.rows} == {"P", "LQG-delay", "PPO-DR", "mine"}
    local = _files(tmp_path / "local" / "leaderboard_v3")
    assert _files(tmp_path / "ray" / "leaderboard_v3") == local
    assert "episodes.csv" in local and len(there.rows) == len(here.rows) > 0
