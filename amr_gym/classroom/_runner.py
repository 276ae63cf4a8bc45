"""The student's side of the sandbox: run as a script by :mod:`amr_gym.classroom.sandbox`.

``python -I _runner.py ROOT STUDENT ASSIGNMENT FD_IN FD_OUT CPU_S FSIZE_B`` in a fresh
process (never a fork of the grader), inside the OS sandbox of
:mod:`~amr_gym.classroom.namespaces` where it runs, one per hidden episode: it caps its
own resources, loads the student's file and answers the grader's requests on two pipes.
It holds no env, no secret, no grader state; whatever the student's code does to this
process (monkeypatching, ``sys.exit``, printing, reading its stack) stays here.
The grader checks every answer again.

Frames, both ways: a 4-byte big-endian length and that many bytes of JSON. Requests:
``{"op": "reset"}``, ``{"op": "act", "obs": [x]}``, ``{"op": "identify", "data": {...}}``,
``{"op": "quit"}``. Answers: ``{"ok": true}``, ``{"action": float}``,
``{"num": [...], "den": [...]}``, or ``{"error": "..."}``. The first frame is the
runner's ``{"ready": true}`` (or an error) once the student's file is loaded.

This file imports the package only after putting ``ROOT`` on ``sys.path`` (``-I`` leaves
the checkout off it).
"""

from __future__ import annotations

import json
import os
import struct
import sys
import traceback


def _send(fd: int, message: dict) -> None:
    data = json.dumps(message).encode()
    os.write(fd, struct.pack(">I", len(data)) + data)


def _read_exact(fd: int, n: int) -> bytes:
    chunks, got = [], 0
    while got < n:
        chunk = os.read(fd, n - got)
        if not chunk:
            raise EOFError("the grader closed the pipe")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def _receive(fd: int) -> dict:
    (n,) = struct.unpack(">I", _read_exact(fd, 4))
    return json.loads(_read_exact(fd, n))


def _limit_resources(cpu_s: int, fsize_b: int) -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s))
    resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_b, fsize_b))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _raised(what: str, exc: BaseException) -> dict:
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return {"error": f"{what} raised {text}", "traceback": traceback.format_exc()[-4000:]}


def _load(path: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location("student", path)
    if spec is None or spec.loader is None:
        raise RuntimeError(f"no module loader for {path!r} (expected a .py file)")
    module = importlib.util.module_from_spec(spec)
    sys.modules["student"] = module  # so that a student's dataclasses work
    spec.loader.exec_module(module)
    return module


def _action(out) -> dict:
    import numpy as np

    if out is None:
        return {"error": "act() returned None, expected np.array([dV])"}
    try:
        arr = np.asarray(out, dtype=np.float64)
    except (TypeError, ValueError):
        return {"error": f"act() returned a non-number: {out!r:.80}"}
    if arr.shape not in ((1,), ()):
        return {"error": f"act() returned shape {arr.shape}, expected (1,)"}
    value = float(arr.reshape(()))
    if value != value or value in (float("inf"), float("-inf")):
        return {"error": f"act() returned a non-finite action {value!r}"}
    return {"action": value}


def _experiment(data: dict):
    import numpy as np

    from amr_gym.workflow.identification import ExperimentData

    return ExperimentData(
        np.asarray(data["reference_px"], dtype=np.float64),
        np.asarray(data["centroid_px"], dtype=np.float64),
        np.asarray(data["dv"], dtype=np.float64),
        data["plant"],
        data["track"],
        float(data["gain"]),
        float(data["ts"]),
    )


def _model(out) -> dict:
    import control
    import numpy as np

    if isinstance(out, control.TransferFunction):
        if not out.isctime(strict=True):
            return {"error": "identify() must return a continuous-time G_ol(s) (dt = 0)"}
        if out.ninputs != 1 or out.noutputs != 1:
            return {"error": "identify() must return a SISO transfer function"}
        num, den = out.num[0][0], out.den[0][0]
    else:
        try:
            num, den = out
        except (TypeError, ValueError):
            return {
                "error": f"identify() must return a TransferFunction or (num, den), got {out!r:.80}"
            }
    try:
        num = np.atleast_1d(np.asarray(num, dtype=np.float64)).tolist()
        den = np.atleast_1d(np.asarray(den, dtype=np.float64)).tolist()
    except (TypeError, ValueError):
        return {"error": "identify() returned coefficients that are not numbers"}
    return {"num": num, "den": den}


def _controller(controller, op: str, assignment: str):
    """``controller``, or a clear error: a ``reset``/``act`` request without one (only
    ``beat_lead`` makes a controller) is the grader's bug, not the student's.
    """
    if controller is None:
        raise RuntimeError(f"{op!r} requested, but {assignment!r} has no controller")
    return controller


def _serve(module, assignment: str, fd_in: int, fd_out: int) -> None:
    controller = None
    if assignment == "beat_lead":
        if not hasattr(module, "make_controller"):
            _send(fd_out, {"error": "the file defines no make_controller()"})
            return
        try:
            controller = module.make_controller()
        except BaseException as exc:  # noqa: BLE001  (student code may raise anything)
            _send(fd_out, _raised("make_controller()", exc))
            return
    elif not hasattr(module, "identify"):
        _send(fd_out, {"error": "the file defines no identify(data)"})
        return
    _send(fd_out, {"ready": True})
    while True:
        request = _receive(fd_in)
        op = request.get("op")
        if op == "quit":
            return
        answer: dict
        try:
            if op == "reset":
                _controller(controller, op, assignment).reset()
                answer = {"ok": True}
            elif op == "act":
                import numpy as np

                act = _controller(controller, op, assignment).act
                answer = _action(act(np.array(request["obs"], dtype=np.float32)))
            elif op == "identify":
                answer = _model(module.identify(_experiment(request["data"])))
            else:
                answer = {"error": f"unknown request {op!r}"}
        except BaseException as exc:  # noqa: BLE001
            answer = _raised(f"{op}()" if op != "identify" else "identify(data)", exc)
        _send(fd_out, answer)


def main(argv: list[str]) -> None:
    """Entry point (see the module docstring for the arguments)."""
    root, student, assignment, fd_in_arg, fd_out_arg, cpu_s, fsize_b = argv
    fd_in, fd_out = int(fd_in_arg), int(fd_out_arg)
    _limit_resources(int(cpu_s), int(fsize_b))
    sys.path.insert(0, root)
    sys.path.insert(0, os.path.dirname(os.path.abspath(student)))
    try:
        module = _load(student)
    except BaseException as exc:  # noqa: BLE001  (a student's file may fail in any way)
        _send(fd_out, _raised(f"loading {os.path.basename(student)}", exc))
        return
    _serve(module, assignment, fd_in, fd_out)


if __name__ == "__main__":
    main(sys.argv[1:])
