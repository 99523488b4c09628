"""A SIGKILLed ``lvs sweep`` leaves no process behind (its pool workers and multiprocessing's
resource tracker die with it), and the rerun of the same command runs only what is missing:
no finished episode again, every failed one again."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (/proc, Linux)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _descendants(pid: int) -> set[int]:
    parent = {}
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                parent[int(p.name)] = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    out, todo = set(), [pid]
    while todo:
        q = todo.pop()
        kids = {c for c, pp in parent.items() if pp == q}
        out |= kids
        todo += list(kids)
    return out


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_sigkill_of_a_sweep_leaves_no_process_and_the_rerun_completes(tmp_path):
    out = tmp_path / "sw"
    argv = [sys.executable, "-m", "lvs.cli", "sweep", "--out", str(out), "--episodes", "6",
            "--workers", "2", "--batch", "1", "--max-time", "2"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 180
    kids: set[int] = set()
    while time.monotonic() < deadline:  # until two rows are in and the pool is up
        kids |= _descendants(p.pid)
        table = out / "episodes.csv"
        if len(kids) >= 3 and table.exists() and len(_rows(table)) >= 2:
            break
        time.sleep(0.1)
    kids |= _descendants(p.pid)
    assert p.poll() is None and len(kids) >= 3, kids  # two workers and the resource tracker
    p.send_signal(signal.SIGKILL)
    p.wait()
    time.sleep(5.0)
    left = {k for k in kids if _alive(k)}
    for k in left:  # do not leave them to the next test either
        os.kill(k, signal.SIGKILL)
    assert not left, f"{len(left)} of {len(kids)} child processes alive 5 s after the SIGKILL"

    before = [r for r in _rows(out / "episodes.csv") if r["episode"].isdigit()]
    assert 2 <= len(before) < 6
    finished, failed = before[0], dict(before[1])
    failed.update(stop_reason="error", error="a failure of the first run", converged="0")
    with open(out / "episodes.csv", "w", newline="") as fh:  # one finished row, one failed row
        w = csv.DictWriter(fh, list(finished))
        w.writeheader()
        w.writerows([finished, failed])
    rerun = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-500:]
    assert "(5 run now" in rerun.stdout  # every episode but the finished one, the failed one too
    after = {r["episode"]: r for r in _rows(out / "episodes.csv")}
    assert sorted(after, key=int) == [str(i) for i in range(6)]
    assert after[finished["episode"]] == finished  # not run again: its timing is the first run's
    assert after[failed["episode"]]["stop_reason"] != "error"
