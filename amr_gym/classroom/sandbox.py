"""The student's code in a process of its own, behind a pipe.

:class:`Sandbox` starts ``python -I amr_gym/classroom/_runner.py ...`` with
:mod:`subprocess` (a fresh interpreter, never a fork of the grader: a forked child would
inherit the grader's memory, its env objects and its secret), in a new session, with a
clean environment (no ``AMR_GYM_GRADER_SECRET``, no ``PYTHONPATH``), in an empty
temporary working directory, stdin closed and stdout/stderr going to a log file (so a
print never mixes into the protocol). The two sides speak length-prefixed JSON frames on
two dedicated pipes (see :mod:`amr_gym.classroom._runner`); the student's process sees
observations and the logged data it is handed, nothing else.

Time limits (:class:`Limits`), designed for a loaded 2-core machine so that a genuine
controller never fails by chance:

- the real-time budget, ``step_budget_s = 0.05`` (one period at ``Ts``), applies to the
  *median* response time over all steps of a grading run: a controller that needs more
  than a period per step fails, a few steps delayed by a busy machine do not;
- a hard cap per request, ``hang_s`` (5 s): no answer by then is a hang;
- a wall-clock cap per episode, ``episode_s``, and on loading and identification;
- in the student's process, ``RLIMIT_CPU`` (CPU seconds, a backstop for busy loops that
  spawn nothing) and ``RLIMIT_FSIZE`` (output it may write: beyond it, a write raises
  ``OSError: File too large``, Python ignoring ``SIGXFSZ``).

Every failure of the student's side (a crash, a hang, garbage or oversized frames,
``sys.exit``, a non-finite or wrongly shaped action) raises :class:`StudentError` with a
reason for the verdict; it never passes and never takes the grader down.

The OS boundary (:mod:`~amr_gym.classroom.namespaces`): with ``sandboxed=True`` (the
default where the kernel allows it) the process runs under bubblewrap in new user, PID,
mount and network namespaces, sees only ``/usr``, the project and the Python install
(read-only), its submission, an empty private ``/tmp`` and its scratch folder (``$HOME``,
the only writable place, deleted on :meth:`Sandbox.close`); closing the sandbox ends
every process it started. Each sandbox is one fresh interpreter: the grader starts one
per hidden episode, so nothing the student's code learns in one reaches the next.
Without it (``sandboxed=False``, only where an instructor allows it) the process runs as
the grading user and can read that user's files.

:func:`harden_grader_process` makes the grader's own process non-dumpable (Linux): a
process of the same user then cannot read its ``/proc/<pid>/environ`` or memory, nor
attach a debugger to it.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amr_gym.classroom import namespaces

#: The package's root directory (the child puts it on ``sys.path``).
ROOT = Path(__file__).resolve().parents[2]
RUNNER = Path(__file__).with_name("_runner.py")
#: Largest frame the student's process may send, bytes.
MAX_FRAME = 1 << 20
_SIGNALS = frozenset(int(sig) for sig in signal.Signals)


class StudentError(RuntimeError):
    """The student's process failed: the message is the verdict's reason."""


@dataclass(frozen=True)
class Limits:
    """Time and resource limits of a sandboxed student (see the module doc).

    Args:
        step_budget_s: the real-time budget on the median response time, seconds.
        hang_s: hard cap on any one answer, seconds.
        episode_s: wall-clock cap on one episode, seconds.
        load_s: cap on starting the process and loading the file, seconds.
        identify_s: cap on one ``identify(data)`` call, seconds.
        cpu_s: CPU seconds the student's process may use in all.
        output_bytes: bytes it may write to stdout/stderr (and any file).
    """

    step_budget_s: float = 0.05
    hang_s: float = 5.0
    episode_s: float = 120.0
    load_s: float = 60.0
    identify_s: float = 300.0
    cpu_s: int = 900
    output_bytes: int = 16 << 20

    def __post_init__(self) -> None:
        for name in ("step_budget_s", "hang_s", "episode_s", "load_s", "identify_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Limits.{name} must be a positive number, got {value!r}")


def harden_grader_process() -> bool:
    """Make this process non-dumpable (``prctl(PR_SET_DUMPABLE, 0)``); True if done."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(4, 0, 0, 0, 0) == 0  # PR_SET_DUMPABLE = 4
    except (OSError, AttributeError):
        return False


def _clean_environment(home: str, tmp: str) -> dict[str, str]:
    """What the student's process gets of the environment: nothing of the grader's."""
    threads = "1"  # one BLAS / numba thread each: the machine is shared
    return {
        "PATH": os.defpath,
        "HOME": home,
        "TMPDIR": tmp,
        "LANG": "C.UTF-8",
        "MPLBACKEND": "Agg",
        "OMP_NUM_THREADS": threads,
        "OPENBLAS_NUM_THREADS": threads,
        "MKL_NUM_THREADS": threads,
        "NUMBA_NUM_THREADS": threads,
    }


class Sandbox:
    """One student's file loaded in its own process, for one assignment.

    Use as a context manager; :meth:`request` sends one request and returns the answer.

    Args:
        path: the student's ``.py`` file.
        assignment: ``"beat_lead"`` or ``"reidentify_noise"``.
        limits: the :class:`Limits`.
        sandboxed: run in the OS sandbox (:mod:`~amr_gym.classroom.namespaces`); None:
            where :func:`~amr_gym.classroom.namespaces.availability` says it runs.

    Raises:
        namespaces.SandboxUnavailable: if ``sandboxed=True`` and the sandbox cannot run.
    """

    def __init__(
        self,
        path: str | Path,
        assignment: str,
        limits: Limits | None = None,
        *,
        sandboxed: bool | None = None,
    ) -> None:
        self.path = Path(path).resolve()
        self.assignment = assignment
        self.limits = limits or Limits()
        if sandboxed is None:
            sandboxed = namespaces.availability()[0]
        elif sandboxed and not namespaces.availability()[0]:
            raise namespaces.SandboxUnavailable(namespaces.availability()[1])
        self.sandboxed = sandboxed
        self.response_times: list[float] = []
        self._proc: subprocess.Popen | None = None

    def __enter__(self) -> Sandbox:
        try:
            self.start()
        except BaseException:
            self.close()  # a file that fails to load leaves no process or folder behind
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        """Start the process and wait until the student's file is loaded."""
        if self.sandboxed:
            mount, is_dir = namespaces.submission_mount(self.path)
        self._home = tempfile.TemporaryDirectory(prefix="amr-gym-student-")
        # The log lives beside the scratch folder, not in it: the student cannot rewrite it.
        self._log = tempfile.TemporaryFile(prefix="amr-gym-student-log-")  # noqa: SIM115
        scratch = Path(self._home.name) / "box"
        scratch.mkdir()
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        lim = self.limits
        student, home, tmp = str(self.path), str(scratch), str(scratch)
        if self.sandboxed:
            home, tmp = namespaces.BOX, "/tmp"
            student = f"{namespaces.SUBMISSION}/{self.path.name}"
        cmd = [sys.executable, "-I", str(RUNNER), str(ROOT), student, self.assignment]
        cmd += [str(to_child_r), str(from_child_w), str(lim.cpu_s), str(lim.output_bytes)]
        if self.sandboxed:
            cmd = namespaces.command(
                cmd,
                project_root=ROOT,
                scratch=str(scratch),
                submission=mount,
                submission_is_dir=is_dir,
                writable=namespaces.numba_cache_copies(ROOT, Path(self._home.name)),
            )
        try:
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=self._log,
                stderr=self._log,
                cwd=str(scratch),
                env=_clean_environment(home, tmp),
                pass_fds=(to_child_r, from_child_w),
                start_new_session=True,
            )
        finally:
            os.close(to_child_r)
            os.close(from_child_w)
        first = self._receive(lim.load_s, "loading the file")
        if "error" in first:
            raise StudentError(str(first["error"]))
        if first != {"ready": True}:
            raise StudentError(f"protocol error: unexpected first answer {first!r:.80}")

    def request(self, message: dict, timeout: float, what: str) -> dict:
        """Send ``message``; the answer, or :class:`StudentError` naming ``what``."""
        data = json.dumps(message).encode()
        try:
            os.write(self._to_child, struct.pack(">I", len(data)) + data)
        except (BrokenPipeError, OSError):
            raise StudentError(self._died(what)) from None
        answer = self._receive(timeout, what)
        if "error" in answer:
            raise StudentError(str(answer["error"]))
        return answer

    def act(self, obs: float, deadline: float) -> float:
        """The student's dV for the centroid ``obs``, checked here (finite float)."""
        timeout = min(self.limits.hang_s, max(deadline - time.monotonic(), 0.0))
        t0 = time.perf_counter()
        try:
            answer = self.request({"op": "act", "obs": [float(obs)]}, timeout, "act()")
        except StudentError:
            if time.monotonic() >= deadline:
                raise StudentError(
                    f"the episode took longer than {self.limits.episode_s:g} s of wall clock"
                ) from None
            raise
        self.response_times.append(time.perf_counter() - t0)
        value = answer.get("action")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise StudentError(f"protocol error: act() answered {answer!r:.80}")
        if not math.isfinite(value):
            raise StudentError(f"act() returned a non-finite action {value!r}")
        return float(value)

    def median_response_s(self) -> float:
        """Median response time of :meth:`act` so far, seconds (0 if none)."""
        return statistics.median(self.response_times) if self.response_times else 0.0

    def output_tail(self, n: int = 2000) -> str:
        """The last ``n`` characters the student's process printed."""
        try:
            self._log.flush()
            size = self._log.seek(0, os.SEEK_END)
            self._log.seek(max(size - n, 0))
            return self._log.read().decode(errors="replace")
        except (OSError, ValueError):
            return ""

    def close(self) -> None:
        """Ask the process to quit (0.2 s), kill its session (in the sandbox: every process
        it started), delete its scratch folder.
        """
        proc = self._proc
        if proc is not None and proc.poll() is None:
            try:
                data = json.dumps({"op": "quit"}).encode()
                os.write(self._to_child, struct.pack(">I", len(data)) + data)
                proc.wait(timeout=0.2)
            except (OSError, subprocess.TimeoutExpired):
                pass
        if proc is not None:
            self._kill_session()
        for fd in ("_to_child", "_from_child"):
            if hasattr(self, fd):
                try:
                    os.close(getattr(self, fd))
                except OSError:
                    pass
                delattr(self, fd)
        if hasattr(self, "_home"):
            self._log.close()
            self._home.cleanup()
            del self._home

    # ------------------------------------------------------------------ internals

    def _started(self) -> subprocess.Popen:
        """The student's process; a bug (not the student's) if :meth:`start` has not run."""
        if self._proc is None:
            raise RuntimeError(
                "Sandbox: no student process (call start() first, or use `with Sandbox(...)`)"
            )
        return self._proc

    def _kill_session(self) -> None:
        proc = self._started()
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the student's process and its children
        except (ProcessLookupError, PermissionError):
            pass
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()

    def _receive(self, timeout: float, what: str) -> dict:
        deadline = time.monotonic() + timeout
        header = self._read(4, deadline, what)
        (n,) = struct.unpack(">I", header)
        if n > MAX_FRAME:
            raise StudentError(f"protocol error during {what}: a {n}-byte frame (garbage?)")
        body = self._read(n, deadline, what)
        try:
            answer = json.loads(body)
        except (ValueError, UnicodeDecodeError):
            raise StudentError(f"protocol error during {what}: not a JSON frame") from None
        if not isinstance(answer, dict):
            raise StudentError(f"protocol error during {what}: answer {answer!r:.80}")
        return answer

    def _read(self, n: int, deadline: float, what: str) -> bytes:
        chunks, got = [], 0
        while got < n:
            left = deadline - time.monotonic()
            ready = select.select([self._from_child], [], [], max(left, 0.0))[0] if left > 0 else []
            if not ready:
                self._kill_session()
                raise StudentError(
                    f"no answer to {what} within {self._timeout_label(what)} "
                    "(a hang or an endless loop?)"
                )
            chunk = os.read(self._from_child, n - got)
            if not chunk:
                raise StudentError(self._died(what))
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)

    def _timeout_label(self, what: str) -> str:
        lim = self.limits
        seconds = {"loading the file": lim.load_s, "identify(data)": lim.identify_s}
        return f"{seconds.get(what, lim.hang_s):g} s"

    def _died(self, what: str) -> str:
        proc = self._started()
        try:
            code = proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._kill_session()
            code = proc.returncode
        if self.sandboxed and code is not None and code - 128 in _SIGNALS:
            code = 128 - code  # bwrap exits with 128 + the signal that killed the child
        if code is not None and -code in _SIGNALS:
            name = signal.Signals(-code).name
            hint = {
                "SIGXCPU": " (CPU time limit)",
                "SIGXFSZ": " (output limit)",
                "SIGKILL": " (killed: out of memory?)",
            }
            how = f"was killed by {name}{hint.get(name, '')}"
        else:
            how = f"exited with code {code} (sys.exit or os._exit?)"
        tail = self.output_tail(300).strip().splitlines()
        last = f"; its last output: {tail[-1][:160]!r}" if tail else ""
        return f"the student's process {how} during {what}{last}"


class StudentController:
    """A :class:`Sandbox` behind the project's controller protocol (``reset()``,
    ``act(obs)``), so that :func:`amr_gym.bench.evaluation.run_episode` runs it like any
    entry. Only the centroid ``obs[0]`` crosses the pipe.
    """

    name = "student"

    def __init__(self, sandbox: Sandbox) -> None:
        self.sandbox = sandbox
        self.steps = 0
        self._deadline = math.inf

    def reset(self) -> None:
        """Start an episode: the student's ``reset()``, and the episode's clock."""
        lim = self.sandbox.limits
        self.sandbox.request({"op": "reset"}, lim.hang_s, "reset()")
        self.steps = 0
        self._deadline = time.monotonic() + lim.episode_s

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The student's checked dV for this observation."""
        if time.monotonic() > self._deadline:
            raise StudentError(
                f"the episode took longer than {self.sandbox.limits.episode_s:g} s of wall clock"
            )
        value = self.sandbox.act(float(np.asarray(obs).reshape(-1)[0]), self._deadline)
        self.steps += 1
        return np.array([value], dtype=np.float32)
