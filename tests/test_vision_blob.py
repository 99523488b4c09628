"""Blob tracker against synthetic frames with exactly known centres (issue 3, Done-when lines)."""

import numpy as np
import pytest

from lvs.vision import synthetic as syn
from lvs.vision.blob import BlobTracker, FeatureLostError, parse_color
from lvs.vision.segment import coverage_map

SIZE = (320, 240)
RED, GREEN, GREY = (255, 0, 0), (0, 255, 0), (128, 128, 128)


def _rms_over_random_frames(sigma, n=500, seed=0):
    rng = np.random.default_rng(seed)
    err = []
    for _ in range(n):
        f = syn.random_disc_frame(rng, SIZE, (4.0, 20.0), sigma=sigma)
        b = BlobTracker("hand").track(f.image)
        assert not b.partial and not b.border
        err.append(b.center - f.center)
    err = np.array(err)
    return float(np.sqrt((err ** 2).sum(axis=1).mean()))


def test_centre_rms_clean_500_frames():
    assert _rms_over_random_frames(0.0) <= 0.05


def test_centre_rms_noise_sigma5_500_frames():
    assert _rms_over_random_frames(5.0, seed=1) <= 0.2


def test_partial_occlusion_by_other_blob_is_flagged_and_tracked():
    rng = np.random.default_rng(2)
    hidden_seen = []
    for _ in range(40):
        r = rng.uniform(6, 15)
        c = np.array([160.0, 120.0]) + rng.uniform(-1, 1, 2)
        red = syn.disc(SIZE, c, r)
        tr = BlobTracker("hand")
        tr.track(syn.to_uint8(syn.compose(SIZE, GREY, [(red, RED)])))  # running track, unoccluded
        ang = rng.uniform(0, 2 * np.pi)
        ro = rng.uniform(0.6 * r, 1.2 * r)
        goal = rng.uniform(0.01, 0.30)
        lo, hi = abs(r - ro), r + ro  # bisect the occluder's distance for the hidden fraction
        for _ in range(25):
            dist = 0.5 * (lo + hi)
            occ = syn.disc(SIZE, c + dist * np.array([np.cos(ang), np.sin(ang)]), ro)
            hidden = float((red * occ).sum() / red.sum())
            lo, hi = (dist, hi) if hidden > goal else (lo, dist)
        img = syn.to_uint8(syn.compose(SIZE, GREY, [(red, RED), (occ, GREEN)]))
        b = tr.track(img)
        assert b.partial, f"hidden {hidden:.0%} not flagged"
        hidden_seen.append(hidden)
    assert max(hidden_seen) > 0.25 and min(hidden_seen) < 0.03


def test_unoccluded_disc_next_to_nothing_is_not_partial():
    img = syn.to_uint8(syn.compose(SIZE, GREY, [(syn.disc(SIZE, (100.4, 90.2), 9.0), RED),
                                                (syn.disc(SIZE, (200.0, 90.0), 9.0), GREEN)]))
    b = BlobTracker("hand").track(img)
    assert not b.partial and not b.border


@pytest.mark.parametrize("center", [(3.0, 120.0), (316.5, 60.0), (150.0, 1.0), (150.0, 238.0), (0.0, 0.0)])
def test_border_discs_are_flagged(center):
    img = syn.to_uint8(syn.compose(SIZE, GREY, [(syn.disc(SIZE, center, 8.0), RED)]))
    b = BlobTracker("hand").track(img)
    assert b.border and b.partial


def test_distractor_does_not_capture_running_track():
    rng = np.random.default_rng(3)
    tr = BlobTracker("hand")
    c = np.array([60.0, 120.0])
    for k in range(60):
        c = c + np.array([2.0, 0.3])
        layers = [(syn.disc(SIZE, c, 8.0), RED)]
        if k >= 10:  # a same-coloured, same-sized distractor appears 45 px away
            layers.append((syn.disc(SIZE, c + np.array([0.0, 45.0]), 8.0), RED))
        img = syn.to_uint8(syn.add_noise(syn.compose(SIZE, GREY, layers), 3.0, rng))
        b = tr.track(img)
        assert np.hypot(*(b.center - c)) < 0.2


def test_brightness_change_and_blur():
    rng = np.random.default_rng(4)
    tr = BlobTracker("hand")
    for gain in (1.0, 0.8, 0.6, 0.45, 0.7, 1.2):
        c = np.array([150.0, 110.0]) + rng.uniform(-2, 2, 2)
        img = syn.compose(SIZE, GREY, [(syn.disc(SIZE, c, 10.0), RED)])
        img = syn.blur(syn.brightness(img, gain), 0.8)
        b = tr.track(syn.to_uint8(syn.add_noise(img, 2.0, rng)))
        assert np.hypot(*(b.center - c)) < 0.05


def test_shaded_sphere_is_tracked():
    """A lit red ball (Lambertian shading, dark limb on one side) is found near its centre."""
    c, r = np.array([140.3, 100.6]), 12.0
    cov = syn.disc(SIZE, c, r)
    vv, uu = np.mgrid[0:240, 0:320]
    x, y = (uu - c[0]) / r, (vv - c[1]) / r
    z = np.sqrt(np.clip(1 - x * x - y * y, 0, 1))
    shade = np.clip(0.35 + 0.65 * (-0.4 * x - 0.3 * y + 0.87 * z), 0.3, 1.0)
    img = GREY + cov[..., None] * (shade[..., None] * np.array(RED) - GREY)
    b = BlobTracker("hand").track(syn.to_uint8(img))
    assert np.hypot(*(b.center - c)) < 1.0


def test_window_mode_float32_with_origin_returns_full_image_coordinates():
    c = np.array([201.37, 77.81])
    full = syn.compose(SIZE, GREY, [(syn.disc(SIZE, c, 7.0), RED), (syn.disc(SIZE, (40, 40), 7.0), RED)])
    tr = BlobTracker("hand", image_size=SIZE)
    b0 = tr.track(syn.to_uint8(full), predicted=(200, 80))
    u0, v0, w, h = tr.window()
    assert u0 <= c[0] <= u0 + w and v0 <= c[1] <= v0 + h and w < 80
    win = full[v0:v0 + h, u0:u0 + w].astype(np.float32)
    b = tr.track(win, origin=(u0, v0))
    assert np.hypot(*(b.center - c)) < 0.005 and np.hypot(*(b0.center - c)) < 0.02
    assert not b.partial


def test_window_that_cuts_the_blob_is_flagged_and_next_window_grows():
    c = np.array([150.0, 120.0])
    full = syn.compose(SIZE, GREY, [(syn.disc(SIZE, c, 8.0), RED)])
    tr = BlobTracker("hand", image_size=SIZE)
    tr.track(full)
    w0 = tr.window()[2]
    b = tr.track(full[110:140, 145:175].astype(np.float32), origin=(145, 110))  # cut on the left
    assert b.partial and not b.border
    assert tr.window()[2] > w0


def test_lost_blob_raises_typed_error_and_window_grows():
    c = np.array([150.0, 120.0])
    tr = BlobTracker("hand", image_size=SIZE)
    tr.track(syn.to_uint8(syn.compose(SIZE, GREY, [(syn.disc(SIZE, c, 8.0), RED)])))
    w0 = tr.window()
    empty = np.full((240, 320, 3), 128, np.uint8)
    with pytest.raises(FeatureLostError):
        tr.track(empty)
    with pytest.raises(FeatureLostError):
        tr.track(empty[100:130, 130:160].astype(np.float32), origin=(130, 100))
    assert tr.window()[2] > w0[2]
    # a jump far away is found again by the grown search in a full frame
    img = syn.to_uint8(syn.compose(SIZE, GREY, [(syn.disc(SIZE, (40.0, 40.0), 8.0), RED)]))
    assert np.hypot(*(tr.track(img).center - (40.0, 40.0))) < 0.05


def test_size_validation_rejects_a_much_larger_blob():
    tr = BlobTracker("hand")
    tr.track(syn.to_uint8(syn.compose(SIZE, GREY, [(syn.disc(SIZE, (150, 120), 6.0), RED)])))
    with pytest.raises(FeatureLostError):
        tr.track(syn.to_uint8(syn.compose(SIZE, GREY, [(syn.disc(SIZE, (150, 120), 14.0), RED)])))


def test_coverage_map_is_exact_for_mixed_flat_colours():
    px = np.array([[[0.3 * 255 + 0.7 * 128, 0.7 * 128, 0.7 * 128]]])
    s, r = coverage_map(px, RED, GREY)
    assert abs(float(s[0, 0]) - 0.3) < 1e-5 and float(r[0, 0]) < 1e-4


def test_parse_color():
    assert parse_color("hand") == (255.0, 0.0, 0.0)
    assert parse_color("10,20,30") == (10.0, 20.0, 30.0)
    for bad in ("1,2", "red", "300,0,0"):
        with pytest.raises(ValueError):
            parse_color(bad)


def test_a_marker_colour_that_the_unmixing_explains_is_refused_by_name():
    """A hand colour on the line from the background to the other marker's colour (here half
    way: (235, 185, 115) between (230, 230, 230) and (240, 140, 0)) is all explained by that
    colour, so no score can see it: the refusal names the three colours and a colour that
    passes. A blue hand against the same orange ring is kept."""
    import re

    from lvs.vision.segment import _score_vector

    bg, ring = (230.0, 230.0, 230.0), (240.0, 140.0, 0.0)
    for grey in (False, True):
        named = r"\(235, 185, 115\).*\(240, 140, 0\).*\(230, 230, 230\)"
        with pytest.raises(FeatureLostError, match=named) as e:
            _score_vector((235.0, 185.0, 115.0), bg, (ring,), grey)
        # the colour it suggests passes the same test, with a score that ignores the ring
        suggested = tuple(float(x) for x in re.findall(r"e\.g\. \((\d+), (\d+), (\d+)\)", str(e.value))[0])
        dd, w = _score_vector(suggested, bg, (ring,), grey)
        assert dd >= 100 and abs(float(w @ (np.array(ring) - bg))) < 1e-6
    dd, w = _score_vector((0.0, 0.0, 255.0), bg, (ring,), True)
    assert dd > 0 and abs(float(w @ (np.array(ring) - bg))) < 1e-6  # the ring scores zero


def test_a_small_hand_inside_the_ring_in_plain_pixels_is_measured():
    """A 6-px hand drawn inside a ring 3.7 px away (plain pixels, antialiased, as a 320x240
    camera sees the 16 mm sphere in the 33/47 mm ring at 0.6 m): the ring's pixels lie within
    the blob's support, so it was taken for an occluder, and where too little outline stood
    clear of it the hand was an unreliable centroid in 58 of 100 frames (a plant without
    windows lost it). With a gap of background all round it is a whole sphere: reliable in at
    least 80 of 100 frames, each whole-sphere centre within 0.1 px of the drawn one."""
    import cv2

    from lvs.model.camera import CameraParameters

    cam = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))
    rng = np.random.default_rng(0)
    reliable, whole = 0, []
    for _ in range(100):
        c = np.round((150 + rng.uniform(0, 20, 2)) * 16).astype(int)  # 1/16 px, cv2's shift of 4
        img = np.full((240, 320, 3), 200, np.uint8)
        cv2.circle(img, tuple(c.tolist()), round(6.7 * 16), (255, 128, 0), 2, cv2.LINE_AA, 4)
        cv2.circle(img, tuple(c.tolist()), round(3.0 * 16), (30, 60, 220), -1, cv2.LINE_AA, 4)
        b = BlobTracker((30, 60, 220), shape="sphere", camera=cam, unmix=[(255, 128, 0)],
                        achromatic=True).track(img)
        reliable += b.reliable
        if b.method == "sphere":
            whole.append(float(np.hypot(b.u - c[0] / 16, b.v - c[1] / 16)))
    assert reliable >= 80 and whole and max(whole) < 0.1, (reliable, max(whole, default=None))
