"""Interruptions end well: Ctrl-C at random moments of ``lvs record`` and ``lvs servo`` (compiled
code included) returns 130 and leaves only readable files marked complete or partial; two runs
on one ``--out`` cannot both write it.

The 40 interruptions run in one driver process that calls :func:`lvs.cli.main` again and again
(the import and compile cost once, not 40 times); the test sends SIGINT to it at moments drawn
from a seeded schedule, as fractions of an uninterrupted run's wall time measured first.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

DRIVER = r"""
import contextlib, io, json, sys, time
from lvs import cli
talk = sys.stdout
for line in sys.stdin:
    argv = json.loads(line)
    print("go", file=talk, flush=True)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli.main(argv)
    except KeyboardInterrupt:  # landed outside main's boundary: a failure of the test's timing
        rc = "outside"
    print("rc", rc, time.perf_counter() - t0, file=talk, flush=True)
"""


def _env():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("LVS_DEBUG", None)
    return env


class Driver:
    def __init__(self):
        self.p = subprocess.Popen([sys.executable, "-c", DRIVER], cwd=ROOT, env=_env(), text=True,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL)

    def start(self, argv):
        self.p.stdin.write(json.dumps([str(a) for a in argv]) + "\n")
        self.p.stdin.flush()
        assert self.p.stdout.readline().split() == ["go"]

    def result(self):
        _, rc, wall = self.p.stdout.readline().split()
        return rc, float(wall)

    def close(self):
        self.p.stdin.close()
        self.p.wait(60)


def _check_left(files: list[Path]) -> list[str]:
    """Every file left is readable and marked: run logs by meta["complete"], metrics.json by
    "complete"; no temporary file and no lock is left."""
    from lvs.runtime.log import load_log

    marks = []
    for f in files:
        assert ".tmp" not in f.name and not f.name.endswith(".lock"), f
        if f.suffix == ".npz":
            marks.append("complete" if load_log(str(f)).meta["complete"] else "partial")
        elif f.name == "metrics.json":
            assert json.loads(f.read_text())["complete"] is True
    return marks


def _interrupt_many(tmp_path: Path, name: str, argv_of, n: int, seed: int):
    """Interrupt ``n`` runs of ``argv_of(out, longer)`` at seeded moments within the wall time of
    the run ``argv_of(out, False)``; the interrupted runs are ``longer`` ones, so that none ends
    before its signal on a machine whose speed changes under load."""
    d = Driver()
    try:
        for warm in ("import", "warm"):  # imports and compiling first, then one run measured
            d.start(argv_of(tmp_path / f"{name}-{warm}", False))
            rc, wall = d.result()
            assert rc in ("0", "1"), rc
            assert _check_left(sorted((tmp_path / f"{name}-{warm}").rglob("*"))) == ["complete"]
        rng = np.random.default_rng(seed)
        marks = []
        for k, frac in enumerate(rng.uniform(0.0, 1.0, n)):
            out = tmp_path / f"{name}-{k}"
            d.start(argv_of(out, True))
            time.sleep(frac * wall)
            d.p.send_signal(signal.SIGINT)
            rc, _ = d.result()
            assert rc == "130", (k, frac, rc)
            marks += _check_left(sorted(out.rglob("*")) if out.exists() else [])
        return marks
    finally:
        d.close()


@pytest.mark.slow
def test_twenty_sigints_of_record_and_twenty_of_servo_exit_130_with_files_marked(tmp_path):
    def record(out, longer):
        out.mkdir()
        return ["record", "--out", out / "explore.npz", "--samples", 200 if longer else 30, "--quiet"]

    def servo(out, longer):  # a gain too small to converge: to the timeout, every period tracked
        return ["servo", "--out", out, "--max-time", 60 if longer else 8, "--gain", "0.001"]

    marks = _interrupt_many(tmp_path, "record", record, 20, seed=27)
    marks += _interrupt_many(tmp_path, "servo", servo, 20, seed=28)
    assert set(marks) <= {"partial"}  # an interrupted run never claims to be complete
    assert len(marks) >= 20  # most interruptions land after the first frame was written


@pytest.mark.slow
def test_two_servo_runs_on_one_out(tmp_path):
    out = tmp_path / "D"
    args = [sys.executable, "-m", "lvs.cli", "servo", "--out", str(out), "--max-time", "4",
            "--tol-px", "1e-4"]
    first = subprocess.Popen(args, cwd=ROOT, env=_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ".lvs.lock").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run([*args[:-4], "--max-time", "2"], cwd=ROOT, env=_env(),
                            capture_output=True, text=True, timeout=120)
    first.communicate(timeout=300)
    assert first.returncode in (0, 1)
    lines = second.stderr.strip().splitlines()
    assert second.returncode == 2 and len(lines) == 1 and "--out" in lines[0] and "in use" in lines[0]
    m = json.loads((out / "metrics.json").read_text())  # the first run's, whole
    assert m["complete"] and m["sim_time_s"] == pytest.approx(4.0, abs=0.05)
    from lvs.runtime.log import load_log
    log = load_log(str(out / "run.npz"))
    assert log.meta["complete"] and len(log) == m["steps"]
    assert not (out / ".lvs.lock").exists()


def test_a_dead_run_leaves_no_lock_that_blocks(tmp_path):
    out = tmp_path / "D"
    code = ("import os, sys; from lvs.options import owned_out\n"
            f"with owned_out('--out', {str(out)!r}):\n    print('held', flush=True); os.kill(os.getpid(), 9)")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True)
    assert p.stdout.strip() == "held" and p.returncode == -9
    assert (out / ".lvs.lock").exists()  # the file stays, but not the lock: the next run owns it
    from lvs.options import OutputBusyError, owned_out
    with owned_out("--out", out):
        code = f"from lvs.options import owned_out\nwith owned_out('--out', {str(out)!r}): pass"
        q = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True,
                           text=True)
        assert q.returncode != 0 and "OutputBusyError" in q.stderr
    assert not (out / ".lvs.lock").exists()
    assert OutputBusyError.__mro__[1] is ValueError


def test_an_interrupt_reported_through_compiled_code_exits_130(monkeypatch, capsys):
    """CPython turns the KeyboardInterrupt a signal handler raised while a numba function ran
    into the cause of a SystemError ("returned a result with an exception set"); it is the same
    Ctrl-C and ends the same way."""
    from lvs import cli
    from lvs.commands import analyze

    def compiled(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher(track_blob) returned a result with an exception set") from exc

    monkeypatch.setattr(analyze, "run", compiled)
    monkeypatch.delenv("LVS_DEBUG", raising=False)
    assert cli.main(["analyze", "geometry"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted" in err[0]
