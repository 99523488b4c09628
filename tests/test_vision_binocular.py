"""Eq (4) from image features plus true camera angles against eq (2); truth by projection."""

import numpy as np

from lvs.model.binocular import (
    angles_from_binocular,
    binocular_error,
    binocular_from_image,
    binocular_from_point,
)
from lvs.model.camera import CameraParameters, project, stereo_poses

HEAD = np.array([-0.2, -0.2, 0.0])
E = 0.035
CAM = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))


def _features(P, alpha):
    Ml, Mr = stereo_poses(alpha, HEAD, E)
    (xl, yl), (xr, yr) = project(Ml, P), project(Mr, P)
    return np.array([xl, xr, yl, yr])


def _near_fixation(rng, max_pan, du_px, dv_px):
    """A point, and camera angles that put it within (du, dv) px of both image centres."""
    while True:
        P = HEAD + np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.05, 0.3), rng.uniform(0.25, 0.6)])
        V = binocular_from_point(P, HEAD, E)
        a = angles_from_binocular(V)
        if np.abs(a[:2]).max() <= max_pan:
            break
    off = np.r_[rng.uniform(-du_px, du_px, 2), rng.uniform(-dv_px, dv_px)] / CAM.px
    return P, V, a + off


def test_linear_form_near_image_centre_within_0_05_deg():
    """Within 10 px across and 2 px up/down of the image centre, pans up to 20 deg."""
    rng = np.random.default_rng(30)
    worst = 0.0
    for _ in range(300):
        P, V, alpha = _near_fixation(rng, np.radians(20), 10.0, 2.0)
        I = _features(P, alpha)
        worst = max(worst, np.degrees(np.abs(binocular_from_image(I, alpha, "linear") - V)).max())
    assert worst < 0.05


def test_off_epipolar_coupling_is_the_limit_of_eq4():
    """Off the epipolar plane eq (4) errs in tilt by ~(1 - cos alpha) * d_delta, in either form.

    A point d_delta off the cameras' tilt is seen at y = tan(d_delta) cos(alpha) by a camera
    panned by alpha; eq (4) reads atan(y) as the tilt offset. This, not tan^-1(x) ~ x, is what
    bounds the linear form's accuracy away from the image centre's row.
    """
    rng = np.random.default_rng(33)
    for _ in range(50):
        P, V, alpha = _near_fixation(rng, np.radians(35), 0.0, 20.0)
        I = _features(P, alpha)
        err = binocular_from_image(I, alpha, "atan")[2] - V[2]
        d = V[2] - alpha[2]
        predicted = 0.5 * sum(np.arctan(np.tan(d) * np.cos(a)) - d for a in alpha[:2])
        assert abs(err - predicted) < 0.02 * abs(predicted) + 1e-9


def test_atan_form_exact_in_the_epipolar_plane():
    rng = np.random.default_rng(31)
    worst = 0.0
    for _ in range(300):
        P = HEAD + np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.05, 0.3), rng.uniform(0.25, 0.6)])
        V = binocular_from_point(P, HEAD, E)
        alpha = angles_from_binocular(V) + np.r_[rng.uniform(-0.3, 0.3, 2), 0.0]  # tilt on the point
        I = _features(P, alpha)
        assert np.abs(I[2:]).max() < 1e-12  # P is in the epipolar plane of both cameras
        worst = max(worst, np.degrees(np.abs(binocular_from_image(I, alpha, "atan") - V)).max())
    assert worst < 1e-6


def test_servo_error_from_images_alone_equals_difference_of_V():
    rng = np.random.default_rng(32)
    Pt = HEAD + np.array([0.05, 0.1, 0.4])
    d = Pt - HEAD
    Ph = HEAD + np.array([d[0] + 0.01, 0.97 * d[1], 0.97 * d[2]])  # same tilt plane, nearer
    alpha = angles_from_binocular(binocular_from_point(Pt, HEAD, E)) + np.r_[rng.uniform(-0.05, 0.05, 2), 0]
    e = binocular_error(_features(Ph, alpha), _features(Pt, alpha), "atan")
    # same tilt plane: exact; the camera angles cancel
    e_true = binocular_from_point(Ph, HEAD, E) - binocular_from_point(Pt, HEAD, E)
    assert np.degrees(np.abs(e - e_true)).max() < 1e-6
