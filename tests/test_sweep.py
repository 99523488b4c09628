"""lvs sweep: per-episode seeds, reproducible tables, a killed sweep resumed."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.servo.scenarios import check_in_view
from lvs.studies.sweep import (
    COLUMNS,
    TIMING_COLUMNS,
    SweepError,
    episode_params,
    load_table,
    run_sweep,
    summarise,
)

ROOT = Path(__file__).resolve().parents[1]


def _table(path: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in load_table(path)]


def test_episode_params_depend_on_seed_and_id_only_and_are_in_view():
    g = Geometry()
    a = [episode_params(i, 7, ["pair", "law", "noise"], g) for i in range(6)]
    b = [episode_params(i, 7, ["pair", "law", "noise"], g) for i in reversed(range(6))][::-1]
    for pa, pb in zip(a, b, strict=True):
        assert pa["seed"] == pb["seed"] and pa["law"] == pb["law"]
        np.testing.assert_array_equal(pa["scenario"].target, pb["scenario"].target)
        sc = pa["scenario"]
        check_in_view(g, sc)  # raises if out of view
        j = np.degrees(sc.start_joints)
        assert j[0] == 0 and 20 <= j[1] <= 60 and 60 <= j[2] <= 100
        assert np.linalg.norm(forward(sc.start_joints, g.Lu, g.Lf) - sc.target) >= 0.03
    assert len({p["seed"] for p in a}) == 6
    assert episode_params(0, 8, ["pair"], g)["seed"] != a[0]["seed"]


@pytest.mark.slow
def test_same_seed_same_table_whatever_the_workers(tmp_path):
    kw = dict(episodes=3, seed=3, vary=["pair", "noise"], max_time_s=0.3)
    run_sweep(tmp_path / "one", workers=1, **kw)
    s = run_sweep(tmp_path / "two", workers=2, **kw)
    t1, t2 = _table(tmp_path / "one" / "episodes.csv"), _table(tmp_path / "two" / "episodes.csv")
    assert [r["episode"] for r in t1] == ["0", "1", "2"]
    assert t1 == t2
    assert s["all"]["episodes"] == 3
    for name in ("success_rate.png", "final_error.png", "time_to_converge.png", "summary.json"):
        assert (tmp_path / "two" / name).exists()
    with pytest.raises(SweepError, match="^--seed differs"):
        run_sweep(tmp_path / "one", workers=1, **{**kw, "seed": 4})


@pytest.mark.slow
def test_killed_sweep_resumes_without_losing_or_repeating_episodes(tmp_path):
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "lvs.cli", "sweep", "--out", str(out), "--episodes", "5",
           "--workers", "1", "--max-time", "0.3", "--seed", "5", "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    table = out / "episodes.csv"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60 and len(load_table(table) if table.exists() else []) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = load_table(table)
    assert 2 <= len(before) < 5, "the sweep should have been killed part-way"
    with open(table, "a") as fh:  # a row cut by the kill
        fh.write("9,123,lv")
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    after = load_table(table)
    assert [int(x["episode"]) for x in after] == [0, 1, 2, 3, 4]
    old = {x["episode"]: x for x in before}
    for x in after:  # the rows finished before the kill are kept as they were
        if x["episode"] in old:
            assert x == old[x["episode"]]
    with open(table, newline="") as fh:
        assert tuple(next(csv.reader(fh))) == COLUMNS


def test_a_camera_turn_episode_runs(tmp_path):
    # EpisodeSpec.describe() needs CameraTurn.describe(); --vary camera_turn exercises it
    s = run_sweep(tmp_path / "t", episodes=1, workers=1, seed=1, vary=["camera_turn"], max_time_s=0.2)
    row = load_table(tmp_path / "t" / "episodes.csv")[0]
    assert row["error"] == "" and float(row["camera_turn_amp_deg"]) > 0
    assert s["all"]["episodes"] == 1


def test_faults_go_to_servo_faults_and_stop_the_episode(tmp_path):
    # a 30-frame occlusion of the hand cannot be bridged: the episode stops safely
    spec = "occlusion:marker=hand,start=0.1,frames=30"
    run_sweep(tmp_path / "f", episodes=1, workers=1, faults=[spec], max_time_s=2.0)
    row = load_table(tmp_path / "f" / "episodes.csv")[0]
    assert row["faults"] == spec and row["stop_reason"] == "feature_lost"
    assert int(row["steps"]) < 30


def test_summary_plots_of_a_sweep_without_success_and_of_one_without_results(tmp_path):
    from lvs.studies.sweep_plots import plot_summary

    def row(i, **kw):
        return {**dict.fromkeys(COLUMNS, ""), "episode": str(i), "law": "lvs", "converged": "0", **kw}
    failed = [row(0, stop_reason="timeout", final_error_mm="2.5", sim_time_s="20"),
              row(1, stop_reason="feature_lost", final_error_mm="40", sim_time_s="1.2")]
    errors = [row(0, stop_reason="error", error="boom")]
    for name, rows in (("failed", failed), ("errors", errors)):
        (tmp_path / name).mkdir()
        paths = plot_summary(rows, tmp_path / name)
        assert [p.name for p in paths] == ["success_rate.png", "final_error.png", "time_to_converge.png"]
        assert all(p.stat().st_size > 5000 for p in paths)
    s = summarise(failed)["all"]
    assert s["success_rate"] == 0 and s["stop_reasons"] == {"timeout": 1, "feature_lost": 1}
