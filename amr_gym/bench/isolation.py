"""Score a user's entry in a process of its own, so that it cannot take the others down.

A job runner's rules: each entry (``file.py:callable`` or a model zip) is loaded and run
in a child process with

- its stdout and stderr redirected to files (file descriptors 1 and 2, so C extensions
  too), returned with the outcome and never mixed into the caller's output;
- a timeout for the whole entry, after which the child is killed;
- every exit caught: an exception, ``sys.exit``, ``KeyboardInterrupt`` inside ``act()``,
  ``os._exit`` or a crash of the interpreter make the entry *dead*, with the reason,
  and the caller goes on with the next entry.

The children are forked by a server process of this module (``python -m
amr_gym.bench.isolation``, started on first use and kept for the caller's lifetime),
which has amr-gym imported and its compiled kernels loaded, so a child starts in
milliseconds; unlike ``multiprocessing``'s forkserver it never re-imports the caller's
``__main__``, so a script needs no ``if __name__ == "__main__"`` guard. POSIX only (it
forks). The child sends its rows back as JSON (a file it writes atomically), which the parent
reads as data; the same code (:func:`amr_gym.bench.evaluation.run_episodes`) runs the
episodes in and out of process, so the rows are the same either way.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import math
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: Default time limit of one entry, in seconds (the whole protocol).
DEFAULT_TIMEOUT_S = 1800.0

_OUTPUT_LIMIT = 1 << 20  # bytes of a child's stdout / stderr kept


@dataclass
class Outcome:
    """What an isolated entry gave: rows, or the reason it died, and its output."""

    name: str
    source: str = ""
    rows: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    #: amr-gym's warnings about the entry (e.g. trained on another plant).
    warnings: list[str] = field(default_factory=list)
    stdout: str = ""
    stderr: str = ""


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return value.item()  # numpy scalars
    return value


def _write_json(path: Path, data: Any) -> None:
    from amr_gym.utils.atomic import write_text

    write_text(path, json.dumps(_jsonable(data), allow_nan=True))


def _child(job_dir: str, spec: str, job: dict[str, Any]) -> None:
    """The child: redirect the output, load, run, write ``result.json``."""
    out = Path(job_dir)
    for fd, name in ((1, "stdout"), (2, "stderr")):
        handle = os.open(out / name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(handle, fd)
        os.close(handle)
    sys.stdout = open(1, "w", buffering=1, encoding="utf-8", errors="replace", closefd=False)
    sys.stderr = open(2, "w", buffering=1, encoding="utf-8", errors="replace", closefd=False)
    progress = open(out / "progress", "ab", buffering=0)
    result: dict[str, Any] = {"name": spec, "source": "", "rows": [], "error": None}
    try:
        from amr_gym.baselines.loader import EntryError, load_entry
        from amr_gym.bench.evaluation import PolicyError, run_episodes, trained_on_warning

        # the entry's own warnings go to its (captured) stderr, like its prints
        entry = load_entry(spec, unsafe_load=job["unsafe_load"])
        result.update(name=entry.name, source=entry.source)
        if job.get("plant") is not None:
            message = trained_on_warning(entry.controller, job["plant"], entry.name)
            result["warnings"] = [] if message is None else [message]
        row_fields = dict(job["row_fields"])
        if job["with_source"]:
            row_fields = {"source": entry.source, **row_fields}
        result["rows"] = run_episodes(
            entry.controller,
            [tuple(e) for e in job["episodes"]],
            name=entry.name,
            env_id=job["env_id"],
            env_kwargs=job["env_kwargs"],
            row_fields=row_fields,
            tick=lambda: (progress.write(b"."), None)[1],
        )
    except (EntryError, PolicyError) as exc:
        result["error"] = str(exc)
    except SystemExit as exc:
        result["error"] = f"entry {result['name']!r} called sys.exit({exc.code!r})"
    except KeyboardInterrupt:
        result["error"] = f"entry {result['name']!r} raised KeyboardInterrupt"
    except BaseException as exc:  # anything a user's code may raise
        traceback.print_exc()
        result["error"] = f"entry {result['name']!r}: {type(exc).__name__}: {exc}"
    try:
        _write_json(out / "result.json", result)
    except (TypeError, ValueError) as exc:
        _write_json(out / "result.json", {**result, "rows": [], "error": f"bad rows: {exc}"})
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # skip the user's atexit handlers and finalisers


class _Server:
    """A warm process that forks one child per entry (a forkserver of our own: started
    with ``python -m amr_gym.bench.isolation``, so the caller's ``__main__`` is never
    re-imported, and holding no threads of the caller such as torch's).
    """

    def __init__(self) -> None:
        import amr_gym

        root = str(Path(amr_gym.__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
        self.process: Any = subprocess.Popen(  # text pipes on stdin and stdout
            [sys.executable, "-m", __name__],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
            text=True,
            bufsize=1,
        )

    def alive(self) -> bool:
        return self.process.poll() is None

    def submit(self, request: dict[str, Any]) -> int:
        """Start a job; returns the child's pid."""
        self.process.stdin.write(json.dumps(request) + "\n")
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line.startswith("started "):
            raise RuntimeError(f"the entry server did not start the job: {line!r}")
        return int(line.split()[1])

    def wait(self, poll_s: float) -> int | None:
        """The exit code of the running child, or None if it runs after ``poll_s`` s."""
        ready, _, _ = select.select([self.process.stdout], [], [], poll_s)
        if not ready:
            return None
        line = self.process.stdout.readline()
        if not line.startswith("exited "):
            raise RuntimeError(f"the entry server stopped: {line!r}")
        return int(line.split()[2])

    def close(self) -> None:
        if self.alive():
            self.process.stdin.close()
            self.process.wait(10)


_SERVER: _Server | None = None


def _server() -> _Server:
    global _SERVER
    if _SERVER is None or not _SERVER.alive():
        _SERVER = _Server()
        atexit.register(_SERVER.close)
    return _SERVER


def _serve() -> None:
    """The server's loop: one JSON request per line on stdin; fork, report, reap."""
    import gymnasium as gym

    import amr_gym  # noqa: F401  (registers the env)
    import amr_gym.baselines.loader  # noqa: F401
    import amr_gym.bench.evaluation  # noqa: F401

    gym.make("AMRTrack-v0").reset(seed=0)  # load the compiled kernels once
    for line in sys.stdin:
        request = json.loads(line)
        pid = os.fork()
        if pid == 0:  # the child
            try:
                os.setpgid(0, 0)  # its own process group: a timeout kills what it started
                null = os.open(os.devnull, os.O_RDONLY)
                os.dup2(null, 0)
                os.chdir(request["cwd"])
                _child(request["job_dir"], request["spec"], request["job"])
            finally:
                os._exit(70)
        print(f"started {pid}", flush=True)
        _, status = os.waitpid(pid, 0)
        print(f"exited {pid} {os.waitstatus_to_exitcode(status)}", flush=True)


def _read(path: Path) -> str:
    if not path.exists():
        return ""
    with open(path, "rb") as fh:
        data = fh.read(_OUTPUT_LIMIT + 1)
    text = data[:_OUTPUT_LIMIT].decode("utf-8", errors="replace")
    return text + ("\n[output truncated]" if len(data) > _OUTPUT_LIMIT else "")


def run_protocol(
    spec: str,
    protocol,
    episodes: Sequence[tuple[str, int]] | None = None,
    *,
    timeout_s: float | None = None,
    unsafe_load: bool = False,
    tick: Callable[[], None] | None = None,
) -> Outcome:
    """:func:`run_isolated` of ``spec`` on a :class:`~amr_gym.bench.protocol.Protocol`:
    its env, conditions, row fields and plant, ``episodes`` (default: the protocol's),
    rows naming their source, and ``timeout_s`` (None: :data:`DEFAULT_TIMEOUT_S`).
    """
    fields = protocol.row_fields()
    return run_isolated(
        spec,
        protocol.episodes if episodes is None else episodes,
        env_id=fields["env_id"],
        env_kwargs=protocol.env_kwargs,
        row_fields=fields,
        with_source=True,
        plant=protocol.plant,
        timeout_s=timeout_s or DEFAULT_TIMEOUT_S,
        unsafe_load=unsafe_load,
        tick=tick,
    )


def run_isolated(
    spec: str,
    episodes: Sequence[tuple[str, int]],
    *,
    env_id: str = "AMRTrack-v0",
    env_kwargs: Mapping[str, Any] | None = None,
    row_fields: Mapping[str, Any] | None = None,
    with_source: bool = False,
    plant: str | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    unsafe_load: bool = False,
    tick: Callable[[], None] | None = None,
) -> Outcome:
    """Load the entry ``spec`` and run ``episodes`` in a child process.

    Args:
        spec: the entry (:func:`amr_gym.baselines.loader.load_entry`).
        episodes: ``(track, seed)`` pairs.
        env_id: the env to make.
        env_kwargs: its keyword arguments.
        row_fields: appended to every row.
        with_source: put the entry's source (a ``source`` field) before ``row_fields``.
        plant: warn (in :attr:`Outcome.warnings`) if the entry was trained on another.
        timeout_s: time limit of the whole entry, in seconds.
        unsafe_load: load a model zip with SB3's full loader (runs code in the file).
        tick: called once per finished episode.

    Returns:
        The outcome; ``error`` is None when every episode ran.
    """
    if not (isinstance(timeout_s, (int, float)) and timeout_s > 0 and math.isfinite(timeout_s)):
        raise ValueError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
    from amr_gym.baselines.loader import entry_name

    name = entry_name(spec)
    job = {
        "episodes": [list(e) for e in episodes],
        "env_id": env_id,
        "env_kwargs": dict(env_kwargs or {}),
        "row_fields": dict(row_fields or {}),
        "with_source": with_source,
        "plant": plant,
        "unsafe_load": unsafe_load,
    }
    job_dir = Path(tempfile.mkdtemp(prefix="amr-gym-entry-"))
    try:
        server = _server()
        request = {"job_dir": str(job_dir), "spec": spec, "job": job, "cwd": os.getcwd()}
        pid = server.submit(request)
        deadline = time.monotonic() + timeout_s
        ticks = 0
        timed_out = False
        while True:
            exitcode = server.wait(0.1)
            progress = job_dir / "progress"
            done = progress.stat().st_size if progress.exists() else 0
            while tick is not None and ticks < done:
                ticks += 1
                tick()
            if exitcode is not None:
                break
            if not timed_out and time.monotonic() > deadline:
                timed_out = True
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(pid, signal.SIGKILL)
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        outcome = Outcome(name, stdout=_read(job_dir / "stdout"), stderr=_read(job_dir / "stderr"))
        result_path = job_dir / "result.json"
        if timed_out:
            outcome.error = f"entry {name!r}: no result after {timeout_s:g} s (timeout); killed"
        elif not result_path.exists():
            outcome.error = (
                f"entry {name!r}: its process died (exit code {exitcode}) without a result"
            )
        else:
            data = json.loads(result_path.read_text(encoding="utf-8"))
            outcome.source = str(data.get("source", ""))
            outcome.rows = list(data.get("rows", []))
            outcome.error = data.get("error")
            outcome.warnings = [str(w) for w in data.get("warnings", [])]
        return outcome
    finally:
        shutil.rmtree(job_dir, ignore_errors=True)


if __name__ == "__main__":
    _serve()
