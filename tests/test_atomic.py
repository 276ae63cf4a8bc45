"""Atomic files and result sets: real kill -9 and concurrent writers (issue 10, items 1, 2, 10)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from amr_gym.utils import atomic

ROOT = Path(__file__).resolve().parents[1]

# A writer that publishes generation after generation of a 4-file set, slowly: the
# delay between files is this script's, not the library's.
_WRITER = textwrap.dedent(
    """
    import importlib.util, sys, time
    # the module alone (standard library only), without the package's gymnasium import
    spec = importlib.util.spec_from_file_location("atomic", sys.argv[5])
    atomic = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(atomic)
    result_set = atomic.result_set
    path, tag, delay, count = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
    for gen in range(count):
        with result_set(path) as rs:
            for name in ("a.md", "b.csv", "c.png", "d_episodes.csv"):
                rs.write_bytes(name, f"{tag} {gen} {name}\\n".encode() * 20000)
                print("wrote", gen, name, flush=True)
                time.sleep(delay)
        print("published", gen, flush=True)
    """
)


def _writer(path: Path, tag: str, delay: float, count: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path), tag, str(delay), str(count), atomic.__file__],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _one_complete_set(path: Path) -> set[str]:
    """Check the set against its manifest; return the (tag, generation) its files carry."""
    manifest = atomic.verify(path)
    assert sorted(manifest["files"]) == ["a.md", "b.csv", "c.png", "d_episodes.csv"]
    heads = {(path / n).read_text().split("\n", 1)[0].rsplit(" ", 1)[0] for n in manifest["files"]}
    assert len(heads) == 1, f"files of different runs in one set: {heads}"
    return heads


def test_write_text_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out" / "x.md"
    atomic.write_text(target, "old")
    atomic.write_text(target, "new")
    assert target.read_text() == "new"
    assert [p.name for p in target.parent.iterdir()] == ["x.md"]


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "x.png"
    atomic.write_text(target, "old")

    class Broken:
        def savefig(self, fh, **kwargs):
            fh.write(b"half")
            raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        atomic.save_figure(target, Broken())
    with pytest.raises(KeyboardInterrupt):
        with atomic.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"]


def test_a_symlink_at_the_destination_is_replaced_not_followed(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("precious")
    results = tmp_path / "results"
    results.mkdir()
    (results / "leaderboard.png").symlink_to(outside)
    atomic.write_bytes(results / "leaderboard.png", b"png")
    assert outside.read_text() == "precious"
    assert not (results / "leaderboard.png").is_symlink()
    assert (results / "leaderboard.png").read_bytes() == b"png"
    # a set directory that is a symlink: the link is replaced, its target untouched
    (outside_dir := tmp_path / "elsewhere").mkdir()
    (outside_dir / "keep").write_text("k")
    (results / "set").symlink_to(outside_dir)
    with atomic.result_set(results / "set") as rs:
        rs.write_text("a.md", "a")
    assert (outside_dir / "keep").read_text() == "k" and not (results / "set").is_symlink()
    assert atomic.verify(results / "set")["files"]["a.md"]["bytes"] == 1


def test_an_exception_publishes_nothing(tmp_path):
    path = tmp_path / "set"
    with atomic.result_set(path) as rs:
        rs.write_text("a.md", "first")
    with pytest.raises(RuntimeError):
        with atomic.result_set(path) as rs:
            rs.write_text("a.md", "second")
            raise RuntimeError
    assert (path / "a.md").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".set.lock", "set"]


def test_verify_catches_a_changed_or_stray_file(tmp_path):
    path = tmp_path / "set"
    with atomic.result_set(path) as rs:
        rs.write_text("a.md", "a")
    (path / "a.md").write_text("b")
    with pytest.raises(atomic.ResultSetError, match="sha256"):
        atomic.verify(path)
    (path / "a.md").write_text("a")
    (path / "stray.tmp").write_text("")
    with pytest.raises(atomic.ResultSetError, match="do not match"):
        atomic.verify(path)


def test_recover_undoes_an_interrupted_two_rename_swap(tmp_path):
    path = tmp_path / "set"
    with atomic.result_set(path) as rs:
        rs.write_text("a.md", "old")
    os.rename(path, tmp_path / ".set.old-x")  # killed between the two renames
    (tmp_path / ".set.stage-y").mkdir()
    atomic.recover(path)
    assert (path / "a.md").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".set.lock", "set"]


@pytest.mark.parametrize(
    "lines, extra_s", [(1, 0.0), (4, 0.0), (4, 0.019), (5, 0.0), (7, 0.01), (13, 0.005)]
)
def test_kill_9_leaves_one_complete_set(tmp_path, lines, extra_s):
    """SIGKILL after ``lines`` lines of output (mid-staging, just before or after a swap)."""
    path = tmp_path / "results" / "set"
    first = _writer(path, "w", 0.0, 1)
    assert first.wait(60) == 0, first.stderr.read()
    proc = _writer(path, "w", 0.02, 1000)
    for _ in range(lines):
        assert proc.stdout.readline(), proc.stderr.read()
    time.sleep(extra_s)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    _one_complete_set(path)
    atomic.recover(path)
    leftovers = sorted(p.name for p in path.parent.iterdir())
    assert leftovers == [".set.lock", "set"]
    _one_complete_set(path)


def test_two_concurrent_writers_never_mix_their_files(tmp_path):
    path = tmp_path / "set"
    writers = [_writer(path, tag, 0.005, 8) for tag in ("alpha", "beta")]
    for w in writers:
        assert w.wait(120) == 0, w.stderr.read()
    (head,) = _one_complete_set(path)
    assert head.split()[0] in {"alpha", "beta"}
    assert sorted(p.name for p in tmp_path.iterdir()) == [".set.lock", "set"]


def test_the_manifest_lists_sizes_and_hashes(tmp_path):
    path = tmp_path / "set"
    with atomic.result_set(path) as rs:
        rs.write_text("a.md", "hello")
    manifest = json.loads((path / atomic.MANIFEST).read_text())
    assert manifest["files"]["a.md"] == {
        "bytes": 5,
        "sha256": "2cf24dba5fb0a30e26e83b2ac5b9e29e1b161e5c1fa7425e73043362938b9824",
    }


_BOARD_WRITER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from amr_gym.bench import leaderboard
    from amr_gym.bench.protocol import tiny_protocol
    result = leaderboard.run(["P", "lead"], tiny_protocol(), None, progress=False)
    for i in range(10**6):
        result.summaries[0]["policy"] = f"P-{i}"  # each set differs from the last
        leaderboard.write(result, Path(sys.argv[1]))
        print("published", i, flush=True)
    """
)


@pytest.mark.slow
def test_a_leaderboard_killed_while_writing_leaves_one_complete_set(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", _BOARD_WRITER, str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        for delay in (0.0, 0.05, 0.11, 0.17, 0.23):
            line = proc.stdout.readline()
            assert line.startswith("published"), proc.stderr.read()
            time.sleep(delay)
            os.kill(proc.pid, signal.SIGSTOP)  # freeze it mid-write, look, go on
            manifest = atomic.verify(tmp_path / "leaderboard")
            assert len(manifest["files"]) == 4
            os.kill(proc.pid, signal.SIGCONT)
        time.sleep(0.13)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    manifest = atomic.verify(tmp_path / "leaderboard")
    md = (tmp_path / "leaderboard" / "leaderboard.md").read_text()
    csv_text = (tmp_path / "leaderboard" / "leaderboard.csv").read_text()
    (name,) = {line.split(",")[0] for line in csv_text.splitlines() if line.startswith("P-")}
    assert f"| {name} |" in md  # the table and the CSV come from the same write
    atomic.recover(tmp_path / "leaderboard")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".leaderboard.lock", "leaderboard"]


@pytest.mark.slow
def test_paper_check_publishes_a_verified_set(tmp_path):
    from amr_gym.cli import main

    assert main(["paper-check", "--out", str(tmp_path)]) == 0
    manifest = atomic.verify(tmp_path / "paper_checks")
    assert set(manifest["files"]) == {"paper_checks.md", "paper_competition.png", "paper_step.png"}
