"""Files and sets of files written all or nothing.

Single files (:func:`write_bytes`, :func:`write_text`, :func:`save_figure`,
:func:`copy_file`, :func:`atomic_path`): the content goes to a temporary file in the
destination's directory (``.<name>.<random>.tmp<suffix>``), is flushed and fsynced, then
``os.replace`` puts it in place and the directory is fsynced. A reader sees the old file
or the new one, never a part; a crash or a full disk leaves the old file and no
temporary (it is removed on any failure, KeyboardInterrupt included). A symlink at the
destination is replaced by the new file; the file it pointed to is left alone.

Result sets (:func:`result_set`): the files of one run (a leaderboard's tables and chart,
a report and its figures) live together in one directory, ``<parent>/<name>/``, with
``MANIFEST.json`` (size and sha256 of every file; the environment: Python, platform and
every package's version, :func:`amr_gym.utils.environment.describe`). A run writes its
files into a staging directory ``<parent>/.<name>.stage-<random>/``, fsyncs them and the
manifest, and then swaps the staging directory with the published one in a single ``renameat2(...,
RENAME_EXCHANGE)`` (Linux); the old set, now under the staging name, is deleted. Where
that call is missing (other systems, some file systems) the swap is two renames, and a
run killed between them leaves the old set as ``.<name>.old-<random>/``. Either way a
kill -9 at any moment leaves ``<name>/`` holding the old complete set or the new one
(briefly absent in the two-rename fallback); what it leaves behind is hidden and is
cleaned up, or an interrupted swap undone, by :func:`recover`, which every run calls
first. Writers of the same set take an exclusive ``fcntl.flock`` on
``<parent>/.<name>.lock`` for staging, recovery and swap, so concurrent runs into one
directory serialise: each published set is one run's, never a mixture. :func:`verify`
checks a set against its manifest.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import io
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: Name of a result set's manifest file.
MANIFEST = "MANIFEST.json"


# ----------------------------------------------------------------------------- files
def _fsync_dir(directory: Path) -> None:
    if os.name != "posix":
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _public(path: str | os.PathLike) -> None:
    """``mkstemp`` makes 0600; results are for everyone (as the umask allows)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content to (e.g. by a library's own
    ``save``); on a normal exit it is fsynced and renamed onto ``path``, on an exception
    it is removed. The temporary name ends with ``path``'s suffix.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}"
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            fh.flush()
            os.fsync(fh.fileno())
        _public(tmp_path)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` all or nothing (see the module docstring)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` (newlines untranslated) to ``path`` all or nothing."""
    return write_bytes(path, text.encode("utf-8"))


def figure_bytes(fig: Any, fmt: str = "png", **savefig_kwargs: Any) -> bytes:
    """A matplotlib figure rendered to bytes (nothing touches the disk)."""
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, **savefig_kwargs)
    return buf.getvalue()


def save_figure(path: str | os.PathLike, fig: Any, **savefig_kwargs: Any) -> Path:
    """``fig.savefig`` all or nothing; the format is ``path``'s suffix."""
    path = Path(path)
    return write_bytes(path, figure_bytes(fig, path.suffix.lstrip(".") or "png", **savefig_kwargs))


def copy_file(src: str | os.PathLike, dst: str | os.PathLike) -> Path:
    """Copy ``src`` onto ``dst`` all or nothing."""
    dst = Path(dst)
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)
    return dst


def sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# ----------------------------------------------------------------------------- sets
class ResultSetError(RuntimeError):
    """A result set could not be written, or does not match its manifest."""


class ResultSet:
    """The staging side of :func:`result_set`: add files by name, then it is published."""

    def __init__(self, stage: Path, final: Path) -> None:
        self.stage = stage
        #: Where the set is published.
        self.path = final
        self.files: dict[str, dict[str, Any]] = {}

    def _target(self, name: str) -> Path:
        if not name or name == MANIFEST or Path(name).name != name or name.startswith("."):
            raise ValueError(f"result file name must be a plain file name, got {name!r}")
        if name in self.files:
            raise ValueError(f"result file {name!r} written twice")
        return self.stage / name

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Add a file; returns the path it will have once the set is published."""
        target = self._target(name)
        with open(target, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        self.files[name] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
        return self.path / name

    def write_text(self, name: str, text: str) -> Path:
        """Add a UTF-8 text file."""
        return self.write_bytes(name, text.encode("utf-8"))

    def save_figure(self, name: str, fig: Any, **savefig_kwargs: Any) -> Path:
        """Add a matplotlib figure (format from the name's suffix)."""
        fmt = Path(name).suffix.lstrip(".") or "png"
        return self.write_bytes(name, figure_bytes(fig, fmt, **savefig_kwargs))

    def _write_manifest(self) -> None:
        from amr_gym.utils.environment import describe

        manifest = {
            "version": 1,
            "files": dict(sorted(self.files.items())),
            "environment": describe(),  # Python, platform and every package's version
        }
        data = (json.dumps(manifest, indent=1) + "\n").encode("utf-8")
        with open(self.stage / MANIFEST, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        _fsync_dir(self.stage)


@contextlib.contextmanager
def _locked(lock_path: Path) -> Iterator[None]:
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (documented)
        yield
        return
    with open(lock_path, "a+b") as fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"waiting for another run writing {lock_path.parent}", file=sys.stderr)
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False if unsupported here."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p]
    renameat2.argtypes += [ctypes.c_uint]
    rc = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, f"renameat2({a}, {b}, RENAME_EXCHANGE): {os.strerror(err)}")


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink(missing_ok=True)
    elif path.exists():
        shutil.rmtree(path, ignore_errors=True)


def recover(path: str | os.PathLike) -> None:
    """Clean up after a writer of the set at ``path`` that was killed: drop staging
    directories, and put back an old set that a two-rename swap had moved aside. Call it
    with the set's lock held (:func:`result_set` does).
    """
    path = Path(path)
    parent, name = path.parent, path.name
    if not parent.is_dir():
        return
    olds = sorted(parent.glob(f".{name}.old-*"))
    if olds and not (path.exists() or path.is_symlink()):
        os.rename(olds.pop(), path)
    for leftover in [*olds, *parent.glob(f".{name}.stage-*")]:
        _remove(leftover)
    _fsync_dir(parent)


@contextlib.contextmanager
def result_set(path: str | os.PathLike) -> Iterator[ResultSet]:
    """Write a set of files published together at the directory ``path``.

    Example::

        with result_set("results/leaderboard") as rs:
            rs.write_text("leaderboard.md", text)
            rs.save_figure("leaderboard.png", fig, dpi=90)

    On a normal exit the set replaces whatever was at ``path`` in one swap (with
    ``MANIFEST.json``); on an exception nothing is published and the staging is removed.
    """
    path = Path(path)
    parent = path.parent
    parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and not path.is_dir() and not path.is_symlink():
        raise ResultSetError(f"{path} exists and is not a result-set directory")
    with _locked(parent / f".{path.name}.lock"):
        recover(path)
        stage = Path(tempfile.mkdtemp(dir=parent, prefix=f".{path.name}.stage-"))
        try:
            os.chmod(stage, 0o777 & ~_umask())
            rs = ResultSet(stage, path)
            yield rs
            rs._write_manifest()
            _publish(stage, path)
        except BaseException:
            _remove(stage)
            raise


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _publish(stage: Path, path: Path) -> None:
    parent = path.parent
    if not (path.exists() or path.is_symlink()):
        os.rename(stage, path)
    elif _exchange(stage, path):
        _fsync_dir(parent)
        _remove(stage)  # now the old set (or the old symlink itself, never its target)
    else:
        old = Path(tempfile.mkdtemp(dir=parent, prefix=f".{path.name}.old-"))
        os.rmdir(old)
        os.rename(path, old)
        os.rename(stage, path)
        _fsync_dir(parent)
        _remove(old)
    _fsync_dir(parent)


def verify(path: str | os.PathLike) -> dict[str, Any]:
    """The manifest of the set at ``path`` after checking every file against it and that
    no other file is there; raises :class:`ResultSetError` naming what is wrong.
    """
    path = Path(path)
    try:
        manifest = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ResultSetError(f"{path}: no readable {MANIFEST}: {exc}") from exc
    files = manifest.get("files", {})
    present = {p.name for p in path.iterdir()} - {MANIFEST}
    if present != set(files):
        raise ResultSetError(
            f"{path}: files {sorted(present)} do not match the manifest's {sorted(files)}"
        )
    for name, meta in files.items():
        if sha256(path / name) != meta["sha256"]:
            raise ResultSetError(f"{path / name}: sha256 does not match the manifest")
    return manifest
