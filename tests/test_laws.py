"""Servo task, L-VS and C-VS laws, gaze, metrics and the kinematic closed loop.

Truths used: ViSP's gain formula at its limits, geometry of vectors, analytic eq (1)-(2)
binocular coordinates, finite differences of the projection, the kinematic model's own
ground truth (hand position from eq 1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lvs.calibration.design import model_fit
from lvs.calibration.fit import R_pixels
from lvs.model.binocular import binocular_from_point
from lvs.model.camera import CameraParameters, stereo_poses
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward, inverse
from lvs.plant.kinematic import fixation_angles, model_features_px
from lvs.servo.gaze import CameraTurn, GazeControl, GazeOff
from lvs.servo.laws import (
    ConventionalVS,
    LinearVS,
    Miscalibration,
    MiscalibrationError,
    lvs_law,
    parse_miscalibration,
    stereo_image_jacobian,
    triangulate,
)
from lvs.servo.metrics import hand_path_length_mm, joint_path_deviation_deg
from lvs.servo.simulate import simulate
from lvs.servo.task import AdaptiveGain, Measurement, ServoTask, joint_limit_guard, saturate

G = Geometry()
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
R2 = model_fit(G, 2.0).R
A_DEG, B_DEG = (0.0, 55.0, 95.0), (0.0, 25.0, 65.0)


def _measure(j, target, alpha=None, g=G, cam=CAM):
    hand = forward(np.asarray(j, float), g.Lu, g.Lf)
    alpha = fixation_angles(g, 0.5 * (hand + target)) if alpha is None else np.asarray(alpha)
    return Measurement(model_features_px(g, cam, alpha, hand), model_features_px(g, cam, alpha, target),
                       alpha, np.asarray(j, float))


def _target(j_deg):
    return forward(np.radians(j_deg), G.Lu, G.Lf)


# ----- task ------------------------------------------------------------------------------
def test_adaptive_gain_limits_and_slope():
    lam = AdaptiveGain(4.0, 0.4, 30.0)  # ViSP tutorial values
    assert lam(0.0) == pytest.approx(4.0)
    assert lam(1e6) == pytest.approx(0.4)
    h = 1e-7
    assert (lam(h) - lam(0.0)) / h == pytest.approx(-30.0, rel=1e-4)
    # one interior value by hand: (4 - 0.4) exp(-(30 / 3.6) 0.1) + 0.4
    assert lam(0.1) == pytest.approx(3.6 * math.exp(-30 / 3.6 * 0.1) + 0.4)


def test_saturation_keeps_direction():
    v = np.array([0.3, -2.0, 1.0])
    s, sat = saturate(v, np.array([1.0, 0.5, 1.0]))
    assert sat
    assert np.cross(s, v) == pytest.approx(np.zeros(3), abs=1e-15)  # parallel
    assert s @ v > 0
    assert np.max(np.abs(s) / np.array([1.0, 0.5, 1.0])) == pytest.approx(1.0)  # binding joint at max
    s2, sat2 = saturate(0.1 * v, 1.0)
    assert not sat2 and np.array_equal(s2, 0.1 * v)


def test_joint_limit_guard():
    lower, upper, dt = np.radians([-60, -30, 5]), np.radians([60, 135, 160]), 1 / 30
    j = np.array([0.0, upper[1] - 0.01, lower[2]])
    u = np.array([0.5, 1.0, -1.0])  # j1 would pass its upper limit, j2 is at its lower limit
    g, acted = joint_limit_guard(u, j, lower, upper, dt)
    assert acted
    assert g[0] == 0.5                                   # far from limits: untouched
    assert j[1] + g[1] * dt == pytest.approx(upper[1])   # stops exactly at the limit
    assert g[2] == 0.0                                   # at the limit, moving out: zero
    g2, acted2 = joint_limit_guard(-u, j, lower, upper, dt)  # inward: untouched
    assert not acted2 and np.array_equal(g2, -u)


def test_joint_limit_guard_of_three_joints_is_the_clip_rule():
    """The three-joint path (numbers, not arrays) gives the rule's array form bit for bit:
    clip(u, min((lower - j)/dt, 0), max((upper - j)/dt, 0)), joints inside, at and past
    their limits."""
    rng = np.random.default_rng(7)
    lower, upper, dt = np.radians([-60, -30, 5]), np.radians([60, 135, 160]), 1 / 30
    for _ in range(500):
        j = rng.uniform(lower - 0.05, upper + 0.05)
        at_lower, at_upper = rng.random(3) < 0.1, rng.random(3) < 0.1  # some exactly at a limit
        j[at_lower], j[at_upper] = lower[at_lower], upper[at_upper]
        u = rng.normal(0, 2, 3)
        want = np.clip(u, np.minimum((lower - j) / dt, 0.0), np.maximum((upper - j) / dt, 0.0))
        got, acted = joint_limit_guard(u, j, lower, upper, dt)
        assert got.tobytes() == want.tobytes() and acted == bool((want != u).any())


def test_task_gives_zero_not_nan_on_invalid_input():
    law = LinearVS(R2, camera=CAM)
    task = ServoTask(law, lambda_=AdaptiveGain(4, 0.4, 30), joint_lower=G.joint_lower,
                     joint_upper=G.joint_upper)
    m = _measure(np.radians(A_DEG), _target(B_DEG))
    r = task.compute_control_law(m)
    assert r.valid and np.all(np.isfinite(r.u)) and np.any(r.u != 0) and not r.flags
    rng = np.random.default_rng(0)
    for _ in range(20):
        I = m.I_hand_px.copy()
        I[rng.integers(4)] = rng.choice([np.nan, np.inf, -np.inf])
        bad = Measurement(I, m.I_target_px, m.camera_angles, m.joints)
        r = task.compute_control_law(bad)
        assert np.array_equal(r.u, np.zeros(3)) and r.lambda_value == 0.0 and r.reason
        assert not r.valid and "invalid_input" in r.flags
        assert r.error.shape == (2,) and np.all(np.isnan(r.error))
    cvs = ServoTask(ConventionalVS(G, CAM))
    nan_angles = Measurement(m.I_hand_px, m.I_target_px, np.full(3, np.nan), m.joints)
    r = cvs.compute_control_law(nan_angles)
    assert np.array_equal(r.u, np.zeros(3)) and not r.valid


def test_task_gain_on_infinity_norm_of_step():
    law = LinearVS(R2, camera=CAM)
    gain = AdaptiveGain(4, 0.4, 30)
    task = ServoTask(law, lambda_=gain)
    m = _measure(np.radians(A_DEG), _target(B_DEG))
    u1 = law.control(m, 1.0)
    r = task.compute_control_law(m)
    assert r.lambda_value == pytest.approx(gain(np.max(np.abs(u1))))
    assert r.u == pytest.approx(r.lambda_value * u1)
    assert np.array_equal(r.error, law.error(m))


def test_task_command_is_saturate_then_guard_on_arrays_bit_for_bit():
    """compute_control_law works on the command's numbers; it equals the two rules written
    here in numpy, bit for bit, with its flags, over random periods that saturate, hit a
    limit, both and neither: ViSP's saturation (scale by min(1, min_i vmax / |v_i|)), then
    np.clip of each joint rate to what keeps the joint inside its limits within a frame."""
    rng = np.random.default_rng(7)
    law = LinearVS(R2, camera=CAM)
    lo, hi = np.array(G.joint_lower), np.array(G.joint_upper)
    seen = set()
    for _ in range(400):
        vmax = float(rng.choice([0.05, 0.5, 5.0]))
        task = ServoTask(law, lambda_=1.5, vmax=vmax, joint_lower=lo, joint_upper=hi)
        m = _measure(np.radians(A_DEG), _target(B_DEG))
        joints = lo + (hi - lo) * rng.choice([0.0005, 0.5, 0.9995], 3)
        I_h = m.I_hand_px + rng.normal(0, 30, 4)
        m = Measurement(I_h, m.I_target_px, m.camera_angles, joints)
        u1 = law.control(m, 1.0)
        lam = 1.5
        v = lam * u1
        k = min(1.0, float(np.min(vmax / np.abs(v[v != 0])))) if np.any(v) else 1.0
        sat = k < 1.0
        v = v * k if sat else v
        want = np.clip(v, np.minimum((lo - joints) / task.dt, 0.0), np.maximum((hi - joints) / task.dt, 0.0))
        acted = not np.array_equal(want, v)
        r = task.compute_control_law(m)
        assert np.array_equal(r.u, want) and r.u.dtype == want.dtype
        assert r.flags == {name for name, on in (("saturated", sat), ("joint_limit", acted)) if on}
        seen.add(r.flags)
    assert len(seen) == 4


# ----- L-VS ------------------------------------------------------------------------------
def test_lvs_ignores_camera_angles_and_joints():
    rng = np.random.default_rng(1)
    m = _measure(np.radians(A_DEG), _target(B_DEG))
    for law in (LinearVS(R2, camera=CAM), LinearVS(R2, form="linear", camera=CAM),
                LinearVS(R_px=R_pixels(R2, CAM), form="linear"),
                LinearVS(np.eye(3) + rng.normal(size=(3, 3)), camera=CAM)):
        u = law.control(m, 1.3)
        task = ServoTask(law)
        ut = task.compute_control_law(m).u
        for scrambled in (rng.normal(size=3), np.full(3, np.nan), np.array([1e9, -1e9, np.inf])):
            m2 = Measurement(m.I_hand_px, m.I_target_px, scrambled, rng.normal(size=3) * 5)
            assert np.array_equal(law.control(m2, 1.3), u)
            assert np.array_equal(task.compute_control_law(m2).u, ut)


def test_lvs_error_is_binocular_difference_in_epipolar_plane():
    """Points at the same tilt as the cameras: eq (4) with arctan is exact, so e_V equals
    the difference of the binocular coordinates of eq (2) from geometry alone."""
    head = G.head
    delta = 0.4
    dirs = np.array([0.0, math.sin(delta), math.cos(delta)])
    hand = head + np.array([0.05, 0, 0]) + 0.45 * dirs
    target = head + np.array([-0.04, 0, 0]) + 0.55 * dirs
    alpha = np.array([0.05, -0.08, delta])
    m = Measurement(model_features_px(G, CAM, alpha, hand), model_features_px(G, CAM, alpha, target),
                    alpha, np.zeros(3))
    truth = binocular_from_point(hand, head, G.E) - binocular_from_point(target, head, G.E)
    law3 = LinearVS(np.eye(3), camera=CAM)
    assert law3.error(m) == pytest.approx(truth, abs=1e-12)
    assert LinearVS(np.eye(2), camera=CAM).error(m) == pytest.approx(truth[:2], abs=1e-12)
    # eq (7) by hand, and the planar embedding u[0] = 0
    u = LinearVS(R2, camera=CAM).control(m, 2.0)
    assert u[0] == 0.0 and u[1:] == pytest.approx(-2.0 * R2 @ truth[:2])
    assert lvs_law(R2, truth[:2], 2.0) == pytest.approx(u[1:])


def test_pixel_map_equals_linear_form():
    m = _measure(np.radians(A_DEG), _target(B_DEG))
    R3 = np.arange(9.0).reshape(3, 3) - 4
    for R in (R2, R3):
        u_lin = LinearVS(R, form="linear", camera=CAM).control(m, 1.0)
        u_px = LinearVS(R_px=R_pixels(R, CAM), form="linear").control(m, 1.0)
        assert u_px == pytest.approx(u_lin, rel=1e-12, abs=1e-15)
    with pytest.raises(ValueError, match="linear"):
        LinearVS(R_px=R_pixels(R2, CAM), form="atan")


# ----- C-VS ------------------------------------------------------------------------------
def test_triangulation_and_image_jacobian_against_finite_differences():
    P = np.array([0.02, 0.03, 0.45])
    alpha = np.array([0.3, 0.1, 0.35])
    o_M_l, o_M_r = stereo_poses(alpha, G.head, G.E)
    I = (model_features_px(G, CAM, alpha, P) - np.array([CAM.u0, CAM.u0, CAM.v0, CAM.v0])) / CAM.px
    assert triangulate(o_M_l, o_M_r, I[[0, 2]], I[[1, 3]]) == pytest.approx(P, abs=1e-12)
    J = stereo_image_jacobian(o_M_l, o_M_r, I, P)
    h = 1e-7
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        fd = (model_features_px(G, CAM, alpha, P + d) - model_features_px(G, CAM, alpha, P - d)) / (2 * h)
        assert J[:, k] == pytest.approx(fd / CAM.px, rel=1e-6, abs=1e-6)


def test_cvs_exact_beliefs_straight_cartesian_path():
    law = ConventionalVS(G, CAM)
    for a, b in ((A_DEG, B_DEG), (B_DEG, A_DEG)):
        run = simulate(ServoTask(law), G, np.radians(a), _target(b), camera=CAM,
                       gaze=GazeControl(CAM))
        assert run.converged and run.final_error_mm < 0.1
        p = run.hand
        d = p[-1] - p[0]
        s = np.clip((p - p[0]) @ d / (d @ d), 0, 1)
        bow_mm = np.max(np.linalg.norm(p - (p[0] + s[:, None] * d), axis=1)) * 1e3
        assert bow_mm < 0.01 * np.linalg.norm(d) * 1e3  # under 1 % of the distance
        assert run.hand_path_length_mm < 1.01 * np.linalg.norm(d) * 1e3
        assert np.all(run.u[:, 0] == 0.0)  # planar


def test_miscalibration_parsing():
    mc = parse_miscalibration(["camera_position_mm=10", "baseline_pct=5", "focal_pct=-3",
                               "camera_angle_deg=1,2,3", "link_pct=2", "camera_angles=frozen"])
    assert mc.camera_position == pytest.approx((0.01, 0.01, 0.01))
    assert mc.camera_angle == pytest.approx(tuple(np.radians([1, 2, 3])))
    assert mc.camera_angles_frozen and mc.baseline_pct == 5
    assert parse_miscalibration(["camera_position_mm=1,-2,3"]).camera_position == pytest.approx(
        (0.001, -0.002, 0.003))
    assert parse_miscalibration(["camera_angle_deg=2"]).camera_angle == pytest.approx(
        (math.radians(2),) * 3)
    g = mc.believed_geometry(G)
    assert (g.W, g.K, g.G) == pytest.approx((G.W + 0.01, G.K + 0.01, G.G + 0.01))
    assert g.baseline == pytest.approx(G.baseline * 1.05) and g.Lu == pytest.approx(G.Lu * 1.02)
    assert g.Lf == pytest.approx(G.Lf * 1.02)
    assert mc.believed_camera(CAM).px == pytest.approx(CAM.px * 0.97)
    assert mc.believed_camera(CAM).u0 == CAM.u0
    for bad, words in (("foo=1", "unknown key"), ("baseline_pct", "KEY=VALUE"),
                       ("baseline_pct=abc", "baseline_pct=abc"), ("link_pct=-100", "above -100"),
                       ("camera_position_mm=1,2", "1 or 3"), ("camera_angles=sometimes", "frozen"),
                       ("focal_pct=nan", "focal_pct")):
        with pytest.raises(MiscalibrationError, match=words) as info:
            parse_miscalibration([bad])
        assert "\n" not in str(info.value)


def test_miscalibration_knobs_change_cvs_only():
    m = _measure(np.radians(A_DEG), _target(B_DEG))
    lvs = LinearVS(R2, camera=CAM).control(m, 1.0)
    for depth in ("stereo", "kinematic"):
        exact = ConventionalVS(G, CAM, depth=depth).control(m, 1.0)
        for item in ("camera_position_mm=20", "baseline_pct=10", "focal_pct=10",
                     "camera_angle_deg=3", "link_pct=10"):
            law = ConventionalVS(G, CAM, miscalibration=parse_miscalibration([item]), depth=depth)
            change = np.max(np.abs(law.control(m, 1.0) - exact)) / np.max(np.abs(exact))
            if depth == "stereo" and item.startswith("camera_position"):
                # both believed cameras shift together: triangulated depths, J_I, u unchanged
                assert change < 1e-9, item
            else:
                assert change > 1e-3, (depth, item)
    assert np.array_equal(LinearVS(R2, camera=CAM).control(m, 1.0), lvs)
    # frozen: the first reading is kept; measured: a new reading changes the command
    turned = Measurement(m.I_hand_px, m.I_target_px, m.camera_angles + np.radians([5, 5, 0]),
                         m.joints)
    frozen = ConventionalVS(G, CAM, miscalibration=Miscalibration(camera_angles_frozen=True))
    first = frozen.control(m, 1.0)
    assert np.array_equal(frozen.control(turned, 1.0), first)
    frozen.reset()
    assert not np.array_equal(frozen.control(turned, 1.0), first)
    assert not np.array_equal(ConventionalVS(G, CAM).control(turned, 1.0), first)


# ----- gaze ------------------------------------------------------------------------------
def test_gaze_fixates_midpoint():
    hand, target = np.array([0.05, 0.0, 0.40]), np.array([-0.1, 0.0, 0.5])
    alpha = fixation_angles(G, hand) + np.radians([8, -6, 5])  # looking off the midpoint
    gaze = GazeControl(CAM, gain=4.0)
    for _ in range(150):  # 5 s at 30 Hz
        m = Measurement(model_features_px(G, CAM, alpha, hand), model_features_px(G, CAM, alpha, target),
                        np.full(3, np.nan), np.full(3, np.nan))
        alpha = alpha + gaze.control(m) / 30
    mid_px = 0.5 * (m.I_hand_px + m.I_target_px)
    assert mid_px[:2] == pytest.approx([CAM.u0, CAM.u0], abs=0.01)
    assert np.mean(mid_px[2:]) == pytest.approx(CAM.v0, abs=0.01)
    assert np.array_equal(GazeOff().control(m), np.zeros(3))


def test_gaze_rates_equal_the_array_formula_bit_for_bit():
    """The gaze's rates, worked out on numbers, are k (m_x^L, m_x^R, (m_y^L + m_y^R)/2) on
    arrays, m the normalised midpoint, scaled to vmax when faster, bit for bit."""
    rng = np.random.default_rng(8)
    gaze = GazeControl(CAM, gain=4.0, vmax=3.0)
    scaled = 0
    for _ in range(500):
        h, t = rng.uniform(-400, 900, 4), rng.uniform(-400, 900, 4)
        m = Measurement(h, t, np.full(3, np.nan), np.full(3, np.nan))
        mid = 0.5 * ((h - np.r_[CAM.u0, CAM.u0, CAM.v0, CAM.v0]) / np.r_[CAM.px, CAM.px, CAM.py, CAM.py]
                     + (t - np.r_[CAM.u0, CAM.u0, CAM.v0, CAM.v0]) / np.r_[CAM.px, CAM.px, CAM.py, CAM.py])
        w = 4.0 * np.array([mid[0], mid[1], 0.5 * (mid[2] + mid[3])])
        peak = np.abs(w).max()
        scaled += peak > 3.0
        want = w * (3.0 / peak) if peak > 3.0 else w
        assert np.array_equal(gaze.control(m), want)
    assert 0 < scaled < 500


def test_camera_turn():
    turn = CameraTurn(5.0, 1.0, "opposite")
    assert turn.angles(0.25) == pytest.approx(np.radians([5, -5, 0]))
    t, h = 0.1, 1e-6
    assert turn.rates(t) == pytest.approx((turn.angles(t + h) - turn.angles(t - h)) / (2 * h), rel=1e-6)
    assert CameraTurn.parse("5,1").angles(0.25) == pytest.approx(np.radians([5, 5, 0]))
    with pytest.raises(ValueError, match="AMP_DEG"):
        CameraTurn.parse("5,1,sideways")


# ----- metrics and the kinematic loop ----------------------------------------------------
def test_joint_path_deviation():
    line = np.radians(np.c_[np.zeros(11), np.linspace(0, 10, 11), np.linspace(0, 20, 11)])
    assert joint_path_deviation_deg(line) == pytest.approx(0.0, abs=1e-12)
    bent = np.radians([[0, 0, 0], [0, 5, 5], [0, 10, 0]])  # apex 5 deg off the segment
    assert joint_path_deviation_deg(bent) == pytest.approx(5.0)
    beyond = np.radians([[0, 0, 0], [0, -3, 4], [0, 10, 0]])  # nearest to the end point j_0
    assert joint_path_deviation_deg(beyond) == pytest.approx(5.0)
    assert hand_path_length_mm(np.array([[0, 0, 0], [0.003, 0.004, 0]])) == pytest.approx(5.0)


@pytest.mark.parametrize("form", ["linear", "atan"])
def test_lvs_path_straighter_than_cvs_in_fitting_region(form):
    """Sec 5.2: L-VS's joint path at most a third as bowed as C-VS's, both directions."""
    for a, b in ((A_DEG, B_DEG), (B_DEG, A_DEG)):
        runs = {}
        for name, law in (("lvs", LinearVS(R2, form=form, camera=CAM)), ("cvs", ConventionalVS(G, CAM))):
            run = simulate(ServoTask(law), G, np.radians(a), _target(b), camera=CAM,
                           gaze=GazeControl(CAM))
            assert run.converged and run.final_error_mm < 0.2
            runs[name] = run.joint_path_deviation_deg
        assert runs["lvs"] <= runs["cvs"] / 3, (a, b, runs)


def test_paper_scenarios_converge_with_camera_turn():
    """paper-1 and paper-2 (outside the fitting region), L-VS with cameras turning +-5 deg at
    1 Hz, unmeasured: converges to the true target (ground truth from eq 1)."""
    p1, p2 = np.array([-0.3, 0.0, 0.2]), np.array([0.1, 0.0, 0.3])
    for a, b in ((p1, p2), (p2, p1)):
        j0 = inverse(a, G.Lu, G.Lf)
        assert forward(j0, G.Lu, G.Lf) == pytest.approx(a)
        run = simulate(ServoTask(LinearVS(R2, camera=CAM)), G, j0, b, camera=CAM,
                       gaze=GazeControl(CAM), turn=CameraTurn(5.0, 1.0, "opposite"), tol_px=0.05,
                       max_time=20)
        assert run.converged and run.final_error_mm < 0.5
        assert np.all(np.isfinite(run.u))


def test_feature_lost_stops_with_zero_command():
    """Cameras looking away (target out of view): zero command at once, feature_lost."""
    j = np.radians(A_DEG)
    run = simulate(ServoTask(LinearVS(R2, camera=CAM)), G, j, _target(B_DEG), camera=CAM,
                   alpha_start=np.radians([60, 60, -40]))
    assert run.stop_reason == "feature_lost" and len(run.t) == 1
    assert np.array_equal(run.u[-1], np.zeros(3))


def test_3d_target_converges_with_both_laws():
    """j0 != 0: a 3x3 R fitted over a 3-D region (eq 5) and the 3-D C-VS both reach the
    target; the final joints match eq (1)'s joints of the target (ground truth)."""
    from lvs.calibration.design import model_dataset
    from lvs.calibration.fit import fit_R

    j, _, V = model_dataset(G, np.radians([[-20.0, 20.0], [20.0, 60.0], [60.0, 100.0]]), 5.0)
    R3 = fit_R(V, j).R
    j_target = np.radians([15.0, 30.0, 70.0])
    for law in (LinearVS(R3, camera=CAM), ConventionalVS(G, CAM, planar=False)):
        run = simulate(ServoTask(law), G, np.radians([-10.0, 50.0, 90.0]),
                       forward(j_target, G.Lu, G.Lf), camera=CAM, gaze=GazeControl(CAM))
        assert run.converged and run.final_error_mm < 0.2
        assert np.degrees(run.joints[-1]) == pytest.approx(np.degrees(j_target), abs=0.1)
