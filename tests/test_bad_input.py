"""Bad input everywhere: every case of benchmarks/bad_inputs.py run through the ``lvs``
command line in a subprocess must answer with exactly one line on stderr naming the
problem, no traceback, and a non-zero exit status; and nothing is lost when a recording is
killed part-way."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks.bad_inputs import CASES, ROOT, clean, make_fixtures, run_all, snapshot


@pytest.fixture(scope="module")
def answers(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    make_fixtures(d)
    before = snapshot(d)
    results = run_all(d, workers=2)
    return results, sorted(k for k, v in snapshot(d).items() if before.get(k) != v)


def test_at_least_two_hundred_cases_across_every_subcommand():
    assert len(CASES) >= 200
    assert {c[0] for c in CASES} >= {"lvs", "servo", "record", "calibrate", "track", "analyze", "learn",
                                     "replay", "calibrate-camera", "sweep", "experiment", "bench"}


@pytest.mark.slow
def test_every_bad_input_gets_one_clear_line(answers):
    results, left = answers
    assert left == []  # nothing half-written: no case wrote or changed a file
    for command, args, word, rc, err in results:
        lines = err.strip().splitlines()
        assert clean((command, args, word, rc, err)), (args, rc, err)
        assert len(lines) == 1 and "Traceback" not in err, (args, err)
        assert word.lower() in lines[0].lower(), (args, lines[0], word)
        assert "internal error" not in lines[0], (args, lines[0])
        prefix = "lvs" if command == "lvs" else f"lvs {command}"
        assert lines[0].startswith(prefix), (args, lines[0])


def test_internal_errors_are_one_line_and_distinguishable(monkeypatch, capsys):
    from lvs import cli
    from lvs.commands import analyze

    def broken(args):
        raise KeyError("a bug")

    monkeypatch.setattr(analyze, "run", broken)
    monkeypatch.delenv("LVS_DEBUG", raising=False)
    assert cli.main(["analyze", "geometry"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error (KeyError" in err[0] and "LVS_DEBUG=1" in err[0]
    monkeypatch.setenv("LVS_DEBUG", "1")
    with pytest.raises(KeyError):
        cli.main(["analyze", "geometry"])


def _lvs(*args, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("LVS_DEBUG", None)
    return subprocess.Popen([sys.executable, "-m", "lvs.cli", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.slow
def test_a_killed_recording_leaves_a_log_that_calibrate_reads(tmp_path: Path):
    log = tmp_path / "explore.npz"
    rec = _lvs("record", "--out", log, "--samples", "400", "--quiet")
    from lvs.runtime.log import load_log

    deadline = time.monotonic() + 90
    # kill once a periodic rewrite (about once a second) holds a motion calibrate can fit: 20
    # frames and 2 deg of j1 and j2 (what the log holds, not how long it took on a busy machine)
    while time.monotonic() < deadline and rec.poll() is None:
        time.sleep(0.3)
        try:
            j = load_log(str(log)).joints
        except (OSError, ValueError):  # not written yet (LogError is a ValueError)
            continue
        if len(j) >= 20 and np.all(np.degrees(np.ptp(j[:, 1:], axis=0)) >= 2.0):
            break
    assert rec.poll() is None, "the recording finished before it could be killed; use more samples"
    rec.send_signal(signal.SIGKILL)
    rec.wait()
    assert rec.returncode == -signal.SIGKILL
    assert not list(tmp_path.glob("*.tmp*")) or log.exists()
    # killed this early the log covers little of the region: calibrate refuses that unless forced
    cal = _lvs("calibrate", log, "--out", tmp_path / "MAP.json", "--force")
    out, err = cal.communicate(timeout=60)
    assert cal.returncode == 0, err
    assert "frames used" in out and (tmp_path / "MAP.json").exists()
    from lvs.calibration.maps import load_map

    assert len(load_log(str(log))) >= 20
    assert load_map(str(tmp_path / "MAP.json")).samples >= 20


@pytest.mark.slow
def test_a_recording_killed_at_once_leaves_nothing_or_a_readable_log(tmp_path: Path):
    log = tmp_path / "early.npz"
    rec = _lvs("record", "--out", log, "--samples", "50", "--quiet")
    time.sleep(0.8)
    rec.send_signal(signal.SIGKILL)
    rec.wait()
    # killed this early the log covers little of the region: calibrate refuses that unless forced
    cal = _lvs("calibrate", log, "--out", tmp_path / "MAP.json", "--force")
    _, err = cal.communicate(timeout=60)
    lines = err.strip().splitlines()
    assert cal.returncode != 0 and len(lines) == 1 and "Traceback" not in err
    assert ("no such file" in lines[0] or "frames" in lines[0]), lines[0]
