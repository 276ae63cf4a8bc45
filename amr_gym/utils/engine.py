"""Where independent jobs run: in this process (:func:`local_map`) or as Ray tasks on a
local or remote Ray cluster (:func:`ray_map`), with the same results in the same order.

The seam the commands share (``amr-gym leaderboard --ray``, ``python -m train.seeds
--ray``): a command cuts its work into jobs (plain, picklable data), picks an engine, and
gathers the results, in job order, into the one writer it has either way. Ray is an
optional extra (``pip install 'amr-gym[ray]'``) and is imported only inside
:func:`ray_map` / :func:`ray_session`, so the local path never loads it.

A job lost with its worker or node (a crash, an ``os._exit``, a kill -9, a node that
leaves) is run again up to ``max_retries`` times (Ray's task retries); a job that raises
is not retried and its exception is raised by :func:`ray_map`. A job must therefore be
safe to run twice: pure, or resuming from what it wrote (a checkpoint) before it died.
"""

from __future__ import annotations

import contextlib
import re
import socket
from collections.abc import Callable, Iterator, Sequence
from typing import Any

#: ``--ray`` without an address: start a Ray instance on this machine.
LOCAL = "local"

_ADDRESS = re.compile(r"^(auto|ray://[^\s/]+:\d+|[A-Za-z0-9_.\-\[\]:]+:\d{1,5})$")


class EngineError(RuntimeError):
    """Ray is missing, or the cluster cannot be reached."""


def local_map(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    *,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(job) for job in jobs]`` in this process; ``on_result(i, result)`` after each."""
    out = []
    for i, job in enumerate(jobs):
        out.append(fn(job))
        if on_result is not None:
            on_result(i, out[-1])
    return out


def check_address(address: str | None) -> str | None:
    """``None`` or ``"local"`` (start Ray here), ``"auto"``, ``host:port`` or
    ``ray://host:port``; raises ``ValueError`` for anything else.
    """
    if address is None or address == LOCAL:
        return None
    if not isinstance(address, str) or not _ADDRESS.match(address):
        raise ValueError(
            f"Ray address {address!r}: expected 'local', 'auto', HOST:PORT (the head's GCS "
            "port, 6379 by default) or ray://HOST:PORT"
        )
    return address


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A TCP connection to the head, so that a wrong address fails in seconds (Ray
    itself retries for minutes).
    """
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise EngineError(
            f"no Ray cluster at {address!r}: {exc.strerror or exc} (start one with "
            "`ray start --head` and pass the address it prints)"
        ) from None


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise EngineError(
            "--ray needs the optional Ray extra: pip install 'amr-gym[ray]' "
            f"(import ray failed: {exc})"
        ) from exc
    return ray


@contextlib.contextmanager
def ray_session(address: str | None = None, **init_kwargs: Any) -> Iterator[Any]:
    """Ray, connected: an instance already initialised in this process is used as it is;
    otherwise ``ray.init(address)`` here and ``ray.shutdown()`` on exit.

    Raises:
        ValueError: a malformed address.
        EngineError: no Ray installed, or no cluster at ``address``.
    """
    address = check_address(address)
    ray = _import_ray()
    if ray.is_initialized():
        yield ray
        return
    if address is not None:
        _check_reachable(address)
    try:
        ray.init(address=address, log_to_driver=False, **init_kwargs)
    except (ConnectionError, RuntimeError, TimeoutError) as exc:
        raise EngineError(
            f"cannot connect to the Ray cluster at {address!r}: {exc} (start one with "
            "`ray start --head` and pass the address it prints)"
        ) from exc
    try:
        yield ray
    finally:
        ray.shutdown()


def _call(fn: Callable[[Any], Any], job: Any) -> Any:
    """The Ray task: ``fn(job)`` (``fn`` travels by reference or by pickle)."""
    return fn(job)


def ray_map(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    *,
    address: str | None = None,
    num_cpus: float = 1,
    memory: int | None = None,
    max_retries: int = 3,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(job) for job in jobs]`` as Ray tasks; results in job order.

    Args:
        fn: a picklable callable, e.g. a module-level function or a ``functools.partial``
            of one (workers import it by name, so the package must be installed on every
            node).
        jobs: its arguments, one task each (sent to the workers by pickle).
        address: the cluster (:func:`check_address`); ``None``: Ray on this machine.
        num_cpus: CPUs a task requests (the scheduler runs as many at once as fit).
        memory: bytes of memory a task requests, or None.
        max_retries: runs again of a task whose worker died.
        on_result: called as ``on_result(i, result)`` as results arrive (any order).

    Raises:
        EngineError: no Ray, or no cluster at ``address``.
        Exception: the first exception a job raised.
    """
    with ray_session(address) as ray:
        options: dict[str, Any] = {"num_cpus": num_cpus, "max_retries": max_retries}
        if memory is not None:
            options["memory"] = int(memory)
        remote = ray.remote(_call).options(**options)
        fn_ref = ray.put(fn)
        refs = [remote.remote(fn_ref, job) for job in jobs]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(refs)
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                i = index[ref]
                try:
                    results[i] = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    for other in pending:
                        ray.cancel(other)
                    raise exc.as_instanceof_cause() from None
                if on_result is not None:
                    on_result(i, results[i])
        return results
