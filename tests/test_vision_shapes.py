"""Sphere and ring centres under perspective, and the stereo tracker (synthetic 3-D truth)."""

import numpy as np
import pytest

from lvs.model.binocular import angles_from_binocular, binocular_from_point
from lvs.model.camera import CameraParameters, stereo_poses
from lvs.vision import synthetic as syn
from lvs.vision.blob import BlobTracker
from lvs.vision.centres import ring_normal_in_camera
from lvs.vision.stereo import StereoTracker

CAM = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))
HEAD = np.array([-0.2, -0.2, 0.0])
E = 0.035


def _scene(rng, markers_at, spread=0.3):
    """Cameras fixating near P (not exactly: up to ``spread`` rad off), and the poses."""
    P = HEAD + np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.2), rng.uniform(0.3, 0.5)])
    alpha = angles_from_binocular(binocular_from_point(P, HEAD, E))
    alpha = alpha + rng.uniform(-spread, spread, 3) * [1, 1, 0.6]
    return P, alpha, stereo_poses(alpha, HEAD, E)


def test_sphere_centre_from_cone_axis_beats_centroid():
    rng = np.random.default_rng(10)
    e_cent, e_cone = [], []
    for _ in range(12):
        P, _, (Ml, Mr) = _scene(rng, None)
        sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Sphere(P, rng.uniform(0.008, 0.02))])
        for eye, img in enumerate((sc.left, sc.right)):
            b = BlobTracker("hand", shape="sphere", camera=CAM).track(img)
            assert b.method == "sphere"
            e_cent.append(np.array(b.centroid) - sc.truth[0][eye])
            e_cone.append(b.center - sc.truth[0][eye])
    rms = lambda e: float(np.sqrt((np.array(e) ** 2).sum(axis=1).mean()))  # noqa: E731
    assert rms(e_cone) < 0.005
    assert rms(e_cent) > 5 * rms(e_cone)


def _ring_case(rng, sector=False):
    P, alpha, (Ml, Mr) = _scene(rng, None)
    sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Ring(P, 0.02, rng.uniform(0.003, 0.004))], head=HEAD)
    out = []
    for eye, (img, M) in enumerate(((sc.left, Ml), (sc.right, Mr))):
        truth = sc.truth[0][eye]
        if sector:  # a thin forearm (3 px wide) across one sector of the ring
            ang = rng.uniform(0, 2 * np.pi)
            rpx = 0.02 * CAM.px / 0.4
            p0 = truth + 0.5 * rpx * np.array([np.cos(ang), np.sin(ang)])
            p1 = truth + 4 * rpx * np.array([np.cos(ang + 0.2), np.sin(ang + 0.2)])
            bar = syn.capsule((CAM.width, CAM.height), p0, p1, 1.5)
            img = img + bar[..., None] * (np.array([60.0, 60.0, 190.0]) - img)
        n = ring_normal_in_camera(P, HEAD, M)
        assert np.allclose(n, sc.normals_camera[0][eye])
        b = BlobTracker("target", shape="ring", camera=CAM).track(img, normal=n)
        assert b.method == "ring-pole"
        out.append((np.array(b.centroid) - truth, b.center - truth, b.partial))
    return out


def test_ring_centre_by_pole_of_vanishing_line():
    rng = np.random.default_rng(11)
    res = [r for _ in range(10) for r in _ring_case(rng)]
    cent = np.array([r[0] for r in res])
    pole = np.array([r[1] for r in res])
    assert np.abs(pole).max() < 0.01
    assert np.sqrt((cent ** 2).sum(axis=1).mean()) > 0.1  # the centroid is biased, the pole is not


def test_ring_centre_with_a_missing_sector():
    rng = np.random.default_rng(12)
    res = [r for _ in range(10) for r in _ring_case(rng, sector=True)]
    pole = np.array([r[1] for r in res])
    assert all(r[2] for r in res)  # the occlusion is flagged ...
    assert np.abs(pole).max() < 0.02  # ... but the centre is unbiased


def test_ring_normal_from_an_approximate_position_is_good_enough():
    rng = np.random.default_rng(13)
    P, _, (Ml, _) = _scene(rng, None)
    sc = syn.stereo_scene(CAM, Ml, Ml, [syn.Ring(P, 0.02, 0.0035)], head=HEAD)
    tr = BlobTracker("target", shape="ring", camera=CAM)
    tr.track(sc.left)
    err = [np.hypot(*(tr.recenter_ring(ring_normal_in_camera(P + rng.normal(0, 0.005, 3), HEAD, Ml)).center
                      - sc.truth[0][0])) for _ in range(5)]
    assert max(err) < 0.01


def _truth_I(sc, i):
    (uL, vL), (uR, vR) = sc.truth[i]
    return np.array([uL, uR, vL, vR])


def test_stereo_tracker_full_frames_and_windows():
    rng = np.random.default_rng(14)
    Pt = HEAD + np.array([0.05, 0.15, 0.40])
    alpha = angles_from_binocular(binocular_from_point(Pt, HEAD, E)) + np.array([0.05, -0.04, 0.03])
    Ml, Mr = stereo_poses(alpha, HEAD, E)
    st = StereoTracker(CAM)
    hs = (alpha, HEAD, E)
    for k in range(4):
        Ph = Pt + np.array([0.08 - 0.005 * k, 0.01, -0.03])
        sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Ring(Pt, 0.02, 0.0035), syn.Sphere(Ph, 0.012)], head=HEAD)
        if k < 2:
            noisy = syn.to_uint8(syn.add_noise(sc.left, 1.0, rng))
            f = st.update(noisy, syn.to_uint8(sc.right), head_state=hs)
            tol = 0.05
        else:
            rects = st.windows()
            wins = {}
            for key, (u0, v0, w, h) in rects.items():
                img = sc.left if key[1] == "left" else sc.right
                assert w < 120 and h < 120
                wins[key] = (img[v0:v0 + h, u0:u0 + w].astype(np.float32), (u0, v0))
            f = st.update(windows=wins, head_state=hs)
            tol = 0.01
        assert f.all_valid and not f.partial.any()
        assert np.abs(f.I_px[0] - _truth_I(sc, 1)).max() < tol  # hand (painted second)
        assert np.abs(f.I_px[1] - _truth_I(sc, 0)).max() < tol
        x = CAM.pixel_to_meter(np.stack([f.I_px[:, :2], f.I_px[:, 2:]], axis=-1))
        assert np.allclose(f.I[:, :2], x[..., 0]) and np.allclose(f.I[:, 2:], x[..., 1])


def test_stereo_validity_mask_when_a_marker_is_out_of_one_eye():
    Pt = HEAD + np.array([0.0, 0.1, 0.4])
    alpha = angles_from_binocular(binocular_from_point(Pt, HEAD, E))
    Ml, Mr = stereo_poses(alpha, HEAD, E)
    markers = [syn.Ring(Pt, 0.02, 0.0035), syn.Sphere(Pt + [0.04, 0, 0], 0.012)]
    sc = syn.stereo_scene(CAM, Ml, Mr, markers, HEAD)
    right = np.array(sc.right)
    right[..., :] = sc.right[5, 5]  # the right eye sees nothing
    f = StereoTracker(CAM).update(sc.left, right, head_state=(alpha, HEAD, E))
    assert f.valid.tolist() == [[True, False, True, False]] * 2
    assert np.isnan(f.I[:, 1]).all() and set(f.errors) == {("hand", "right"), ("target", "right")}


@pytest.mark.parametrize("head_state", [False, True])
def test_stereo_ring_depth_bias_removed(head_state):
    """Ring normals from the head state remove the opposite-eye bias; the line-of-sight guess less so."""
    rng = np.random.default_rng(15)
    errs = []
    for _ in range(4):
        Pt, alpha, (Ml, Mr) = _scene(rng, None, spread=0.08)
        sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Ring(Pt, 0.02, 0.0035)], head=HEAD)
        f = StereoTracker(CAM).update(sc.left, sc.right, head_state=(alpha, HEAD, E) if head_state else None)
        errs.append(f.I_px[1] - _truth_I(sc, 0))
    assert np.abs(errs).max() < (0.01 if head_state else 0.1)


def test_overlapping_hand_and_ring_at_convergence():
    """Hand sphere over or behind the ring: flagged partial, centres from the visible arcs."""
    rng = np.random.default_rng(16)
    err_hand_front, err_hand_behind, err_ring = [], [], []
    for trial in range(8):
        Pt = HEAD + np.array([rng.uniform(-0.1, 0.1), rng.uniform(0, 0.2), rng.uniform(0.3, 0.5)])
        off = rng.normal(size=3)
        off[2] = -abs(off[2])
        Ph = Pt + off * 0.025 / np.linalg.norm(off)
        alpha = angles_from_binocular(binocular_from_point(Pt, HEAD, E)) + rng.uniform(-0.05, 0.05, 3)
        Ml, Mr = stereo_poses(alpha, HEAD, E)
        hand_on_top = trial % 2 == 0
        mk = [syn.Ring(Pt, 0.02, 0.0035), syn.Sphere(Ph, 0.012)]
        sc = syn.stereo_scene(CAM, Ml, Mr, mk if hand_on_top else mk[::-1], head=HEAD)
        ih = 1 if hand_on_top else 0
        f = StereoTracker(CAM).update(sc.left, sc.right, head_state=(alpha, HEAD, E))
        assert f.all_valid
        e_h = np.abs(f.I_px[0] - _truth_I(sc, ih)).max()
        (err_hand_front if hand_on_top else err_hand_behind).append(e_h)
        err_ring.append(np.abs(f.I_px[1] - _truth_I(sc, 1 - ih)).max())
    assert max(err_hand_front) < 0.02
    assert max(err_hand_behind) < 0.1
    assert max(err_ring) < 0.04


def test_torus_ring_centre_by_pole():
    """The plant's target is a torus (ring 20 mm, tube 3.5 mm): ray-cast, the pole still holds."""
    rng = np.random.default_rng(17)
    for _ in range(3):
        P, _, (Ml, Mr) = _scene(rng, None)
        sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Torus(P, 0.02, 0.0035)], head=HEAD)
        for eye, img in enumerate((sc.left, sc.right)):
            b = BlobTracker("target", shape="ring", camera=CAM).track(img, normal=sc.normals_camera[0][eye])
            assert np.abs(b.center - sc.truth[0][eye]).max() < 0.01


def test_servo_loop_flow_windows_from_smoother_predictions():
    """The per-period calls of a servo loop: windows -> render -> update -> smooth -> e_V."""
    from lvs.model.binocular import binocular_error, binocular_from_point
    from lvs.model.camera import normalise_features
    from lvs.vision.smoother import FeatureSmoother

    Pt = HEAD + np.array([0.02, 0.12, 0.42])
    alpha = angles_from_binocular(binocular_from_point(Pt, HEAD, E))
    Ml, Mr = stereo_poses(alpha, HEAD, E)
    st = StereoTracker(CAM)
    sm = {"hand": FeatureSmoother(n=4, sigma_z=0.05, sigma_a=0.05),
          "target": FeatureSmoother(n=4, sigma_z=0.05, sigma_a=0.05)}
    pred = None
    for k in range(8):
        Ph = Pt + np.array([0.08 - 0.006 * k, 0.004 * k, -0.02])
        sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Torus(Pt, 0.02, 0.0035), syn.Sphere(Ph, 0.012)], head=HEAD)
        rects = st.windows(pred)
        if k == 0:
            assert all(r == (0, 0, CAM.width, CAM.height) for r in rects.values())
        wins = {key: ((sc.left if key[1] == "left" else sc.right)[v0:v0 + h, u0:u0 + w].astype(np.float32),
                      (u0, v0)) for key, (u0, v0, w, h) in rects.items()}
        f = st.update(windows=wins, head_state=(alpha, HEAD, E))
        assert f.reliable.all()
        est = {m: sm[m].update(f.I_px[i]) for i, m in enumerate(("hand", "target"))}
        pred = {m: sm[m].predict_next() for m in sm}
        assert np.abs(f.I_px[0] - _truth_I(sc, 1)).max() < 0.01
        assert np.abs(f.I_px[1] - _truth_I(sc, 0)).max() < 0.01
    e_V = binocular_error(normalise_features(est["hand"], CAM), normalise_features(est["target"], CAM))
    e_true = binocular_from_point(Ph, HEAD, E) - binocular_from_point(Pt, HEAD, E)
    assert np.degrees(np.abs(e_V - e_true)).max() < 0.2  # eq (4) off the epipolar plane, a few px off-centre


def test_ring_conics_whole_and_open():
    """A whole ring's hole and filled disc carry the moments of its two edge outlines; the mean
    of their poles is the centre (a torus's outlines are no exact circle images: seen obliquely
    their poles part by up to ~0.1 px, oppositely). A ring open across a sector encloses no
    hole (None: the rays take over)."""
    import cv2

    from lvs.vision.blob import MARKER_COLORS
    from lvs.vision.centres import pole_center, ring_conics
    from lvs.vision.segment import coverage_map

    rng = np.random.default_rng(21)
    errors = []
    for _ in range(4):
        P, _, (Ml, Mr) = _scene(rng, None)
        sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Torus(P, 0.02, 0.0035)], head=HEAD)
        for eye, img in enumerate((sc.left, sc.right)):
            s, _ = coverage_map(img, MARKER_COLORS["target"])
            ring = s > 0.5
            w = np.clip(s, 0, 1) * cv2.dilate(ring.view(np.uint8), np.ones((5, 5), np.uint8))
            conics = ring_conics(w, ring)
            assert conics is not None
            centre = np.mean([pole_center(C, sc.normals_camera[0][eye], CAM) for C in conics], axis=0)
            errors.append(np.linalg.norm(centre - sc.truth[0][eye]))
            v, u = np.mgrid[:CAM.height, :CAM.width]
            tu, tv = sc.truth[0][eye]
            wedge = np.abs(np.arctan2(v - tv, u - tu)) < 0.3  # a 34-degree sector to the right
            assert ring_conics(np.where(wedge, 0, w), ring & ~wedge) is None
    assert max(errors) < 0.005


def test_fit_conic_recovers_an_ellipse():
    from lvs.vision.centres import fit_conic

    t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    a, b, th, c = 9.0, 5.0, 0.6, np.array([120.3, 80.7])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    P = c + (R @ np.vstack([a * np.cos(t), b * np.sin(t)])).T
    C = fit_conic(P)
    ph = np.column_stack([P, np.ones(len(P))])
    assert np.abs(np.einsum("ij,jk,ik->i", ph, C, ph)).max() < 1e-6  # on the curve (C = -1 at the centre)
    centre = np.linalg.solve(C[:2, :2], -C[:2, 2])
    assert np.allclose(centre, c, atol=1e-6)
    assert np.dot([*c, 1.0], C @ [*c, 1.0]) < 0  # negative inside
