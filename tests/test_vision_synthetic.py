"""The synthetic frame generator itself: coverage, centres, 3-D conics, seeding."""

import numpy as np

from lvs.model.camera import CameraParameters, project, stereo_poses
from lvs.vision import synthetic as syn

SIZE = (320, 240)


def _moments(cov):
    vv, uu = np.mgrid[0:cov.shape[0], 0:cov.shape[1]]
    m = cov.sum()
    return m, np.array([(cov * uu).sum() / m, (cov * vv).sum() / m])


def test_disc_coverage_has_exact_area_and_centre():
    rng = np.random.default_rng(40)
    for _ in range(20):
        r = rng.uniform(2, 20)
        c = rng.uniform(25, 200, 2)
        m, cen = _moments(syn.disc(SIZE, c, r))
        assert abs(m - np.pi * r * r) < 0.02 * r
        assert np.abs(cen - c).max() < 0.005


def test_ellipse_and_annulus():
    m, cen = _moments(syn.ellipse(SIZE, (100.3, 90.6), (12.0, 5.0), 0.4))
    assert abs(m - np.pi * 60) < 0.1 and np.abs(cen - (100.3, 90.6)).max() < 0.005
    m, cen = _moments(syn.annulus(SIZE, (150.2, 120.9), 8.0, 10.0))
    assert abs(m - np.pi * 36) < 0.1 and np.abs(cen - (150.2, 120.9)).max() < 0.005


def test_sphere_conic_is_tangent_to_the_projected_sphere():
    cam = CameraParameters.from_fov(np.radians(77), SIZE)
    head = np.array([-0.2, -0.2, 0.0])
    Ml, _ = stereo_poses([0.2, 0.1, 0.3], head, 0.035)
    S, rho = head + np.array([0.12, 0.15, 0.4]), 0.02
    C = syn.sphere_conic(cam, Ml, S, rho)
    # points on the sphere's limb seen from the camera centre project onto the conic
    Sc = (S - Ml[:3, 3]) @ Ml[:3, :3]
    d = Sc / np.linalg.norm(Sc)
    e1 = np.cross(d, [0, 1, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    D = np.linalg.norm(Sc)
    for t in np.linspace(0, 2 * np.pi, 7):
        ring = np.cos(t) * e1 + np.sin(t) * e2
        limb_c = Sc - rho ** 2 / D * d + rho * np.sqrt(1 - rho ** 2 / D ** 2) * ring
        P = Ml[:3, :3] @ limb_c + Ml[:3, 3]
        uv = cam.meter_to_pixel(project(Ml, P))
        p = np.r_[uv, 1.0]
        g = C @ p
        assert abs(p @ g) / np.hypot(*g[:2]) / 2 < 1e-6  # first-order distance [px]


def test_noise_is_seeded():
    img = syn.compose(SIZE, (128, 128, 128), [])
    a = syn.add_noise(img, 5.0, np.random.default_rng(1))
    b = syn.add_noise(img, 5.0, np.random.default_rng(1))
    assert np.array_equal(a, b) and abs(float(np.std(a - img)) - 5.0) < 0.1
