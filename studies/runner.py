"""One pool runner for the experiments and ``lvs sweep``: tasks out, results back as they finish.

The caller hands :func:`run_each` a picklable function, the tasks and an executor: any object
with the :class:`concurrent.futures.Executor` interface (``submit`` returning a
:class:`concurrent.futures.Future`), such as :func:`local_pool`'s process pool or a Dask
``Client.get_executor()``. Without an executor the tasks run one after the other in this
process. Either way the results come back as ``(task, result)`` pairs in the order the tasks
finish, so the caller can write each one (a CSV row, a progress tick) as it arrives; what a
task computes depends on the task alone (its seeds are its own, e.g. ``(seed, i)``), never on
the executor or the order.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import AbstractContextManager, nullcontext
from typing import Any, TypeVar

__all__ = ["ENGINES", "EngineError", "local_pool", "die_with_parent", "check_scheduler",
           "check_engine", "dask_executor", "open_executor",
           "run_each"]

#: Where tasks can run: a local process pool, or a Dask distributed cluster.
ENGINES = ("pool", "dask")

T = TypeVar("T")


def local_pool(workers: int, start_method: str = "spawn") -> AbstractContextManager[Executor | None]:
    """A process pool of ``workers`` processes to use in a ``with`` block; for ``workers <= 1``
    the block gets None (run in this process).

    ``spawn`` (the default) starts each worker in a fresh interpreter, so no PyBullet state
    is ever forked; a script using it needs the usual ``if __name__ == "__main__":`` guard.
    """
    if workers <= 1:
        return nullcontext(None)
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(start_method),
                               initializer=die_with_parent, initargs=(os.getpid(),))


def die_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """Pool initializer: end this worker when the process that started it dies, however it
    dies (a SIGKILL runs no clean-up of its own), so no worker and no resource tracker (it
    ends when the last worker holding its pipe has gone) outlives a killed sweep.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through ctypes, the kernel's own notice; and on
    any system a daemon thread that ends the worker once ``os.getppid()`` is no longer
    ``parent_pid`` (checked every ``poll_s`` seconds). A SIGINT (a Ctrl-C, which reaches the
    whole process group) ends the worker at once and silently; the parent reports it.
    """
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before the notice was in place
        os._exit(1)
    # a Ctrl-C reaches the whole process group: the parent reports it (exit 130, one line); a
    # worker ends at once and silently (no traceback, no clean-up of a simulator mid-step)
    signal.signal(signal.SIGINT, lambda *_: os._exit(130))

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def run_each(fn: Callable[..., Any], tasks: Iterable[T], *args: Any,
             executor: Executor | None = None) -> Iterator[tuple[T, Any]]:
    """``fn(task, *args)`` for every task -> iterator of ``(task, result)`` as each finishes.

    Parameters
    ----------
    fn : callable
        Module-level (picklable) function of ``(task, *args)``.
    tasks : iterable
        Submitted in this order (put the longest first for a balanced pool).
    *args
        Passed to every call after the task.
    executor : Executor, optional
        Where the calls run. Every task is submitted before this function returns, so the
        caller may do other work before it starts iterating; the iterator then yields in
        completion order and re-raises a task's exception when it reaches it. None runs the
        tasks here, lazily, in order, as the iterator is consumed.
    """
    tasks = list(tasks)
    if executor is None:
        return ((t, fn(t, *args)) for t in tasks)
    futures = {executor.submit(fn, t, *args): t for t in tasks}
    return ((futures[f], f.result()) for f in as_completed(futures))


class EngineError(ValueError):
    """An engine that cannot start as asked (not installed, scheduler unreachable)."""


@contextlib.contextmanager
def dask_executor(scheduler: str | None = None, workers: int = 1) -> Iterator[Executor]:
    """A Dask distributed cluster as an Executor (``Client.get_executor()``), in a ``with`` block.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``): its workers run the tasks and
        need this package installed (and its files, e.g. a ``--map``, at the same paths).
        None starts a local cluster of ``workers`` single-threaded processes on loopback
        (127.0.0.1), dashboard off, closed at the end of the block.
    workers : int
        Processes of the local cluster.

    The executor's ``workers`` attribute is the number of worker threads of the cluster.
    Dask resubmits the tasks of a worker lost mid-run (up to its ``allowed-failures``).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise EngineError("--engine dask needs Dask's distributed scheduler, which is not installed; "
                          "pip install '.[dask]' (or use the default --engine pool)") from None
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(Client(scheduler, timeout=10))
            except OSError as exc:
                raise EngineError(f"--scheduler {scheduler}: cannot connect ({exc}); start one with "
                                  "dask scheduler, or omit --scheduler for a local cluster") from None
        else:
            cluster = stack.enter_context(LocalCluster(
                n_workers=max(1, workers), threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.ERROR))
            client = stack.enter_context(Client(cluster))
        ex = client.get_executor()
        ex.workers = sum(w["nthreads"] for w in client.scheduler_info()["workers"].values()) or 1
        yield ex


def check_scheduler(scheduler: str) -> None:
    """Refuse a ``--scheduler`` that is not an address ``[tcp|tls]://HOST:PORT`` (one line)."""
    from urllib.parse import urlsplit

    parts = urlsplit(scheduler if "://" in scheduler else f"tcp://{scheduler}")
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in ("tcp", "tls") or not parts.hostname or port is None or parts.path:
        raise EngineError(f"--scheduler {scheduler}: expected a scheduler address tcp://HOST:PORT, "
                          "for example tcp://10.0.0.5:8786")


def check_engine(engine: str, scheduler: str | None = None) -> None:
    """Raise :class:`EngineError` (one line naming the option) unless ``engine`` can start:
    a known name, ``scheduler`` only with dask, and Dask's distributed installed for dask."""
    if engine not in ENGINES:
        raise EngineError(f"--engine {engine}: choose from {', '.join(ENGINES)}")
    if scheduler and engine != "dask":
        raise EngineError(f"--scheduler {scheduler}: only with --engine dask")
    if scheduler:
        check_scheduler(scheduler)
    if engine == "dask" and importlib.util.find_spec("distributed") is None:
        raise EngineError("--engine dask needs Dask's distributed scheduler, which is not installed; "
                          "pip install '.[dask]' (or use the default --engine pool)")


def open_executor(engine: str = "pool", workers: int = 1, scheduler: str | None = None,
                  start_method: str = "spawn") -> AbstractContextManager[Executor | None]:
    """The executor of ``engine`` (:data:`ENGINES`) for a ``with`` block: :func:`local_pool`
    of ``workers`` processes, or :func:`dask_executor` (``scheduler`` or a local cluster)."""
    check_engine(engine, scheduler)
    if engine == "dask":
        return dask_executor(scheduler, workers)
    return local_pool(workers, start_method)
