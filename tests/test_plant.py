"""The PyBullet hand-eye system against independent truths: eq (1), lvs.model.camera.stereo_poses,
the ideal pinhole projection, and the analytic image of a sphere."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from lvs.model.binocular import angles_from_binocular, binocular_from_point
from lvs.model.camera import CameraParameters, stereo_poses
from lvs.model.frames import sigma_to_world, world_to_sigma
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward, inverse
from lvs.plant.render import BACKGROUND_RGB
from lvs.plant.scene import ARM_RGB, HAND_RADIUS, HAND_RGB, TARGET_RGB, PlantError, coverage
from lvs.plant.sim import ARM_FORCE_LIMIT, HandEyeSim

G320 = Geometry()
G640 = Geometry(resolution=(640, 480))
FIT_REGION_DEG = [(0.0, j1, j2) for j1 in (20.0, 40.0, 60.0) for j2 in (60.0, 80.0, 100.0)]
SCENARIO_POINTS = [np.array([-0.300, 0.0, 0.200]), np.array([0.100, 0.0, 0.300])]


@pytest.fixture(scope="module")
def sim():
    with HandEyeSim(G320) as s:
        yield s


@pytest.fixture(scope="module")
def sim640():
    with HandEyeSim(G640) as s:
        yield s


def fixation_angles(g: Geometry, P: np.ndarray) -> np.ndarray:
    """(alpha_L, alpha_R, alpha_D) whose optical axes meet at P (vision's eq (2) and its inverse)."""
    return angles_from_binocular(binocular_from_point(P, g.head, g.E))


def random_fit_joints(rng, j0_deg: float = 20.0) -> np.ndarray:
    return np.radians([rng.uniform(-j0_deg, j0_deg), rng.uniform(20, 60), rng.uniform(60, 100)])


def mask_centroid(img: np.ndarray, rgb) -> np.ndarray:
    v, u = np.nonzero(np.all(img == np.array(rgb, dtype=np.uint8), axis=-1))
    assert len(u) > 0, "marker not in the image"
    return np.array([u.mean(), v.mean()])


def weighted_centre(c: np.ndarray, u0: int, v0: int) -> np.ndarray:
    v, u = np.mgrid[v0:v0 + c.shape[0], u0:u0 + c.shape[1]]
    return np.array([(c * u).sum(), (c * v).sum()]) / c.sum()


def sphere_image_centre(sim: HandEyeSim, side: str, P: np.ndarray, r: float) -> np.ndarray:
    """Centre of the exact image of a sphere (an ellipse, the conic X^T Q X = 0, Q = C C^T -
    (|C|^2 - r^2) I in the camera frame): its area centroid, off the projected centre under perspective."""
    M = sim.camera_pose(side)
    C = (P - M[:3, 3]) @ M[:3, :3]
    Q = np.outer(C, C) - (C @ C - r * r) * np.eye(3)
    x, y = np.linalg.solve(Q[:2, :2], -Q[:2, 2])
    cam = sim.camera
    return np.array([cam.px * x + cam.u0, cam.py * y + cam.v0])


# ----- frames, kinematics, dynamics ---------------------------------------------------------------
def test_sigma_world_transform_is_one_rotation():
    P = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(sigma_to_world(P), [0.1, 0.3, -0.2])
    np.testing.assert_allclose(world_to_sigma(sigma_to_world(P)), P)


def test_forward_kinematics_matches_pybullet(sim):
    rng = np.random.default_rng(0)
    J = rng.uniform(G320.joint_lower, G320.joint_upper, size=(100, 3))
    assert np.abs(J[:, 0]).max() > math.radians(30)  # 3-D poses included
    err = []
    for j in J:
        sim.reset(j)
        err.append(np.linalg.norm(sim.hand_position() - forward(j, G320.Lu, G320.Lf)))
        np.testing.assert_allclose(sim.joint_angles(), j, atol=1e-12)
    assert max(err) < 1e-4, f"FK error {max(err) * 1e3:.4f} mm"


@pytest.mark.parametrize("j_deg", [(30.0, 20.0, 60.0), (-40.0, 60.0, 30.0), (55.0, 100.0, 140.0)])
def test_joint_velocity_tracks_commands_under_gravity(sim, j_deg):
    j = np.radians(j_deg)
    u = np.array([0.3, -0.4, 0.5])
    sim.reset(j)
    sim.set_joint_velocities(u)
    sim.step_frame()
    np.testing.assert_allclose(sim.joint_velocities(), u, atol=1e-4)
    np.testing.assert_allclose(sim.joint_angles(), j + u * sim.FRAME_DT, atol=1e-5)
    tau = np.abs(sim.joint_torques())
    assert tau.max() > 1.0, "the pose should load the motors with gravity"
    assert tau.max() < 0.5 * ARM_FORCE_LIMIT, f"torques {tau} near the force limit"
    sim.set_joint_velocities(np.zeros(3))      # holding still against gravity
    sim.step_frame()
    q = sim.joint_angles()
    for _ in range(15):
        sim.step_frame()
    np.testing.assert_allclose(sim.joint_angles(), q, atol=1e-5)


def test_joint_limits_stop_the_arm(sim):
    hi = np.array(G320.joint_upper)
    sim.reset([0.0, hi[1] - 0.01, 1.0])
    sim.set_joint_velocities([0.0, 1.0, 0.0])
    for _ in range(10):
        sim.step_frame()
    assert sim.joint_angles()[1] <= hi[1] + 1.0 * sim.PHYSICS_DT + 1e-9
    assert sim.at_joint_limit().tolist() == [False, True, False]
    with pytest.raises(PlantError):
        sim.reset([0.0, hi[1] + 0.1, 1.0])


def test_camera_pose_matches_stereo_poses(sim):
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-0.6, 0.6, size=3)
        sim.reset(np.radians([0, 40, 80]), a)
        np.testing.assert_allclose(sim.camera_angles(), a, atol=1e-12)
        for side, M in zip(("left", "right"), stereo_poses(a, G320.head, G320.E), strict=True):
            # measured: up to 4e-7 right after resetJointState, 1e-8 after a physics step
            np.testing.assert_allclose(sim.camera_pose(side), M, rtol=0, atol=1e-6)


def test_ground_truth_follows_every_state_change(sim):
    """Poses and readings are read once per simulation state: each way of changing it must show."""
    def fresh():  # straight from PyBullet, no cache
        p = sim._p
        hand = world_to_sigma(p.getLinkState(sim._arm, 3, computeForwardKinematics=True)[4])
        left = world_to_sigma(p.getLinkState(sim._head, 2, computeForwardKinematics=True)[4])
        target = world_to_sigma(p.getBasePositionAndOrientation(sim._target_body)[0])
        joints = [s[0] for s in p.getJointStates(sim._arm, [0, 1, 2])]
        alpha = [s[0] for s in p.getJointStates(sim._head, [2, 3, 1])]
        return hand, left, target, joints, alpha

    def check():
        hand, left, target, joints, alpha = fresh()
        np.testing.assert_array_equal(sim.hand_position(), hand)
        np.testing.assert_array_equal(sim.camera_pose("left")[:3, 3], left)
        np.testing.assert_array_equal(sim.target_position(), target)
        np.testing.assert_array_equal(sim.joint_angles(), joints)
        np.testing.assert_array_equal(sim.camera_angles(), alpha)

    sim.reset(np.radians([0, 40, 80]), (0.1, -0.1, 0.05), target=SCENARIO_POINTS[0])
    check()
    sim.hand_position()[:] = 0.0  # a caller's change of a returned array stays its own
    check()
    sim.set_joint_velocities([0.1, 0.3, -0.2])
    sim.set_camera_velocities([0.2, 0.1, -0.1])
    sim.step_frame()
    check()
    sim.set_camera_angles((0.0, 0.05, 0.1), instant=True)
    check()
    sim.set_target(SCENARIO_POINTS[1])
    check()
    sim.reset(np.radians([0, 30, 90]), (0.0, 0.0, 0.0), target=SCENARIO_POINTS[0])
    check()


def test_camera_velocity_and_position_modes(sim):
    a = np.array([0.1, -0.1, 0.2])
    w = np.array([0.5, -0.3, 0.2])
    sim.reset(np.radians([0, 40, 80]), a)
    sim.set_camera_velocities(w)
    sim.step_frame()
    np.testing.assert_allclose(sim.camera_angles(), a + w * sim.FRAME_DT, atol=1e-6)
    goal = np.array([0.15, -0.05, 0.1])
    sim.set_camera_angles(goal)
    sim.step_frame()
    sim.step_frame()
    np.testing.assert_allclose(sim.camera_angles(), goal, atol=1e-5)


def test_intrinsics_are_vision_s(sim640):
    ref = CameraParameters.from_sensor(G640.focal, G640.sensor, G640.resolution)
    c = sim640.camera
    assert (c.px, c.py, c.u0, c.v0, c.width, c.height) == (
        ref.px, ref.py, ref.u0, ref.v0, ref.width, ref.height)


def test_target_ring_faces_the_head(sim):
    P = np.array([-0.1, 0.02, 0.35])
    sim.reset(np.radians([0, 40, 80]), target=P)
    np.testing.assert_allclose(sim.target_position(), P, atol=1e-12)
    _, q = sim._p.getBasePositionAndOrientation(sim._target_body)
    axis = world_to_sigma(np.array(sim._p.getMatrixFromQuaternion(q)).reshape(3, 3)[:, 2])
    n = (G320.head - P) / np.linalg.norm(G320.head - P)
    np.testing.assert_allclose(axis, n, atol=1e-9)
    sim.reset(np.radians([0, 40, 80]), target=None)
    assert sim.target_position() is None


# ----- images -----------------------------------------------------------------------------------
def test_background_and_flat_colours(sim):
    sim.reset(np.radians([0, 40, 80]), (0.0, 0.0, -0.7))          # looking up: nothing in view
    for side in ("left", "right"):
        assert np.all(sim.render(side) == np.array(BACKGROUND_RGB, dtype=np.uint8))
    j = np.radians([0, 40, 80])
    sim.reset(j)
    P = sim.hand_position()
    sim.reset(j, fixation_angles(G320, P), target=P + [0.0, 0.0, 0.03])
    img = sim.render("left")
    colours = {tuple(c) for c in np.unique(img.reshape(-1, 3), axis=0).tolist()}
    assert {HAND_RGB, TARGET_RGB, ARM_RGB, BACKGROUND_RGB} <= colours
    assert colours <= {HAND_RGB, TARGET_RGB, ARM_RGB, BACKGROUND_RGB, (96, 96, 96)}


@pytest.mark.parametrize("res", ["320x240", "640x480"])
def test_rendered_marker_centre_is_the_projection(sim, sim640, res):
    s = sim if res == "320x240" else sim640
    rng = np.random.default_rng(2)
    errors = []
    while len(errors) < 100:                                     # 50 poses x 2 cameras
        j = random_fit_joints(rng)
        s.reset(j)
        P = s.hand_position()
        a = fixation_angles(s.geometry, P) + rng.uniform(-0.35, 0.35, size=3)
        s.reset(j, a)
        uv = {side: s.project(side, P) for side in ("left", "right")}
        margin = 12 * s.camera.width / 320
        if not all(margin < x[0] < s.camera.width - margin and margin < x[1] < s.camera.height - margin
                   for x in uv.values()):
            continue
        for side in ("left", "right"):
            errors.append(np.linalg.norm(mask_centroid(s.render(side), HAND_RGB) - uv[side]))
    assert max(errors) < 0.3, f"max centre error {max(errors):.3f} px at {res}"


def test_window_k1_is_the_crop_of_the_full_frame(sim):
    rng = np.random.default_rng(3)
    for i in range(6):
        j = random_fit_joints(rng)
        sim.reset(j)
        P = sim.hand_position()
        sim.reset(j, fixation_angles(G320, P) + rng.uniform(-0.2, 0.2, 3), target=P)
        side = ("left", "right")[i % 2]
        full = sim.render(side)
        u, v = np.round(sim.project(side, P)).astype(int)
        for u0, v0, w, h in ((u - 20, v - 20, 41, 41), (0, 0, 37, 23), (290, 200, 30, 40)):
            u0, v0 = int(np.clip(u0, 0, 320 - w)), int(np.clip(v0, 0, 240 - h))
            win = sim.render_window(side, u0, v0, w, h, k=1)
            assert win.dtype == np.float32 and win.shape == (h, w, 3)
            assert np.array_equal(win, full[v0:v0 + h, u0:u0 + w].astype(np.float32))


@pytest.mark.parametrize("res", ["320x240", "640x480"])
def test_supersampled_window_centre_near_image_centre(sim, sim640, res):
    """Cameras fixating the hand (the servo regime): the k = 8 coverage-weighted centre is the
    projection of the hand point within 0.02 px."""
    s = sim if res == "320x240" else sim640
    rng = np.random.default_rng(4)
    half = 12 * s.camera.width // 320
    errors = []
    for _ in range(8):
        j = random_fit_joints(rng)
        s.reset(j)
        P = s.hand_position()
        s.reset(j, fixation_angles(s.geometry, P) + rng.uniform(-0.02, 0.02, 3))
        for side in ("left", "right"):
            uv = s.project(side, P)
            u0, v0 = (np.round(uv).astype(int) - half).tolist()
            win = s.render_window(side, u0, v0, 2 * half + 1, 2 * half + 1, k=8)
            errors.append(np.linalg.norm(weighted_centre(coverage(win, "hand"), u0, v0) - uv))
    assert max(errors) < 0.02, f"max error {max(errors):.4f} px at {res}"


def test_supersampled_window_off_axis_is_the_exact_sphere_image(sim640):
    """Off axis the centre moves away from the projection by the perspective bias of a sphere's
    image; the rendered centre equals the exact ellipse centre within 0.02 px."""
    s = sim640
    rng = np.random.default_rng(5)
    errors, bias = [], []
    while len(errors) < 12:
        j = random_fit_joints(rng)
        s.reset(j)
        P = s.hand_position()
        s.reset(j, fixation_angles(G640, P) + rng.uniform(-0.45, 0.45, 3))
        side = ("left", "right")[len(errors) % 2]
        uv = s.project(side, P)
        if not (40 < uv[0] < 600 and 40 < uv[1] < 440):
            continue
        u0, v0 = (np.round(uv).astype(int) - 20).tolist()
        win = s.render_window(side, u0, v0, 41, 41, k=8)
        c = weighted_centre(coverage(win, "hand"), u0, v0)
        exact = sphere_image_centre(s, side, P, HAND_RADIUS)
        errors.append(np.linalg.norm(c - exact))
        bias.append(np.linalg.norm(exact - uv))
    assert max(errors) < 0.02, f"max error {max(errors):.4f} px"
    assert max(bias) > 0.02, "the sample should include off-axis poses with a visible bias"


def test_coverage_is_exact_for_mixtures():
    hand, ring = np.array(HAND_RGB, float), np.array(TARGET_RGB, float)
    grey, bg = np.array(ARM_RGB, float), np.array(BACKGROUND_RGB, float)
    pix = (0.3 * hand + 0.2 * ring + 0.1 * grey + 0.4 * bg)[None, None]
    assert coverage(pix, "hand")[0, 0] == pytest.approx(0.3)
    assert coverage(pix, "target")[0, 0] == pytest.approx(0.2)


def test_arm_hides_no_marker_in_the_fitting_region():
    """With and without the arm drawn: the hand marker, and the ring at convergence, keep their
    area over the fitting region (j0 = 0, j1 20..60, j2 60..100 deg) and the paper's scenario points."""
    with HandEyeSim(G320) as s, HandEyeSim(G320, draw_arm=False) as ref:
        joints = [np.radians(j) for j in FIT_REGION_DEG] + [inverse(p, G320.Lu, G320.Lf)
                                                           for p in SCENARIO_POINTS]
        for j in joints:
            s.reset(j)
            P = s.hand_position()
            a = fixation_angles(G320, P)
            for x in (s, ref):
                x.reset(j, a, target=P)
            for side in ("left", "right"):
                u, v = (np.round(s.project(side, P)).astype(int) - 16).tolist()
                A, B = (x.render_window(side, u, v, 33, 33, k=2) for x in (s, ref))
                for marker in ("hand", "target"):
                    a_with, a_without = coverage(A, marker).sum(), coverage(B, marker).sum()
                    assert a_without > 5
                    assert a_with > 0.99 * a_without, f"arm hides {marker} at {np.degrees(j)}"


def test_cluttered_lit_scene_is_seeded():
    imgs = []
    for seed in (0, 0, 1):
        with HandEyeSim(G320, scene="cluttered", lighting="lit", seed=seed) as s:
            j = np.radians([0, 40, 80])
            s.reset(j)
            P = s.hand_position()
            s.reset(j, fixation_angles(G320, P), target=P + [0.0, 0.0, 0.05])
            imgs.append(s.render("left"))
    assert np.array_equal(imgs[0], imgs[1]) and not np.array_equal(imgs[0], imgs[2])
    img = imgs[0].astype(int)
    assert len(np.unique(imgs[0].reshape(-1, 3), axis=0)) > 50       # shaded, cluttered
    assert np.mean(np.all(img == BACKGROUND_RGB, axis=-1)) < 0.7     # floor and table in view
    assert (img[..., 0] - img[..., 2] > 100).sum() > 5                # the hand still shows


def test_egl_renderer_draws_the_same_projection():
    """The EGL plugin (software Mesa here) needs no half-pixel shift; its colours are lit."""
    rng = np.random.default_rng(6)
    with HandEyeSim(G320, renderer="egl") as s:
        s.reset(np.radians([0, 40, 80]), (0.0, 0.0, -0.7))
        assert np.all(s.render("left") == np.array(s.background_rgb, dtype=np.uint8))
        errors = []
        for _ in range(4):
            j = random_fit_joints(rng)
            s.reset(j)
            P = s.hand_position()
            s.reset(j, fixation_angles(G320, P) + rng.uniform(-0.3, 0.3, 3))
            for side in ("left", "right"):
                img = s.render(side).astype(int)
                v, u = np.nonzero(img[..., 0] - img[..., 2] > 128)
                errors.append(np.linalg.norm([u.mean(), v.mean()] - s.project(side, P)))
    assert max(errors) < 0.3, f"EGL centre error {max(errors):.3f} px"


def test_bad_arguments_raise_plant_errors(sim):
    with pytest.raises(PlantError):
        sim.render("middle")
    with pytest.raises(PlantError):
        sim.render_window("left", 0, 0, 10, 10, k=0)
    with pytest.raises(PlantError):
        sim.set_joint_velocities([1.0, 2.0])
    with pytest.raises(PlantError):
        HandEyeSim(renderer="vulkan")


def test_import_and_render_are_silent():
    code = ("from lvs.plant.sim import HandEyeSim\n"
            "with HandEyeSim() as s:\n    s.step_frame(); s.render('left')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""


def test_rate_within_limits_by_numbers_is_the_clip_rule():
    """The pans' and the neck's rate limit (numbers for a few joints) equals its array form,
    clip(w, min((-limit - a)/dt, 0), max((limit - a)/dt, 0)), bit for bit, at and past the
    limits too."""
    from lvs.plant.interface import rate_within_limits
    rng = np.random.default_rng(8)
    limit, dt = 0.8, 1 / 30
    for _ in range(2000):
        w, a = rng.normal(0, 3, 2), rng.uniform(-1, 1, 2)
        a[rng.random(2) < 0.2] = limit
        want = np.clip(w, np.minimum((-limit - a) / dt, 0.0), np.maximum((limit - a) / dt, 0.0))
        assert rate_within_limits(w, a, limit, dt).tobytes() == want.tobytes()
    assert float(rate_within_limits(5.0, limit, limit, dt)) == 0.0  # at the limit, outward: stop
    assert float(rate_within_limits(-5.0, limit, limit, dt)) == -5.0
