"""The compiled per-blob pass (vision/_compiled.py) gives the reference path's features.

Reference: the numpy/OpenCV path of vision/blob.py (``blob.COMPILED = False``), run on the
same images from the same tracker state; features must agree within 0.001 px.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

pytest.importorskip("numba")

from plant.geometry import Geometry  # noqa: E402
from plant.kinematics import forward  # noqa: E402
from plant.sim import HandEyeSim  # noqa: E402
from servo.bench import _tracker_frames  # noqa: E402
from servo.episode import EpisodeSpec, run_episode  # noqa: E402
from servo.kinematic import gaze_angles  # noqa: E402
from servo.loop import LoopConfig  # noqa: E402
from servo.scenarios import SCENARIOS  # noqa: E402
from vision import blob  # noqa: E402
from vision.camera import CameraParameters  # noqa: E402
from vision.stereo import StereoTracker  # noqa: E402

TOL_PX = 1e-3


def _both(monkeypatch, tracker: StereoTracker, *args, **kwargs):
    """Features of ``tracker.update`` by the compiled path and, from a copy of the same state,
    by the reference path; the tracker goes on with the compiled result."""
    ref = copy.deepcopy(tracker)
    monkeypatch.setattr(blob, "COMPILED", False)
    f_ref = ref.update(*args, **kwargs)
    monkeypatch.setattr(blob, "COMPILED", True)
    f = tracker.update(*args, **kwargs)
    return f, f_ref


def _agree(f, f_ref) -> float:
    np.testing.assert_array_equal(np.isnan(f.I_px), np.isnan(f_ref.I_px))
    np.testing.assert_array_equal(f.partial, f_ref.partial)
    d = np.abs(f.I_px - f_ref.I_px)
    return float(np.nanmax(d)) if np.isfinite(d).any() else 0.0


def test_compiled_tracker_equals_reference_on_the_bench_frames(monkeypatch):
    g = Geometry()
    sc = SCENARIOS["paper-1"](g)
    camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    with HandEyeSim(g) as sim:
        sim.reset(sc.start_joints, gaze_angles(g, forward(sc.start_joints, g.Lu, g.Lf), sc.target), sc.target)
        frames = _tracker_frames(sim, 12)
    worst = 0.0
    for mode in ("full", "window"):
        tr = StereoTracker(camera, window_factor=1.5)
        for left, right, _, hs in frames:
            if mode == "full" or tr.trackers[("hand", "left")].last is None:
                f, f_ref = _both(monkeypatch, tr, left, right, head_state=hs)
            else:
                imgs = {"left": left, "right": right}
                wins = {key: (imgs[key[1]][v0:v0 + h, u0:u0 + w].astype(np.float32), (u0, v0))
                        for key, (u0, v0, w, h) in tr.windows().items()}
                f, f_ref = _both(monkeypatch, tr, windows=wins, head_state=hs)
            assert np.isfinite(f.I_px).all()
            worst = max(worst, _agree(f, f_ref))
    assert worst < TOL_PX, worst


def test_compiled_tracker_equals_reference_over_a_paper1_episode(monkeypatch):
    """Every 3rd period of paper-1 (supersampled windows, the transit with the forearm over
    the ring, and convergence): both paths from the same state."""
    original = StereoTracker.update
    seen = {"n": 0, "compared": 0, "worst": 0.0, "methods": set()}

    def spy(self, *args, **kwargs):
        seen["n"] += 1
        if seen["n"] % 3:
            return original(self, *args, **kwargs)
        ref = copy.deepcopy(self)
        monkeypatch.setattr(blob, "COMPILED", False)
        f_ref = original(ref, *args, **kwargs)
        monkeypatch.setattr(blob, "COMPILED", True)
        f = original(self, *args, **kwargs)
        seen["worst"] = max(seen["worst"], _agree(f, f_ref))
        seen["compared"] += 1
        seen["methods"] |= {b.method for b in f.blobs.values() if b is not None}
        return f

    monkeypatch.setattr(StereoTracker, "update", spy)
    g = Geometry()
    spec = EpisodeSpec(geometry=g, scenario=SCENARIOS["paper-1"](g), loop=LoopConfig(max_time_s=10.0))
    m = run_episode(spec).metrics
    assert m["converged"]
    assert seen["compared"] > 50 and {"sphere", "ring-pole"} <= seen["methods"]
    assert seen["worst"] < TOL_PX, seen
