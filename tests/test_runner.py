"""servo.runner: results stream back as they finish, from any Executor, the same whatever runs them."""

from __future__ import annotations

import threading
from concurrent.futures import Executor, Future, ThreadPoolExecutor

import pytest

from servo.runner import local_pool, run_each
from servo.sweep import TIMING_COLUMNS, load_table, run_sweep


def _wait_for_the_last(task: int, last_done: threading.Event) -> int:
    if task == 0:
        assert last_done.wait(10), "task 1 never ran"
    else:
        last_done.set()
    return task * 10


def test_results_come_back_in_the_order_they_finish():
    # task 0 cannot finish before task 1 has: a runner that waited in submission order would hang
    with ThreadPoolExecutor(2) as ex:
        got = list(run_each(_wait_for_the_last, [0, 1], threading.Event(), executor=ex))
    assert got == [(1, 10), (0, 0)]


def _fail_on_two(task: int) -> int:
    if task == 2:
        raise ValueError("task 2")
    return task


def test_in_process_runs_in_order_and_a_task_error_reaches_the_caller():
    it = run_each(_fail_on_two, [0, 1, 2, 3])
    assert next(it) == (0, 0) and next(it) == (1, 1)
    with pytest.raises(ValueError, match="task 2"):
        next(it)
    with local_pool(1) as pool:
        assert pool is None


class _Backwards(Executor):
    """No process pool: holds the first ``n`` tasks, then runs them last-submitted first."""

    def __init__(self, n: int) -> None:
        self.n, self.held = n, []

    def submit(self, fn, /, *args, **kwargs) -> Future:
        f: Future = Future()
        self.held.append((f, fn, args))
        if len(self.held) == self.n:
            for g, fn_, args_ in reversed(self.held):
                g.set_result(fn_(*args_))
        return f


def test_a_sweep_on_another_executor_writes_the_same_table(tmp_path):
    kw = dict(episodes=2, seed=3, vary=["pair", "noise"], max_time_s=0.3)
    run_sweep(tmp_path / "here", workers=1, **kw)
    run_sweep(tmp_path / "there", executor=_Backwards(2), **kw)
    here, there = ([{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                    for r in load_table(tmp_path / d / "episodes.csv")] for d in ("here", "there"))
    assert [r["episode"] for r in here] == ["0", "1"]
    assert here == there
