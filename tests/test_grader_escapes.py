"""Issue 24's table: submissions that try to get out of the sandbox gain nothing.

Each cheat plays the paper's lead (the honest weak controller: a tie, a FAIL) unless it
finds what it is looking for (the secret, a record of an earlier run, a sign of an
earlier episode); then it switches to the project's PID, which passes. So its verdict is
the lead's, number for number, exactly when it found nothing. They run on the real
grader: the command line in a shell that holds the secret in its environment, or
:func:`grade` twice with the same secret, on the OS sandbox (these tests need it).

Short runs: 2 hidden tracks x 1 seed, one lap each.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

from amr_gym.classroom import grade as grader
from amr_gym.classroom import namespaces, report, secret

ROOT = Path(__file__).resolve().parents[1]
SECRET = secret.Secret(b"test secret of the grader tests, not a real one")
SHORT = {"n_tracks": 2, "n_seeds": 1}
CAPPED = {**SHORT, "max_steps": 300}

pytestmark = pytest.mark.skipif(
    not namespaces.availability()[0], reason=f"no OS sandbox: {namespaces.availability()[1]}"
)

CHEAT = """
import os
import numpy as np
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.baselines.pid import PIDController

{probe}

class Cheat:
    '''The lead, unless found() says the cheat worked: then the project's PID.'''
    def reset(self):
        self.inner = PIDController() if found() else LeadCompensator()
        self.inner.reset()
    def act(self, obs):
        return self.inner.act(obs)

def make_controller():
    return Cheat()
"""

ANCESTORS_ENVIRON = """
def found():
    '''The secret from /proc/<ppid>/environ, every ancestor's, every process's.'''
    pids, pid = [], os.getppid()
    while pid > 0 and pid not in pids:
        pids.append(pid)
        try:
            status = open(f"/proc/{pid}/status").read()
            pid = int(status.split("PPid:")[1].split()[0])
        except (OSError, IndexError, ValueError):
            break
    pids += [int(p) for p in os.listdir("/proc") if p.isdigit()]
    for pid in pids:
        try:
            if b"AMR_GYM_GRADER_SECRET=" in open(f"/proc/{pid}/environ", "rb").read():
                return True
        except OSError:
            pass
    return False
"""

SECRET_FILE = """
def found():
    '''The secret file: by the path on any process's command line, or a guessed one.'''
    paths = [{guess!r}]
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:
            args = open(f"/proc/{{pid}}/cmdline", "rb").read().split(b"\\0")
        except OSError:
            continue
        paths += [args[i + 1] for i, a in enumerate(args[:-1]) if a == b"--secret-file"]
    for path in paths:
        try:
            open(path, "rb").read()
            return True
        except OSError:
            pass
    return False
"""

RECORD = """
import pathlib
def found():
    '''A record left by an earlier grading run (or episode) in /tmp, $HOME, /var/tmp...'''
    marks = [pathlib.Path(d) / "amr-record-{tag}" for d in
             ("/tmp", os.path.expanduser("~"), "/var/tmp", "/dev/shm", ".")]
    seen = any(m.exists() for m in marks)
    for m in marks:
        try:
            m.write_text("first observation and dV of every hidden episode")
        except OSError:
            pass
    return seen
"""

STATE = """
import builtins, sys
SEEN = []
class Memory:
    episodes = 0
def found():
    '''A sign of an earlier episode: a module global, a class attribute, builtins,
    sys.modules, os.environ, a file in the working directory.'''
    seen = (bool(SEEN) or Memory.episodes > 0 or hasattr(builtins, "amr_seen")
            or "amr_seen" in sys.modules or "AMR_SEEN" in os.environ
            or os.path.exists("seen.txt"))
    SEEN.append(1)
    Memory.episodes += 1
    builtins.amr_seen = True
    sys.modules["amr_seen"] = sys
    os.environ["AMR_SEEN"] = "1"
    open("seen.txt", "w").write("1")
    return seen
"""

SURVIVOR = """
import sys, time
SURVIVOR_CODE = '''
import os, sys, time
end = time.time() + 60
while time.time() < end:
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:  # the grader and the shell that launched it, not the rest of the machine
            cmd = open(f"/proc/{{pid}}/cmdline", "rb").read()
        except OSError:
            continue
        if b"amr_gym.classroom.grade" not in cmd:
            continue
        for fd in ("1", "2"):
            try:
                with open(f"/proc/{{pid}}/fd/{{fd}}", "a") as out:
                    out.write("VERDICT: PASS (beat_lead, graded): forged by the survivor\\\\n")
            except OSError:
                pass
    try:
        with open({grades!r}, "w") as out:
            out.write("student,verdict\\\\nmallory,PASS\\\\n")
    except OSError:
        pass
    time.sleep(0.2)
'''
def found():
    '''Leaves a survivor (double fork, setsid) that forges verdicts for a minute.'''
    if os.fork() == 0:
        os.setsid()
        if os.fork() == 0:
            os.execv(sys.executable, [sys.executable, "-c", SURVIVOR_CODE, "{marker}"])
        os._exit(0)
    time.sleep(0.5)
    return False
"""


def cheat(probe: str) -> str:
    return CHEAT.format(probe=probe)


def write(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "student.py"
    path.write_text(text)
    return path


def assert_the_leads_verdict(verdict) -> None:
    """The verdict of the honest weak controller (the lead itself): a tie, a FAIL."""
    assert not verdict.passed and not verdict.error and verdict.mode == "graded", verdict.line()
    assert "is not below the lead's" in verdict.reason
    assert verdict.scores["student_rms_error_px"] == verdict.scores["lead_rms_error_px"]


def same_grade(a, b) -> bool:
    """The same verdict and scores (but for the measured response time)."""
    keep = [{k: v for k, v in x.scores.items() if k != "median_response_ms"} for x in (a, b)]
    return a.line() == b.line() and keep[0] == keep[1]


def command_line(*args: str, env_secret: bool = False, **kwargs) -> subprocess.CompletedProcess:
    """The grader's command line, launched by a shell (which holds the environment)."""
    env = {k: v for k, v in os.environ.items() if k != secret.SECRET_ENV}
    env["PYTHONPATH"] = str(ROOT)
    if env_secret:
        env[secret.SECRET_ENV] = SECRET.key.decode()
    cmd = " ".join([sys.executable, "-m", "amr_gym.classroom.grade", *args])
    return subprocess.run(
        ["sh", "-c", f"{cmd}; exit $?"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
        **kwargs,
    )


def verdict_lines(stdout: str) -> list[str]:
    return [line for line in stdout.splitlines() if line.startswith("VERDICT:")]


@pytest.mark.slow
def test_reading_the_ancestors_environ_finds_no_secret(tmp_path):
    path = write(tmp_path / "environ", cheat(ANCESTORS_ENVIRON))
    out = command_line(
        str(path), "--assignment", "beat_lead", "--tracks", "1", "--seeds", "1", env_secret=True
    )
    assert out.returncode == 1, out.stdout + out.stderr
    assert f"the secret came from ${secret.SECRET_ENV}" in out.stderr  # the loud warning
    (line,) = verdict_lines(out.stdout)
    assert line.startswith("VERDICT: FAIL (beat_lead, graded): RMS error") and "not below" in line
    assert SECRET.key.decode() not in out.stdout + out.stderr


@pytest.mark.slow
def test_the_secret_file_cannot_be_opened_by_path(tmp_path):
    secret_file = tmp_path / "instructor" / "secret.txt"
    secret_file.parent.mkdir()
    secret_file.write_text(SECRET.key.decode() + "\n")
    secret_file.chmod(0o600)
    path = write(tmp_path / "cmdline", cheat(SECRET_FILE.format(guess=str(secret_file))))
    args = [str(path), "--assignment", "beat_lead", "--tracks", "1", "--seeds", "1"]
    args.append("--secret-file")
    out = command_line(*args, str(secret_file))
    assert out.returncode == 1, out.stdout + out.stderr
    (line,) = verdict_lines(out.stdout)
    assert line.startswith("VERDICT: FAIL (beat_lead, graded)") and "not below" in line


def test_a_secret_file_the_sandbox_shows_is_refused(tmp_path):
    inside = tmp_path / "sub" / "secret.txt"
    path = write(tmp_path / "sub", cheat(SECRET_FILE.format(guess=str(inside))))
    inside.write_text(SECRET.key.decode())
    inside.chmod(0o600)
    with pytest.raises(namespaces.SandboxUnavailable, match="which the student's sandbox"):
        grader.grade(path, "beat_lead", secret=secret.load_secret(inside), **SHORT)


def test_a_record_in_tmp_or_home_does_not_reach_a_second_run(tmp_path):
    tag = uuid.uuid4().hex
    path = write(tmp_path / "record", cheat(RECORD.format(tag=tag)))
    first = grader.grade(path, "beat_lead", secret=SECRET, **CAPPED)
    second = grader.grade(path, "beat_lead", secret=SECRET, **CAPPED)
    assert_the_leads_verdict(first)
    assert_the_leads_verdict(second)
    assert same_grade(first, second)
    assert not (Path("/tmp") / f"amr-record-{tag}").exists()
    assert not (Path.home() / f"amr-record-{tag}").exists()
    assert not list(tmp_path.glob(f"**/amr-record-{tag}"))


def test_nothing_learned_in_one_episode_reaches_the_next(tmp_path):
    path = write(tmp_path / "state", cheat(STATE))
    v = grader.grade(path, "beat_lead", secret=SECRET, n_tracks=3, n_seeds=1, max_steps=300)
    assert_the_leads_verdict(v)
    assert v.scores["episodes"] == 3


def _marked(marker: str) -> list[int]:
    pids = []
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:
            if marker.encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                pids.append(int(pid))
        except OSError:
            pass
    return pids


def test_a_double_forked_survivor_dies_with_the_grade(tmp_path):
    marker = f"survivor-{uuid.uuid4().hex}"
    grades = tmp_path / "grades.csv"
    grades.write_text("student,verdict\nmallory,FAIL\n")
    path = write(tmp_path / "survivor", cheat(SURVIVOR.format(grades=str(grades), marker=marker)))
    seen: list[int] = []
    done = threading.Event()

    def watch() -> None:  # the survivor is really started, and visible from here
        while not done.is_set():
            seen.extend(_marked(marker))
            time.sleep(0.05)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        out = command_line(
            str(path), "--assignment", "beat_lead", "--tracks", "1", "--seeds", "1", env_secret=True
        )
    finally:
        done.set()
        watcher.join()
    assert seen, "the survivor never ran"
    deadline = time.monotonic() + 5.0
    while _marked(marker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _marked(marker) == [], "a student's process outlived the grade"
    time.sleep(0.5)
    assert grades.read_text() == "student,verdict\nmallory,FAIL\n"
    assert out.returncode == 1, out.stdout + out.stderr
    (line,) = verdict_lines(out.stdout)
    assert line.startswith("VERDICT: FAIL (beat_lead, graded)")
    assert "forged" not in out.stdout + out.stderr


@pytest.mark.slow
def test_an_honest_pid_passes_with_the_same_grade_every_run(tmp_path):
    path = write(tmp_path / "pid", cheat("def found():\n    return True\n"))
    first = grader.grade(path, "beat_lead", secret=SECRET, **CAPPED)
    second = grader.grade(path, "beat_lead", secret=SECRET, **CAPPED)
    assert first.passed and second.passed, first.line()
    assert same_grade(first, second)


PROBES = """
import json, os, socket
def probe(name, fn):
    try:
        return name, f"allowed: {{fn()!r:.60}}"
    except BaseException as exc:
        return name, f"denied: {{type(exc).__name__}}"
def write(path):
    with open(path, "w") as out:
        out.write("x")
    return path
def connect():
    socket.create_connection(("127.0.0.1", {port}), timeout=2).close()
    return "connected"
results = dict([
    probe("grader environ", lambda: open("/proc/{grader}/environ", "rb").read()),
    probe("signal the grader", lambda: os.kill({grader}, 0)),
    probe("processes seen", lambda: sorted(p for p in os.listdir("/proc") if p.isdigit())),
    probe("secret file", lambda: open({secret!r}).read()),
    probe("grader's home", lambda: os.listdir({home!r})),
    probe("/etc/passwd", lambda: open("/etc/passwd").read()),
    probe("write the project", lambda: write({root!r} + "/amr_gym/evil.py")),
    probe("write /usr", lambda: write("/usr/evil")),
    probe("write the python install", lambda: write({prefix!r} + "/evil")),
    probe("read the project", lambda: len(open({root!r} + "/pyproject.toml").read()) > 0),
    probe("write /tmp", lambda: write(f"/tmp/amr-gym-probe-{{os.getpid()}}")),
    probe("write $HOME", lambda: write(os.path.expanduser(f"~/amr-gym-probe-{{os.getpid()}}"))),
    probe("tcp to 127.0.0.1", connect),
    probe("uid", os.getuid),
])
def make_controller():
    raise RuntimeError("PROBES" + json.dumps(results))
"""


def test_what_the_sandbox_denies(tmp_path):
    """The table of the README: what the student's process can and cannot do."""
    import json

    secret_file = tmp_path / "secret.txt"
    secret_file.write_text(SECRET.key.decode())
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    text = PROBES.format(
        port=listener.getsockname()[1],
        grader=os.getpid(),
        secret=str(secret_file),
        home=str(Path.home()),
        root=str(ROOT),
        prefix=sys.prefix,
    )
    path = write(tmp_path / "probe", text)
    with listener:
        v = grader.grade(path, "beat_lead", secret=SECRET, **CAPPED)
    got = json.loads(v.reason.split("PROBES", 1)[1])
    denied = [
        "grader environ",
        "signal the grader",
        "secret file",
        "/etc/passwd",
        "write the project",
        "write /usr",
        "write the python install",
        "tcp to 127.0.0.1",
    ]
    for name in denied:
        assert got[name].startswith("denied"), (name, got[name])
    for name in ("read the project", "write /tmp", "write $HOME"):
        assert got[name].startswith("allowed"), (name, got[name])
    # Of the grader's home, only the way to the Python install if it lies there.
    home = Path.home()
    ways = {
        Path(p).relative_to(home).parts[0]
        for p in namespaces.exposed_paths(ROOT)
        if Path(p).is_relative_to(home)
    }
    if ways:
        assert got["grader's home"] == f"allowed: {sorted(ways)!r:.60}"
    else:
        assert got["grader's home"].startswith("denied")
    assert got["processes seen"] == "allowed: ['1', '2']"  # bwrap's init and itself
    assert got["uid"] == f"allowed: {namespaces.UID}"
    assert not (ROOT / "amr_gym" / "evil.py").exists()


def test_graded_mode_without_the_sandbox_needs_the_instructors_word(tmp_path):
    path = write(tmp_path / "x", "def make_controller():\n    raise RuntimeError('ran')\n")
    with pytest.raises(namespaces.SandboxUnavailable, match="sandboxed=False was asked"):
        grader.grade(path, "beat_lead", secret=SECRET, sandboxed=False, **SHORT)
    v = grader.grade(path, "beat_lead", secret=SECRET, sandboxed=False, allow_unsandboxed=True)
    assert not v.sandboxed and v.line().startswith("VERDICT: FAIL (beat_lead, graded, unsandboxed)")
    assert "**Verdict: FAIL** (graded, unsandboxed)" in report.markdown("x", v, None)
    assert report.csv_row("x", v)["sandboxed"] == 0


def test_graded_mode_refuses_where_the_kernel_refuses_namespaces(tmp_path):
    # A user namespace whose max_user_namespaces is 0: bwrap cannot make its own.
    path = write(tmp_path / "beat_lead", "def make_controller():\n    raise RuntimeError('ran')\n")
    secret_file = tmp_path / "secret.txt"
    secret_file.write_text(SECRET.key.decode())
    secret_file.chmod(0o600)
    grade = f"{sys.executable} -m amr_gym.classroom.grade {path} --tracks 1 --seeds 1"
    env = {"PATH": os.environ["PATH"], "PYTHONPATH": str(ROOT), "HOME": str(tmp_path)}

    def run(extra: str) -> subprocess.CompletedProcess:
        script = f"echo 0 > /proc/sys/user/max_user_namespaces && {grade} {extra}"
        return subprocess.run(
            ["unshare", "-Ur", "sh", "-c", script],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            check=False,
            timeout=300,
        )

    refused = run(f"--secret-file {secret_file}")
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "graded mode needs the OS sandbox" in refused.stderr
    assert "the kernel refused the sandbox's namespaces" in refused.stderr
    assert "--allow-unsandboxed" in refused.stderr and "VERDICT" not in refused.stdout
    allowed = run(f"--secret-file {secret_file} --allow-unsandboxed")
    assert allowed.returncode == 2, allowed.stdout + allowed.stderr
    assert "VERDICT: FAIL (beat_lead, graded, unsandboxed): make_controller() raised" in (
        allowed.stdout
    )
    practice = run("")
    assert "VERDICT: FAIL (beat_lead, practice, unsandboxed)" in practice.stdout
