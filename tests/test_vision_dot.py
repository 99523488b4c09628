"""vpDot2-style grey-level and colour dots on synthetic frames with exactly known centres."""

import numpy as np
import pytest

from lvs.vision import synthetic as syn
from lvs.vision.dot import (
    DotParameters,
    DotTracker,
    FeatureLostError,
    find_dots,
    grey_level_bounds,
    search_dots_in_area,
)

SIZE = (160, 120)


def _grey(img):
    return syn.to_uint8(img)[:, :, 0]


def test_grey_level_bounds_follow_vispformula():
    # I = 255 x^1.5 -> x = (I/255)^(2/3); bounds 255 (x -+ 0.2)^1.5 at p = 0.8
    lo, hi = grey_level_bounds(255 * 0.6 ** 1.5, 0.8)
    assert lo[0] == pytest.approx(255 * 0.4 ** 1.5) and hi[0] == pytest.approx(255 * 0.8 ** 1.5)
    lo, hi = grey_level_bounds(10.0, 0.8)  # a dark dot: the lower bound clips to 0
    assert lo[0] == 0.0 and 0 < hi[0] < 80
    lo, hi = grey_level_bounds(250.0, 0.01)  # precision clamped to 0.05
    assert lo[0] == pytest.approx(255 * ((250 / 255) ** (2 / 3) - 0.95) ** 1.5) and hi[0] == 255.0


@pytest.mark.parametrize("dot, background", [(30, 220), (230, 40)])
@pytest.mark.parametrize("sigma, tol", [(0.0, 0.05), (5.0, 0.2)])
def test_centre_rms_radii_3_to_30(dot, background, sigma, tol):
    rng = np.random.default_rng(int(sigma) * 7 + dot)
    err = []
    for _ in range(60):
        r = rng.uniform(3, 30)
        c = np.array([rng.uniform(r + 4, SIZE[0] - r - 5), rng.uniform(r + 4, SIZE[1] - r - 5)])
        img = syn.compose(SIZE, (background,) * 3, [(syn.disc(SIZE, c, r), (dot,) * 3)])
        if sigma:
            img = syn.add_noise(img, sigma, rng, grey=True)
        d = DotTracker().init(_grey(img), np.rint(c))
        err.append(d.center - c)
        found = find_dots(_grey(img))
        assert len(found) == 1 and np.hypot(*(found[0].center - c)) < 4 * tol
    rms = float(np.sqrt((np.array(err) ** 2).sum(axis=1).mean()))
    assert rms <= tol


def test_moments_of_an_ellipse():
    c, axes, ang = (80.3, 60.6), (20.0, 9.0), np.radians(30.0)
    img = _grey(syn.compose(SIZE, (200,) * 3, [(syn.ellipse(SIZE, c, axes, ang), (20,) * 3)]))
    d = DotTracker().init(img, (80, 60))
    a2, b2 = axes[0] ** 2 / 4, axes[1] ** 2 / 4  # variances of a uniform ellipse
    cs, sn = np.cos(ang), np.sin(ang)
    assert d.m00 == pytest.approx(np.pi * axes[0] * axes[1], rel=0.01)
    assert (d.m10 / d.m00, d.m01 / d.m00) == pytest.approx((d.u, d.v))
    assert d.mu20 / d.m00 == pytest.approx(a2 * cs * cs + b2 * sn * sn + 1 / 12, rel=0.02)
    assert d.mu02 / d.m00 == pytest.approx(a2 * sn * sn + b2 * cs * cs + 1 / 12, rel=0.02)
    assert d.mu11 / d.m00 == pytest.approx((a2 - b2) * cs * sn, rel=0.02)
    assert np.hypot(d.u - c[0], d.v - c[1]) < 0.01


def test_colour_dot_and_init_refusals():
    layers = [(syn.disc(SIZE, (50.4, 40.2), 8.0), (220, 30, 30)),
              (syn.disc(SIZE, (110.0, 70.0), 8.0), (30, 30, 220))]
    img = syn.to_uint8(syn.compose(SIZE, (255, 255, 255), layers))
    d = DotTracker().init(img, (50, 40))
    assert np.hypot(d.u - 50.4, d.v - 40.2) < 0.02
    assert len(d.level) == 3 and d.level[0] > 200 and d.level[2] < 60
    with pytest.raises(FeatureLostError, match="not a dot"):
        DotTracker().init(img, (5, 5))  # the white background: no dot
    with pytest.raises(ValueError, match="outside"):
        DotTracker().init(img, (500, 5))
    bar = [(syn.capsule(SIZE, (20, 60), (140, 62), 3.0), (0,) * 3)]
    bar = syn.to_uint8(syn.compose(SIZE, (255,) * 3, bar))
    with pytest.raises(FeatureLostError, match="ellipse"):
        DotTracker(DotParameters(ellipsoid_shape_precision=0.9)).init(bar[:, :, 0], (80, 61))


def test_search_dots_in_area_finds_every_similar_dot():
    centres = [(30.2, 30.7), (80.5, 30.1), (130.9, 30.4), (30.3, 90.6), (80.8, 90.2)]
    layers = [(syn.disc(SIZE, c, 7.0), (20,) * 3) for c in centres]
    layers += [(syn.disc(SIZE, (130.0, 90.0), 16.0), (20,) * 3),  # much larger: not similar
               (syn.disc(SIZE, (105.0, 60.0), 7.0), (235,) * 3)]   # light on the light paper: invisible
    img = _grey(syn.compose(SIZE, (200,) * 3, layers))
    ref = DotTracker().init(img, (30, 31))
    dots = search_dots_in_area(img, ref)
    assert len(dots) == 5
    got = sorted((round(d.u, 1), round(d.v, 1)) for d in dots)
    assert np.allclose(got, sorted(centres), atol=0.05)
    assert len(search_dots_in_area(img, ref, area=(0, 0, 110, 60))) == 2
    assert len(find_dots(img, same_kind=True)) == 5
    assert len(find_dots(img)) == 6  # every dot that passes, the large one too


def test_tracking_follows_fast_motion_gates_a_neighbour_and_raises_when_lost():
    rng = np.random.default_rng(3)
    c = np.array([40.0, 60.0])
    tr = DotTracker()
    path = [c + [k * 2.0 + rng.uniform(-0.3, 0.3), 0.0] for k in range(15)]
    path[8] = path[8] + [12.0, -9.0]  # a jerk of 15 px, then back on the path
    for k, p in enumerate(path):
        img = _grey(syn.compose(SIZE, (40,) * 3, [(syn.disc(SIZE, p, 7.0), (230,) * 3)]))
        d = tr.init(img, np.rint(p)) if k == 0 else tr.track(img)
        if k == 8:  # outside the gate: flagged, not taken; the centre is the prediction
            assert d.flags == ("jump",) and np.hypot(*(d.center - (path[7] + [2.0, 0.0]))) < 0.6
            continue
        assert not d.flags and np.hypot(*(d.center - p)) < 0.05, k
    # the dot vanishes, a similar one appears 3 dot sizes away: flagged, never taken
    last = path[-1] + [2.0, 0.0]
    img = _grey(syn.compose(SIZE, (40,) * 3, [(syn.disc(SIZE, last + [0, 45.0], 7.0), (230,) * 3)]))
    for _ in range(tr.max_coast):
        assert tr.track(img).flags in (("jump",), ("coasted",))
    with pytest.raises(FeatureLostError):
        tr.track(img)
