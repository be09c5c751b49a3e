"""Where the benchmark's tasks run: here (``serial``), over the local cores (``process``,
:mod:`concurrent.futures`) or on a Ray cluster (``ray``, the optional extra ``wedge-env[ray]``).

Every executor runs the same :class:`~experiments.benchmark.runner.Task` objects with the same
function (:func:`experiments.benchmark.runner.run_task`) and hands each result to ``on_result``
as it arrives; the caller orders them, so the output does not depend on the executor or on
arrival order.
"""

from __future__ import annotations

import multiprocessing
import os
import socket
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from .runner import run_task

EXECUTORS = ("serial", "process", "ray")
#: retries of a Ray task whose worker died (node lost, out of memory, killed)
RAY_MAX_RETRIES = 3
RAY_INSTALL = 'pip install "wedge-env[ray]"'


class ExecutorUnavailable(RuntimeError):
    """The executor cannot run here (Ray not installed, cluster unreachable)."""


def default_workers() -> int:
    """Worker processes of ``process``: the cores this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not Linux
        return max(os.cpu_count() or 1, 1)


def import_ray() -> Any:
    """The ``ray`` module, or :class:`ExecutorUnavailable` naming the extra to install."""
    try:
        import ray
    except ImportError as exc:
        raise ExecutorUnavailable(
            f"--executor ray needs Ray: {RAY_INSTALL} (ray==2.60.0); {exc}"
        ) from None
    return ray


#: seconds :func:`check_ray_address` waits for a cluster's port to answer
RAY_CONNECT_TIMEOUT = 5.0


def check_ray_address(address: str | None, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """:class:`ExecutorUnavailable` naming ``--ray-address`` unless ``address`` is ``None``,
    ``auto``, ``local`` or a ``[ray://]HOST:PORT`` that accepts a TCP connection within
    ``timeout`` seconds (``ray.init`` would otherwise wait for an unreachable cluster for
    minutes)."""
    if address is None or address in ("auto", "local"):
        return
    host, sep, port = address.split("://", 1)[-1].rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ExecutorUnavailable(f"--ray-address {address!r}: expected auto or HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        why = exc.strerror or str(exc) or type(exc).__name__
        raise ExecutorUnavailable(
            f"--ray-address {address}: no Ray cluster answers at {host}:{port} within "
            f"{timeout:g} s ({why})"
        ) from None


def execute(
    tasks: Sequence[Any],
    on_result: Callable[[Any], None],
    executor: str = "serial",
    workers: int | None = None,
    ray_address: str | None = None,
    fn: Callable[[Any], Any] | None = None,
) -> None:
    """Run ``fn(task)`` (default :func:`~experiments.benchmark.runner.run_task`) for every task with
    ``executor`` and call ``on_result`` with each result as it arrives. ``fn`` must be a
    module-level function (it is sent to the workers by reference).

    ``workers``: processes of ``process`` (default: the usable cores) or CPUs of a local Ray
    (default: Ray's own count); ``ray_address``: ``None`` starts a local Ray, ``"auto"`` joins
    the running cluster, ``"HOST:PORT"`` a given one.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    fn = run_task if fn is None else fn
    if executor == "serial":
        for task in tasks:
            on_result(fn(task))
    elif executor == "process":
        _process(fn, tasks, on_result, workers or default_workers())
    else:
        _ray(fn, tasks, on_result, workers, ray_address)


#: seconds between a worker's checks that the process that started it is still alive
PARENT_POLL_S = 0.5


def _watch_parent(owner: int) -> None:
    """Worker initializer: a daemon thread ends the worker as soon as ``owner`` (the process
    running :func:`execute`) is gone or the worker's own parent changes (its parent, the
    forkserver, ends with the owner), so a killed run (``kill -9``) leaves no worker behind."""
    import threading
    import time

    from wedge_env.atomic import pid_alive

    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent and pid_alive(owner):
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="wedge-env-parent-watch", daemon=True).start()


def _process(fn, tasks: Sequence[Any], on_result, workers: int) -> None:
    # forkserver: workers start from a clean process, safe when the caller holds threads
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    ctx = multiprocessing.get_context(method)
    with ProcessPoolExecutor(
        max_workers=min(workers, max(len(tasks), 1)),
        mp_context=ctx,
        initializer=_watch_parent,
        initargs=(os.getpid(),),
    ) as pool:
        pending = {pool.submit(fn, t) for t in tasks}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    on_result(fut.result())
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _ray(fn, tasks: Sequence[Any], on_result, workers: int | None, address: str | None) -> None:
    ray = import_ray()
    check_ray_address(address)
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = workers
        else:
            kwargs["address"] = address
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ExecutorUnavailable(f"--ray-address {address}: cannot connect ({exc})") from exc
        started = True
    try:
        remote = ray.remote(max_retries=RAY_MAX_RETRIES)(fn)
        pending = [remote.remote(t) for t in tasks]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    on_result(ray.get(ref))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()
