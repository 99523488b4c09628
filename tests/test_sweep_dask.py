"""lvs sweep --engine dask: the same table as the local pool, a killed worker loses and repeats
nothing, and a clear error when Dask is not installed."""

from __future__ import annotations

import logging
import os
import signal
import sys

import pytest

from lvs.studies.runner import EngineError, dask_executor
from lvs.studies.sweep import TIMING_COLUMNS, load_table, run_sweep


def _table(path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in load_table(path)]


def test_dask_not_installed_is_one_clear_error_before_any_work(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(EngineError, match=r"^--engine dask needs .*pip install '\.\[dask\]'"):
        with dask_executor():
            pass
    with pytest.raises(EngineError, match=r"^--engine dask needs "):
        run_sweep(tmp_path / "sw", episodes=1, engine="dask")
    assert not (tmp_path / "sw").exists()
    with pytest.raises(EngineError, match=r"^--scheduler tcp://x:1: only with --engine dask"):
        run_sweep(tmp_path / "sw", episodes=1, scheduler="tcp://x:1")


@pytest.mark.slow
def test_local_dask_cluster_gives_the_pool_table(tmp_path):
    pytest.importorskip("distributed")
    kw = dict(episodes=3, seed=4, vary=["pair", "law", "noise"], max_time_s=0.3, workers=2)
    run_sweep(tmp_path / "pool", **kw)
    s = run_sweep(tmp_path / "dask", engine="dask", **kw)
    assert s["episodes_run"] == 3
    assert _table(tmp_path / "dask" / "episodes.csv") == _table(tmp_path / "pool" / "episodes.csv")


@pytest.mark.slow
def test_a_killed_worker_loses_nothing_and_repeats_nothing(tmp_path):
    distributed = pytest.importorskip("distributed")
    kw = dict(episodes=5, seed=6, vary=["pair", "noise"], max_time_s=0.6)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=logging.CRITICAL) as cluster, \
            distributed.Client(cluster) as client:
        pids = client.run(os.getpid)
        killed = []

        def kill_one(done, total, row):  # after the first result, kill a worker mid-campaign
            if not killed:
                pid = next(iter(pids.values()))
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        run_sweep(tmp_path / "dask", engine="dask", scheduler=cluster.scheduler_address, batch=1,
                  progress=kill_one, **kw)
        assert killed and set(client.run(os.getpid).values()) != set(pids.values()), \
            "the worker should have been killed and restarted by its nanny"
    rows = load_table(tmp_path / "dask" / "episodes.csv")
    assert sorted(int(r["episode"]) for r in rows) == [0, 1, 2, 3, 4]  # each once
    assert all(r["error"] == "" for r in rows)
    run_sweep(tmp_path / "here", workers=1, **kw)
    assert _table(tmp_path / "dask" / "episodes.csv") == _table(tmp_path / "here" / "episodes.csv")
