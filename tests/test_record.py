"""lvs record end to end on the PyBullet plant: what is logged is what the tracker saw."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lvs.calibration.fit import calibrate
from lvs.calibration.record import RecordSpec, record
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.runtime.log import load_log

G = Geometry()


def test_short_recording_tracks_the_hand_to_its_true_projection(tmp_path):
    path = str(tmp_path / "rec.npz")
    small = np.radians([[0.0, 0.0], [30.0, 40.0], [70.0, 80.0]])  # a corner of the paper's region
    n = record(RecordSpec(G, samples=5, region=small, cameras="saccade", segment=2,
                          log_camera_angles=False, seed=3), path)
    log = load_log(path)
    assert len(log) == n > 30
    assert log.hand_valid.mean() > 0.95
    ok = log.hand_valid
    # the tracker against the simulator's exact projection of the hand
    assert np.max(np.abs(log.hand_raw[ok] - log.truth_hand_px[ok])) < 0.3
    assert np.allclose(log.truth_hand, forward(log.truth_joints, G.Lu, G.Lf), atol=1e-6)
    assert np.isnan(log.camera_angles).all() and not log.target_valid.any()
    # two saccades: frames flagged while the cameras turn, and the cameras did turn
    assert log.cameras_moving.any()
    assert np.ptp(log.truth_camera_angles[:, 0]) > 1e-3
    assert log.meta["extra"]["camera_angles_logged"] is False


def test_a_recording_through_the_realistic_camera_stays_on_the_true_projection(tmp_path):
    """The imaging model reaches record's captures: the same motions give other centres (sensor
    noise, blur), still within a fraction of a pixel of the simulator's exact projection (the
    lens kept pinhole so the projection is the truth), and the log says which camera it had."""
    from lvs.model.imaging import REALISTIC

    small = np.radians([[0.0, 0.0], [30.0, 40.0], [70.0, 80.0]])
    logs = []
    for name, imaging in (("ideal", None), ("real", REALISTIC.with_overrides(["kud=0"]))):
        path = str(tmp_path / f"{name}.npz")
        record(RecordSpec(G, samples=4, region=small, seed=3, imaging=imaging), path)
        logs.append(load_log(path))
    ideal, real = logs
    ok = ideal.hand_valid & real.hand_valid
    assert ok.mean() > 0.95
    assert np.median(np.abs(real.hand_raw[ok] - ideal.hand_raw[ok])) > 0.005  # the noise is there
    assert np.max(np.abs(real.hand_raw[ok] - real.truth_hand_px[ok])) < 0.6
    assert real.meta["extra"]["imaging"]["noise"] is True and ideal.meta["extra"]["imaging"] is None


@pytest.mark.slow
def test_killed_recording_leaves_a_log_that_calibrates(tmp_path):
    path = str(tmp_path / "killed.npz")
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    p = subprocess.Popen([sys.executable, "-m", "lvs.cli", "record", "--out", path, "--quiet",
                          "--motion", "random", "--samples", "400"], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait for a log with a few hundred frames
            time.sleep(0.5)
            if os.path.exists(path):
                try:
                    if len(load_log(path)) > 150:
                        break
                except ValueError:
                    pass
        p.send_signal(signal.SIGKILL)
    finally:
        p.wait()
    assert p.returncode == -signal.SIGKILL
    log = load_log(path)
    assert len(log) > 150
    m = calibrate(log, "absolute")
    assert m.samples > 140 and np.isfinite(m.R).all()
