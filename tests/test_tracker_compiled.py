"""The compiled per-blob pass (vision/_compiled.py) gives the reference path's features.

Reference: the numpy/OpenCV pass of tests/_blob_reference.py, run on the same images from the
same tracker state; features must agree within 0.001 px. The kernels that stand in for OpenCV
calls (components, remap, the direct ellipse fit) are also compared with OpenCV directly.
"""

from __future__ import annotations

import cv2
import numpy as np
from _blob_reference import ray_integrals, reference

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.kinematic import gaze_angles
from lvs.plant.sim import HandEyeSim
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS
from lvs.vision import _compiled, centres
from lvs.vision.blob import BlobTracker
from lvs.vision.stereo import StereoTracker

TOL_PX = 1e-3


def _frames(n: int) -> tuple[Geometry, list[tuple]]:
    """The default geometry and n frames of paper-1's start with the arm moving: (left, right,
    truth (2, 4) [px], head_state); truth rows hand, target, columns (X^L, X^R, Y^L, Y^R)."""
    g = Geometry()
    sc = SCENARIOS["paper-1"](g)
    frames = []
    with HandEyeSim(g) as sim:
        sim.reset(sc.start_joints, gaze_angles(g, forward(sc.start_joints, g.Lu, g.Lf), sc.target), sc.target)
        sim.set_joint_velocities([0.0, 0.08, -0.12])
        for _ in range(n):
            sim.step_frame()
            truth = np.array([[*sim.project("left", P), *sim.project("right", P)]
                              for P in (sim.hand_position(), sim.target_position())])[:, [0, 2, 1, 3]]
            hs = (sim.camera_angles(), g.head, g.E)
            frames.append((sim.render("left"), sim.render("right"), truth, hs))
    return g, frames


def _both(tracker: StereoTracker, *args, **kwargs):
    """Features of ``tracker.update`` by the compiled path and, from a copy of the same state,
    by the reference path; the tracker goes on with the compiled result."""
    f_ref = reference(tracker).update(*args, **kwargs)
    return tracker.update(*args, **kwargs), f_ref


def _agree(f, f_ref) -> float:
    np.testing.assert_array_equal(np.isnan(f.I_px), np.isnan(f_ref.I_px))
    np.testing.assert_array_equal(f.partial, f_ref.partial)
    d = np.abs(f.I_px - f_ref.I_px)
    return float(np.nanmax(d)) if np.isfinite(d).any() else 0.0


def _track_both(tr, img):
    """``tr.track(img)`` compiled, and a copy of ``tr`` tracking it on the reference path:
    (compiled blob, reference blob, the reference tracker)."""
    ref = reference(tr)
    b_ref = ref.track(img)
    return tr.track(img), b_ref, ref


def test_compiled_tracker_equals_reference_on_moving_frames():
    g, frames = _frames(12)
    camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    worst = 0.0
    for mode in ("full", "window"):
        tr = StereoTracker(camera, window_factor=1.5)
        for left, right, _, hs in frames:
            if mode == "full" or tr.trackers[("hand", "left")].last is None:
                f, f_ref = _both(tr, left, right, head_state=hs)
            else:
                imgs = {"left": left, "right": right}
                wins = {key: (imgs[key[1]][v0:v0 + h, u0:u0 + w].astype(np.float32), (u0, v0))
                        for key, (u0, v0, w, h) in tr.windows().items()}
                f, f_ref = _both(tr, windows=wins, head_state=hs)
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
        f_ref = original(reference(self), *args, **kwargs)
        f = original(self, *args, **kwargs)
        seen["worst"] = max(seen["worst"], _agree(f, f_ref))
        seen["compared"] += 1
        seen["methods"] |= {b.method for b in f.blobs.values() if b is not None}
        return f

    monkeypatch.setattr(StereoTracker, "update", spy)
    from numba import typeof
    from numba.core.typing.typeof import Purpose

    calls = {"ring_pole": 0, "cone_axis": 0}  # ring_pole: the calls that took the rays (status 1)
    used: dict[str, set] = {name: set() for name in _compiled.SIGNATURES}  # argument types

    def watching(name):
        kernel = getattr(_compiled, name)

        def watched(*a):
            used[name].add(tuple(typeof(x, Purpose.argument) for x in a))  # as numba dispatches
            out = kernel(*a)
            if name in calls:
                calls[name] += name != "ring_pole" or out[0] == 1
            return out
        return watched

    for name in used:
        monkeypatch.setattr(_compiled, name, watching(name))
    g = Geometry()
    spec = EpisodeSpec(geometry=g, scenario=SCENARIOS["paper-1"](g), loop=LoopConfig(max_time_s=12.0))
    m = run_episode(spec).metrics
    assert m["converged"]
    assert seen["compared"] > 50 and {"sphere", "sphere-arcs", "ring-pole"} <= seen["methods"]
    # the occlusion-proof estimators' compiled parts ran in this episode
    assert min(calls.values()) > 10, calls
    assert seen["worst"] < TOL_PX, seen
    # warm_up (when the trackers were built) compiles SIGNATURES: every argument type the
    # episode called a kernel with is among them, so no kernel was first compiled or loaded
    # inside the loop (whatever other tests of this process compiled before)
    for name, types in used.items():
        declared = {tuple(sig) for sig in _compiled.SIGNATURES[name]}
        assert types <= declared, (name, types - declared)


def test_compiled_components_number_as_opencv():
    """Labels, stats and centroids equal cv2.connectedComponentsWithStats (8-connected) on
    random masks: the candidates come in the same order in both paths."""
    rng = np.random.default_rng(3)
    for _ in range(400):
        h, w = rng.integers(1, 40, 2)
        mask = (rng.random((h, w)) < rng.uniform(0.05, 0.7)).astype(np.uint8)
        n, lab, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        n2, lab2, stats2, cents2 = _compiled.components(mask)
        assert n2 == n
        np.testing.assert_array_equal(lab2, lab)
        np.testing.assert_array_equal(stats2[1:], stats[1:])
        np.testing.assert_allclose(cents2[1:], cents[1:], rtol=0, atol=1e-12)


def test_compiled_rays_and_conics_equal_opencv():
    """The rays' samples equal cv2.remap's (float32 rounding), with the same rays kept; the
    direct ellipse fit equals cv2.fitEllipseDirect's (through lvs.vision.centres.fit_conic)."""
    rng = np.random.default_rng(4)
    for _ in range(100):
        h, w = rng.integers(6, 45, 2)
        wts = (rng.random((h, w)) * (rng.random((h, w)) < 0.3)).astype(np.float32)
        foreign = rng.random((h, w)) < 0.03
        c0 = (rng.uniform(1, w + 5), rng.uniform(2, h + 6))
        for f in (None, foreign):
            got = centres._ray_integrals(wts, (3, 4), c0, f, 72, return_profiles=True)
            ref = ray_integrals(wts, (3, 4), c0, f, 72, return_profiles=True)
            np.testing.assert_allclose(got[5], ref[5], rtol=0, atol=1e-6)  # samples
            np.testing.assert_array_equal(got[0], ref[0])  # rays kept
            np.testing.assert_array_equal(got[6], ref[6])  # start inside, leave once
        # OpenCV 4's remap rounds the positions to 1/32 px: the kernel's grid32 samples equal
        # remap's at positions so rounded (exact 1/32 positions: the same in OpenCV 4 and 5)
        _, _, ray_u, ray_v = centres._rays(72, 80)
        cu, cv = np.float32(c0[0] - 3), np.float32(c0[1] - 4)
        ws = _compiled.ray_profiles(wts, np.zeros((0, 0), np.float32), cu, cv, ray_u, ray_v, 0.25, True)[0]
        grid = [(np.rint((r + c) * np.float32(32)) / np.float32(32)).astype(np.float32)
                for r, c in ((ray_u, cu), (ray_v, cv))]
        ref_ws = cv2.remap(wts, *grid, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        np.testing.assert_allclose(ws, ref_ws, rtol=0, atol=1e-6)
    for _ in range(100):
        t = rng.uniform(0, 2 * np.pi, rng.integers(8, 80))
        a, b, ang = rng.uniform(3, 30), rng.uniform(3, 30), rng.uniform(0, np.pi)
        rot = np.array([[np.cos(ang), np.sin(ang)], [-np.sin(ang), np.cos(ang)]])
        P = np.column_stack([a * np.cos(t), b * np.sin(t)]) @ rot + rng.uniform(10, 300, 2)
        P += rng.normal(0, 0.2, P.shape)
        ok, C = _compiled.fit_conic(P, np.ones(len(P), bool))
        assert ok
        C_ref = centres.fit_conic(P)
        centre, centre_ref = (-np.linalg.solve(M[:2, :2], M[:2, 2]) for M in (C, C_ref))
        np.testing.assert_allclose(centre, centre_ref, rtol=0, atol=1e-4)
        np.testing.assert_allclose(C, C_ref, rtol=0, atol=1e-5 * np.abs(C_ref).max())


def test_compiled_blob_tracker_equals_reference_with_grey_rejection():
    """A plain BlobTracker (achromatic=False: the grey-rejection step of both paths) on the
    moving frames with a grey bar, soft-edged, across the right of each marker: same centres."""
    g, frames = _frames(8)
    worst, n = 0.0, 0
    for m, color in enumerate(("hand", "target")):
        tr = BlobTracker(color, image_size=g.resolution)
        for left, _, truth, _ in frames:
            left = left.astype(np.float32)
            u, v = int(round(truth[m, 0])), int(round(truth[m, 2]))
            left[v - 12:v + 12, u + 2:u + 12] = 128.0  # a grey bar over the marker's right part
            left[v - 12:v + 12, u + 1] = 0.5 * left[v - 12:v + 12, u + 1] + 64.0  # its soft edge
            b, b_ref, _ = _track_both(tr, left)
            assert (b.partial, b.bbox) == (b_ref.partial, b_ref.bbox)
            worst = max(worst, abs(b.u - b_ref.u), abs(b.v - b_ref.v))
            n += 1
    assert n == 16 and worst < TOL_PX, worst


def test_compiled_blob_tracker_follows_a_changing_background():
    """The compiled pass keeps the score vectors of the last background it saw: with the
    background estimated (it changes from frame to frame here: white, a grey, a tinted grey)
    and with a background given, the compiled tracker's centres and coverage areas equal the
    reference path's, which computes the vectors afresh every frame."""
    g, frames = _frames(6)
    tints = [(0.0, 0.0, 0.0), (-40.0, -40.0, -40.0), (-60.0, -30.0, -45.0)]
    worst, n = 0.0, 0
    for background in (None, (215.0, 225.0, 210.0)):
        tr = BlobTracker("hand", image_size=g.resolution, background=background)
        for i, (left, _, _, _) in enumerate(frames):
            img = left.astype(np.float32)
            white = img.min(axis=2) > 250.0  # the white background
            img[white] += np.float32(tints[i % 3])
            b, b_ref, ref = _track_both(tr, img)
            assert (b.partial, b.bbox) == (b_ref.partial, b_ref.bbox)
            worst = max(worst, abs(b.u - b_ref.u), abs(b.v - b_ref.v), abs(b.area - b_ref.area),
                        abs(tr.level - ref.level))
            n += 1
    assert n == 12 and worst < TOL_PX, worst
