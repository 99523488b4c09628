"""The stereo tracker on frames the PyBullet plant renders, against the simulator's projections."""

import numpy as np
import pytest

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.kinematic import gaze_angles
from lvs.plant.sim import HandEyeSim
from lvs.runtime.perception import StereoPerception
from lvs.runtime.readout import FullFrames, Windows
from lvs.vision.stereo import StereoTracker

G = Geometry()
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)


@pytest.fixture(scope="module")
def sim():
    with HandEyeSim(G) as s:
        yield s


def _poses(n, seed=0):
    """Joints over the paper's region; the target either at the hand (converged: the hand in
    the ring's hole, the overlap of the issue) or 40-60 mm away in 3-D (apart in the images)."""
    rng = np.random.default_rng(seed)
    j = np.radians(np.c_[np.zeros(n), rng.uniform(20, 60, n), rng.uniform(60, 100, n)])
    d = rng.normal(0, 1, (n, 3))
    d *= rng.uniform(0.04, 0.06, (n, 1)) / np.linalg.norm(d, axis=1, keepdims=True)
    d[: n // 3] = 0.0
    return j, d


def _errors(sim, readout, j, offsets, head_state=True):
    err = []
    for jk, dk in zip(j, offsets, strict=True):
        hand = forward(jk, G.Lu, G.Lf)
        sim.reset(jk, camera_angles=gaze_angles(G, hand, hand + dk), target=hand + dk)
        eyes = StereoPerception(readout, StereoTracker(CAM, window_factor=2.0))
        state = (sim.camera_angles(), G.head, G.E) if head_state else None
        for _ in range(2):  # acquire on the full frame, then track in the readout's mode
            f = eyes.tracker.update(**readout.capture(sim, eyes.tracker), head_state=state)
        truth = [np.r_[sim.project("left", P), sim.project("right", P)][[0, 2, 1, 3]]
                 for P in (sim.hand_position(), sim.target_position())]
        err.append(np.abs(f.I_px - np.array(truth)))
    return np.array(err)


def test_supersampled_windows_within_0_03_px_apart_and_at_convergence(sim):
    j, d = _poses(12)
    e = _errors(sim, Windows(k=8), j, d)
    assert np.all(np.isfinite(e)), "a marker was not measured"
    assert e.max() < 0.03, e.max()


def test_plain_full_frames_within_0_3_px_apart_and_at_convergence(sim):
    j, d = _poses(12, seed=1)
    e = _errors(sim, FullFrames(), j, d)
    assert np.all(np.isfinite(e))
    assert e.max() < 0.3, e.max()
