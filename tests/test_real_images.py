"""The dot tracker on real camera frames (ViSP's data; read in place, never copied here).

No ground truth comes with these images: each test derives its own reference — a centroid of
a threshold from the dot's own histogram (Otsu), a grid's homography, the dots' known number.
"""

import cv2
import numpy as np
import pytest
from _realdata import real

from benchmarks.real_images import MIRE2_INIT, otsu_centroid
from lvs.vision.dot import DotTracker, find_dots
from lvs.vision.grid import homography_rms, order_grid


def test_mire2_all_501_frames_five_dots():
    d = real("visp-mire2")
    frames = [cv2.imread(str(d / f"image.{k:04d}.png"), cv2.IMREAD_GRAYSCALE) for k in range(1, 502)]
    trackers = [DotTracker() for _ in MIRE2_INIT]
    track = np.zeros((len(frames), len(MIRE2_INIT), 2))
    flagged = {}
    for k, img in enumerate(frames):
        for j, tr in enumerate(trackers):
            dot = tr.init(img, MIRE2_INIT[j]) if k == 0 else tr.track(img)  # raises if lost
            assert "coasted" not in dot.flags, f"dot {j} coasted at frame {k}"
            if dot.flags:
                flagged[k, j] = dot.flags
            track[k, j] = dot.center
    # image.0201 is a 6.6-14.8 px step of the whole board within one frame (then the motion
    # goes on at ~0.5 px/frame): outside the gate, it is flagged jump there and nowhere else;
    # the next frame agrees with that step and the track restarts on it
    assert {k for k, _ in flagged} <= {200, 201}
    assert all(f in (("jump",), ("reacquired",)) for f in flagged.values())
    assert sum(f == ("jump",) for f in flagged.values()) >= 3
    halves = [45] + [12] * 4  # the disc is ~55 px wide, the dots ~15
    ok = [k for k in range(len(frames)) if k != 200]  # at image.0201 a jump's centre is the prediction
    err = np.array([[np.hypot(*(otsu_centroid(frames[k], track[k, j], halves[j]) - track[k, j]))
                     for j in range(len(MIRE2_INIT))] for k in ok])
    assert np.median(err) <= 0.2 and np.percentile(err, 95) <= 0.5, (np.median(err), np.percentile(err, 95))
    for j in range(len(MIRE2_INIT)):  # per dot as well
        assert np.median(err[:, j]) <= 0.2 and np.percentile(err[:, j], 95) <= 0.5, j
    step = np.hypot(*np.diff(track, axis=0).transpose(2, 0, 1))  # (frames - 1, dots)
    # the real jumps at image.0002-0004 were followed (every other frame's centre agrees with
    # the independent one, so the steps are the board's); image.0201's across two frames
    assert step[0:3].max() >= 8.0
    assert np.all(np.hypot(*(track[201] - track[199]).T) >= 6.0)


def test_mire2_frame1_whole_frame_search():
    img = cv2.imread(str(real("visp-mire2") / "image.0001.png"), cv2.IMREAD_GRAYSCALE)
    dropped = []
    dots = find_dots(img, dropped=dropped)
    # the four dots and the disc pass, and some clutter of dot-like shape; the rest is dropped
    # with its reason (the background's large regions, the clutter's shapes)
    near = [min(np.hypot(*(x.center - np.array(p))) for x in dots) for p in MIRE2_INIT]
    assert max(near) < 2.0 and len(dropped) >= 10
    assert any("not an ellipse" in why for _, why in dropped)
    assert any("max-area-fraction" in why for _, why in dropped)
    best = find_dots(img, expect=5)  # the five best: exactly the board's
    assert len(best) == 5
    got = sorted(map(tuple, np.rint([x.center for x in best]).astype(int)))
    assert np.abs(np.array(got) - np.array(sorted(MIRE2_INIT))).max() <= 2


@pytest.mark.parametrize("folder, pattern", [("visp-grid36", "grid36-*.png"),
                                             ("visp-circles", "circles-*.jpg")])
def test_grids_36_dots_and_homography_rms(folder, pattern):
    paths = sorted(real(folder).glob(pattern))
    assert len(paths) >= 4
    for p in paths:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        dots = find_dots(img)
        assert len(dots) == 36, p.name
        ordered = order_grid(np.array([x.center for x in dots]), 6, 6)
        assert homography_rms(ordered, 6, 6) <= 0.35, p.name


def test_blob_tutorial_target_has_four_dots():
    img = cv2.imread(str(real("visp-blob") / "target.pgm"), cv2.IMREAD_GRAYSCALE)
    dots = find_dots(img)
    assert len(dots) == 4
    for x in dots:  # dark dots on light paper, whole, of one size
        assert x.level[0] < x.background[0] - 50 and not x.flags
    areas = [x.area for x in dots]
    assert max(areas) < 1.2 * min(areas)
