"""``amr-gym leaderboard --workers N`` (amr_gym/bench/workers.py): a pool of processes
writes the files one process writes, byte for byte; bad N is refused by name."""

from dataclasses import replace
from pathlib import Path

import pytest

from amr_gym.bench import runner, workers
from amr_gym.bench.protocols import protocol_by_name
from amr_gym.cli import main

pytest.importorskip("stable_baselines3")

FAILING = """
def make():
    class Broken:
        def reset(self):
            pass

        def act(self, obs):
            raise RuntimeError("broken on purpose")

    return Broken()
"""


def _files(root: Path) -> dict[str, bytes]:
    paths = sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p.relative_to(root)): p.read_bytes() for p in paths}


def _run(protocol, specs, out: Path, n: int, **kw):
    return runner.run(protocol, specs, out_dir=out, progress=False, reps=200, workers=n, **kw)


def test_tiny_protocol_files_are_those_of_one_process(tmp_path):
    """v1's tiny protocol with a built-in entry and a user entry (in a process of its
    own) that fails: the same bytes in every file, the same failure."""
    bad = tmp_path / "bad.py"
    bad.write_text(FAILING)
    specs = ["P", "lead", f"{bad}:make"]
    protocol = protocol_by_name("tiny")
    one = _run(protocol, specs, tmp_path / "one", 1)
    two = _run(protocol, specs, tmp_path / "two", 2)
    assert _files(tmp_path / "one") == _files(tmp_path / "two")
    assert [(f.policy, f.message) for f in two.failures] == [
        (f.policy, f.message) for f in one.failures
    ]
    assert len(one.failures) == 1 and "broken on purpose" in one.failures[0].message


@pytest.mark.slow
def test_v3_camera_tiers_cut_in_chunks_give_the_files_of_one_process(tmp_path, monkeypatch):
    """Protocol v3's raster tier (c) and paper tier (e), screened, with the networks'
    blocks cut into one-episode chunks (the smallest cut): the files of one process."""
    monkeypatch.setattr(workers, "CHUNK_EPISODES", 1)
    monkeypatch.setattr(workers, "NETWORK_CHUNK_EPISODES", 1)  # the exact twins: batches of one
    protocol = protocol_by_name("v3")
    specs, tiers = ["P", "PPO-DR", "RPPO", "PPO-CNN"], ["c", "e"]
    _run(protocol, specs, tmp_path / "one", 1, tiers=tiers, scale=0.02)
    _run(protocol, specs, tmp_path / "two", 2, tiers=tiers, scale=0.02)
    files = _files(tmp_path / "one")
    assert any(name.endswith("episodes.csv") for name in files)
    assert files == _files(tmp_path / "two")


def test_where_a_block_may_be_cut():
    """Per episode (a network on the camera path, any entry in the scalar loop): cut;
    one batched predict (a network on the fast centroid) or an exact twin: whole."""
    from amr_gym.baselines.loader import load_entry

    v3 = protocol_by_name("v3")
    raster = v3.tier_blocks("c", scale=0.02)[0]
    fast = v3.tier_blocks("a", scale=0.02)[0]
    assert raster.env_kwargs.get("centroid_method") == "raster"
    assert fast.env_kwargs.get("centroid_method") in (None, "fast")
    ppo, p, cnn = (load_entry(n) for n in ("PPO-DR", "P", "PPO-CNN"))
    assert workers.per_episode(ppo, raster) and workers.per_episode(cnn, fast)
    assert not workers.per_episode(ppo, fast) and not workers.per_episode(p, raster)
    block = v3.tier_blocks("c")[0]  # full scale: 120 tasks, an exact twin's in 4 chunks
    for name, entry in (("PPO-DR", ppo), ("PPO-CNN", cnn)):
        units = workers.entry_units([(block, name, name, False)], {name: entry}, {})
        assert [len(u.block.episodes) for u in units] == [30, 30, 30, 30]
        assert [e for u in units for e in u.block.episodes] == list(block.episodes)
        assert [u.chunk for u in units] == list(range(len(units)))
    # In the scalar loop (the dynamic plant): chunks of CHUNK_EPISODES.
    scalar = replace(block, plant="dynamic")
    units = workers.entry_units([(scalar, "PPO-DR", "PPO-DR", False)], {"PPO-DR": ppo}, {})
    assert [len(u.block.episodes) for u in units] == [8] * 15
    # A batched classical twin: the whole block.
    units = workers.entry_units([(block, "P", "P", False)], {"P": p}, {})
    assert len(units) == 1


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True, None])
def test_runner_refuses_a_bad_worker_count(bad):
    with pytest.raises(ValueError, match=r"workers must be (an integer )?>= 1, got"):
        runner.run(protocol_by_name("tiny"), ["P"], out_dir=None, progress=False, workers=bad)


def test_runner_refuses_workers_with_ray():
    with pytest.raises(ValueError, match="workers=2 and ray_address: choose one engine"):
        runner.run(protocol_by_name("tiny"), ["P"], out_dir=None, workers=2, ray_address="local")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "0"], "expected an integer >= 1, got 0 (or 'auto': one per CPU)"),
        (["--workers", "two"], "expected an integer >= 1, got 'two' (or 'auto': one per CPU)"),
        (["--workers", "2", "--ray"], "--ray and --workers 2: choose one"),
    ],
)
def test_cli_refuses_a_bad_worker_count(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["leaderboard", "--protocol", "tiny", "--out", str(tmp_path), *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
