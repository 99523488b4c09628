"""Geometry, eq (1) kinematics and eq (2)-(4) binocular geometry against independent truths."""

import math

import numpy as np
import pytest

from lvs.model.binocular import (
    T_matrix,
    angles_from_binocular,
    binocular_error,
    binocular_from_image,
    binocular_from_point,
    point_from_binocular,
)
from lvs.model.camera import CameraParameters, project, stereo_poses
from lvs.model.geometry import Geometry, GeometryError
from lvs.model.kinematics import UnreachableError, forward, inverse, jacobian

G = Geometry()
rng = np.random.default_rng(0)


def random_joints(n, planar=False):
    lo = np.radians([-40, 10, 30])
    hi = np.radians([40, 80, 130])
    j = rng.uniform(lo, hi, size=(n, 3))
    if planar:
        j[:, 0] = 0
    return j


def test_forward_matches_geometric_construction():
    # Independent construction: rotate the planar two-link chain about the x axis by j0.
    for j in random_joints(50):
        elbow = G.Lu * np.array([math.cos(j[1]), math.sin(j[1])])
        hand2 = elbow + G.Lf * np.array([math.cos(j[1] + j[2]), math.sin(j[1] + j[2])])
        # planar chain in the (x, z) plane, then rotate about x: z -> (y, z) = zt (sin j0, cos j0)
        c, s = math.cos(j[0]), math.sin(j[0])
        expected = np.array([hand2[0], s * hand2[1], c * hand2[1]])
        assert np.allclose(forward(j, G.Lu, G.Lf), expected, atol=1e-12)
        assert np.linalg.norm(forward(j, G.Lu, G.Lf)) <= G.Lu + G.Lf


def test_inverse_round_trip_within_1e_9_rad():
    j = random_joints(500)
    back = inverse(forward(j, G.Lu, G.Lf), G.Lu, G.Lf)
    assert np.max(np.abs(back - j)) < 1e-9


def test_inverse_refuses_unreachable():
    with pytest.raises(UnreachableError, match="out of the arm's reach"):
        inverse(np.array([0.0, 0.0, 0.7]), G.Lu, G.Lf)


def test_jacobian_matches_finite_differences():
    h = 1e-6
    for j in random_joints(20):
        J = jacobian(j, G.Lu, G.Lf)
        fd = np.column_stack([(forward(j + h * e, G.Lu, G.Lf) - forward(j - h * e, G.Lu, G.Lf)) / (2 * h)
                              for e in np.eye(3)])
        assert np.allclose(J, fd, atol=1e-8)


def test_eq3_inverts_eq2_within_1e_6_mm():
    P = forward(random_joints(500), G.Lu, G.Lf)
    V = binocular_from_point(P, G.head, G.E)
    assert np.max(np.abs(point_from_binocular(V, G.head, G.E) - P)) * 1e3 < 1e-6


def test_fixating_cameras_see_the_point_at_the_image_centre():
    for P in forward(random_joints(20), G.Lu, G.Lf):
        alpha = angles_from_binocular(binocular_from_point(P, G.head, G.E))
        for o_M_c in stereo_poses(alpha, G.head, G.E):
            assert np.allclose(project(o_M_c, P), 0.0, atol=1e-12)


def test_eq4_atan_form_is_exact_in_the_epipolar_plane_and_angles_cancel():
    # point in the epipolar plane of the tilted head, cameras pointed off it by a few degrees
    P = forward(np.radians([0.0, 40.0, 80.0]), G.Lu, G.Lf)
    V_true = binocular_from_point(P, G.head, G.E)
    alpha = angles_from_binocular(V_true) + np.radians([3.0, -2.0, 0.0])
    L, R = stereo_poses(alpha, G.head, G.E)
    xl, yl = project(L, P)
    xr, yr = project(R, P)
    I = np.array([xl, xr, yl, yr])
    assert np.max(np.abs(np.degrees(binocular_from_image(I, alpha, "atan") - V_true))) < 1e-6
    assert np.max(np.abs(np.degrees(binocular_from_image(I, alpha, "linear") - V_true))) < 0.05
    # the difference of two points needs no camera angle: eq (4) applied to both with the angles
    I2 = I + np.array([0.01, 0.012, -0.02, -0.019])
    e = binocular_from_image(I2, alpha, "atan") - binocular_from_image(I, alpha, "atan")
    assert np.allclose(binocular_error(I2, I, "atan"), e, atol=1e-15)


def test_T_matrix_is_the_linear_form():
    I, Id = rng.normal(0, 0.05, 4), rng.normal(0, 0.05, 4)
    assert np.allclose(T_matrix() @ (I - Id), binocular_error(I, Id, "linear"))
    cam = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
    Ipx = I * cam.px
    Idpx = Id * cam.px
    assert np.allclose(T_matrix(cam.px) @ (Ipx - Idpx), binocular_error(I, Id, "linear"))


def test_camera_parameters_from_sensor_and_fov():
    cam = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))
    assert (cam.px, cam.py, cam.u0, cam.v0) == pytest.approx((200.0, 200.0, 159.5, 119.5))
    assert CameraParameters.from_fov(math.radians(G.fov_deg[0]), (320, 240)).px == pytest.approx(200.0)
    uv = rng.uniform(0, 320, (10, 2))
    assert np.allclose(cam.meter_to_pixel(cam.pixel_to_meter(uv)), uv)


def test_geometry_overrides_by_cli_names():
    g = Geometry().with_overrides(["W_mm=-160", "baseline_mm=65", "resolution=640x480",
                                   "sensor_mm=4.8x3.6"])
    assert (g.W, g.baseline, g.resolution) == (pytest.approx(-0.16), pytest.approx(0.065), (640, 480))
    assert Geometry.from_cli_dict(g.to_cli_dict()) == g
    for bad, msg in [("W=1", "unknown geometry key"), ("W_mm", "KEY=VALUE"),
                     ("W_mm=abc", "not a valid value"), ("W_mm=nan", "not a valid value"),
                     ("resolution=320", "WxH"), ("Lu_mm=-5", "positive"),
                     ("resolution=5x5", "out of range")]:
        with pytest.raises(GeometryError, match=msg):
            Geometry().with_overrides([bad])
