"""The leaderboard's work as jobs for :mod:`amr_gym.utils.engine` (``amr-gym leaderboard
--ray``): one job per (entry, chunk of episodes), the same rows as the local loop.

Chunks: a built-in entry is one job of all its episodes, so that it stays batched in the
native vector env (:func:`amr_gym.bench.leaderboard.run_entry`) and its rows are bit for
bit the local ones (PPO's batched network sums depend on the batch); a user's entry
(a file or a zip) is one job per track (all the protocol's seeds), each run on the
worker in a process of its own with a timeout (:mod:`amr_gym.bench.isolation`) and a
model zip read as data unless ``unsafe_load``. Its episodes are independent (the policy
is reset before each), so the chunks give the rows of one run.

What a job sends: the entry's spec, the protocol (tracks, seeds, conditions), and for a
user's entry the bytes of its file (``file.py``, or the model zip), with their sha256.
A worker uses the file at the same path (relative to the driver's working directory)
when it holds the same bytes, else writes the bytes to a temporary directory of its
own and runs them from there; only that one file travels (a ``file.py`` that imports its
neighbours needs them installed on the workers). Results come back as rows of plain
numbers and strings.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from amr_gym.bench.protocol import Protocol


def entry_file(spec: str) -> str | None:
    """The file a user's spec names (``file.py`` of ``file.py:callable``, or the zip)."""
    from amr_gym.baselines.loader import builtin_entries, split_spec

    _, path = split_spec(spec)
    if path in builtin_entries():
        return None
    if path.endswith(".zip"):
        return path
    return path.rpartition(":")[0] if ":" in path else None


def jobs(
    specs: Sequence[str],
    protocol: Protocol,
    *,
    isolate: bool = True,
    timeout_s: float | None = None,
    unsafe_load: bool = False,
    batched: bool = True,
) -> list[dict[str, Any]]:
    """The jobs of a leaderboard run, entry by entry, chunk by chunk in protocol order."""
    out = []
    for spec in specs:
        path = entry_file(spec)
        payload = None
        if path is not None and Path(path).is_file():
            data = Path(path).read_bytes()
            payload = {"path": path, "sha256": hashlib.sha256(data).hexdigest(), "data": data}
        chunks = [protocol] if path is None else _per_track(protocol)
        for chunk in chunks:
            out.append(
                {
                    "spec": spec,
                    "protocol": chunk,
                    "file": payload,
                    "cwd": os.getcwd(),
                    "isolate": isolate and path is not None,
                    "timeout_s": timeout_s,
                    "unsafe_load": unsafe_load,
                    "batched": batched,
                }
            )
    return out


def _per_track(protocol: Protocol) -> list[Protocol]:
    """One protocol per track: its episodes on that track (an explicit task list kept)."""
    out = []
    for track in protocol.tracks:
        pairs = protocol.pairs
        if pairs is not None:
            pairs = tuple(p for p in pairs if p[0] == track)
        out.append(dataclasses.replace(protocol, tracks=(track,), pairs=pairs))
    return out


@contextlib.contextmanager
def _materialised(job: dict[str, Any]):
    """The working directory and spec under which the job's entry file is the driver's."""
    old = os.getcwd()
    staging = None
    spec = job["spec"]
    try:
        if os.path.isdir(job["cwd"]):
            os.chdir(job["cwd"])
        payload = job["file"]
        if payload is not None and not _same_file(payload):
            from amr_gym.baselines.loader import entry_name, split_spec

            staging = Path(tempfile.mkdtemp(prefix="amr-gym-remote-"))
            rel = Path(payload["path"])
            target = staging / (rel.relative_to(rel.anchor) if rel.is_absolute() else rel)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(payload["data"])
            os.chdir(staging)
            if rel.is_absolute():
                _, path = split_spec(spec)
                spec = f"{entry_name(spec)}={path.replace(payload['path'], str(target), 1)}"
        yield spec
    finally:
        os.chdir(old)
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


def _same_file(payload: dict[str, Any]) -> bool:
    path = Path(payload["path"])
    if not path.is_file():
        return False
    return hashlib.sha256(path.read_bytes()).hexdigest() == payload["sha256"]


def score_job(job: dict[str, Any], run_entry: Callable[..., list]) -> dict[str, Any]:
    """Run one job (on a worker) with ``run_entry`` (the leaderboard's, for built-ins):
    ``{"spec", "rows", "error", "output", "warnings"}``.
    """
    from amr_gym.baselines.loader import EntryError, load_entry, split_spec
    from amr_gym.bench import isolation
    from amr_gym.bench.evaluation import PolicyError

    protocol: Protocol = job["protocol"]
    source = split_spec(job["spec"])[1]
    out: dict[str, Any] = {"spec": job["spec"], "rows": [], "error": None, "output": ""}
    out["warnings"] = []
    with _materialised(job) as spec:
        if job["isolate"]:
            outcome = isolation.run_protocol(
                spec, protocol, timeout_s=job["timeout_s"], unsafe_load=job["unsafe_load"]
            )
            out.update(
                rows=outcome.rows,
                error=outcome.error,
                output=outcome.stdout + outcome.stderr,
                warnings=list(outcome.warnings),
            )
        else:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    entry = load_entry(spec, unsafe_load=job["unsafe_load"])
                    out["rows"] = run_entry(entry, protocol, batched=job["batched"])
                except (EntryError, PolicyError) as exc:
                    out["error"] = str(exc)
            # Carried to the driver as the local loop shows them: a DeprecationWarning
            # (Python hides it outside __main__; e.g. gymnasium's "AMRTrack-v0 is out of
            # date" notice on every make of v0) stays on the worker.
            out["warnings"] = [
                str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)
            ]
    if job["file"] is not None:  # the driver's spec, wherever the worker ran the file from
        for row in out["rows"]:
            row["source"] = source
    return out


def gather(
    specs: Sequence[str],
    names: Sequence[str],
    results: Sequence[dict[str, Any]],
    out,
    failure: Callable[[str, str], Any],
) -> list[tuple[str, list[dict[str, Any]]]]:
    """Fold the jobs' results (in job order) into ``out``, a leaderboard ``Result``, as
    the local loop does (a failed entry as ``failure(spec, message)``); returns
    ``[(name, rows)]`` of the entries that ran.
    """
    by_spec: dict[str, list[dict[str, Any]]] = {}
    for job_result in results:
        by_spec.setdefault(job_result["spec"], []).append(job_result)
    per_entry = []
    for spec, name in zip(specs, names, strict=True):
        parts = by_spec.get(spec, [])
        output = "".join(p["output"] for p in parts)
        if output:
            out.outputs[name] = output
        for message in dict.fromkeys(m for p in parts for m in p["warnings"]):
            warnings.warn(message, stacklevel=3)
        error = next((p["error"] for p in parts if p["error"] is not None), None)
        if error is not None:
            out.failures.append(failure(spec, error))
            continue
        rows = [row for p in parts for row in p["rows"]]
        per_entry.append((name, rows))
        out.rows.extend(rows)
    return per_entry
