"""lvs.studies.runner: results stream back as they finish, from any Executor, the same whatever runs them."""

from __future__ import annotations

import threading
from concurrent.futures import Executor, Future, ThreadPoolExecutor

import pytest

from lvs.studies.runner import local_pool, run_each
from lvs.studies.sweep import TIMING_COLUMNS, load_table, run_sweep


def _first_waits_for_the_caller(task: int, released: threading.Event) -> tuple[int, bool]:
    return task, released.wait(10) if task == 0 else True


def test_results_come_back_in_the_order_they_finish():
    # task 0 finishes only once the caller has task 1's result: a runner that yielded in
    # submission order would hand back task 0 first, unreleased, after its 10 s wait
    released = threading.Event()
    with ThreadPoolExecutor(2) as ex:
        it = run_each(_first_waits_for_the_caller, [0, 1], released, executor=ex)
        first = next(it)
        released.set()
        assert [first, next(it)] == [(1, (1, True)), (0, (0, True))]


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
