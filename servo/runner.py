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

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import AbstractContextManager, nullcontext
from typing import Any, TypeVar

__all__ = ["local_pool", "run_each"]

T = TypeVar("T")


def local_pool(workers: int, start_method: str = "spawn") -> AbstractContextManager[Executor | None]:
    """A process pool of ``workers`` processes to use in a ``with`` block; for ``workers <= 1``
    the block gets None (run in this process).

    ``spawn`` (the default) starts each worker in a fresh interpreter, so no PyBullet state
    is ever forked; a script using it needs the usual ``if __name__ == "__main__":`` guard.
    """
    if workers <= 1:
        return nullcontext(None)
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(start_method))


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
