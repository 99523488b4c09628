"""The coloured-marker tracker rejects achromatic blobs (issue 13): greys, black and white
are never a coloured marker, in BlobTracker, in `lvs track` and in the servo's StereoTracker."""

import cv2
import numpy as np
import pytest

from lvs import cli
from lvs.model.camera import CameraParameters
from lvs.vision import synthetic as syn
from lvs.vision.blob import BlobTracker, FeatureLostError
from lvs.vision.stereo import StereoTracker

SIZE = (160, 120)
WHITE = (255, 255, 255)


def _frame(layers, background=WHITE):
    return syn.to_uint8(syn.compose(SIZE, background, layers))


@pytest.mark.parametrize("color", ["hand", "target"])
def test_grey_disc_on_white_is_no_marker(color):
    img = _frame([(syn.disc(SIZE, (80.3, 60.7), 8.0), (60, 60, 60))])
    with pytest.raises(FeatureLostError):
        BlobTracker(color).track(img)


@pytest.mark.parametrize("r", [4.0, 9.0, 15.0])
@pytest.mark.parametrize("blur", [0.0, 1.5])
def test_black_dot_on_white_is_no_red_marker(r, blur):
    img = syn.compose(SIZE, WHITE, [(syn.disc(SIZE, (50.3, 60.2), r), (0, 0, 0))])
    with pytest.raises(FeatureLostError):
        BlobTracker("hand").track(syn.to_uint8(syn.blur(img, blur) if blur else img))


def test_a_red_marker_beside_a_black_dot_is_found_exactly():
    img = _frame([(syn.disc(SIZE, (50.0, 60.0), 9.0), (0, 0, 0)),
                  (syn.disc(SIZE, (110.4, 60.2), 6.0), (255, 0, 0))])
    b = BlobTracker("hand").track(img)
    assert np.hypot(b.u - 110.4, b.v - 60.2) < 0.02


def test_grey_bar_over_a_red_disc_is_not_merged():
    c, r = np.array([80.3, 60.7]), 8.0
    bar = syn.capsule(SIZE, (c[0] + 4, c[1] - 22), (c[0] + 4, c[1] + 22), 2.0)
    img = _frame([(syn.disc(SIZE, c, r), (255, 0, 0)), (bar, (60, 60, 60))])
    b = BlobTracker("hand").track(img)
    u0, v0, w, h = b.bbox
    assert h <= 2 * r + 1 and w <= 2 * r + 1, b.bbox  # the bar (45 px long) is not in the blob
    assert u0 >= c[0] - r - 1 and v0 >= c[1] - r - 1
    assert b.partial  # occluded: its centre is flagged as possibly biased


def test_stereo_tracker_ignores_a_grey_disc():
    img = _frame([(syn.disc(SIZE, (80.0, 60.0), 8.0), (60, 60, 60))], background=(128, 128, 128))
    tr = StereoTracker(CameraParameters.from_fov(1.0, SIZE), hand_shape="disc")
    with pytest.raises(FeatureLostError):
        tr.trackers[("hand", "left")].track(img)


def test_a_grey_colour_is_refused():
    with pytest.raises(ValueError, match="grey"):
        BlobTracker("200,200,200")


@pytest.mark.parametrize("color", ["hand", "target"])
def test_lvs_track_does_not_find_a_grey_disc(tmp_path, monkeypatch, capsys, color):
    monkeypatch.setattr(cli, "COMMANDS", {"track": "track"})
    path = tmp_path / "grey.png"
    cv2.imwrite(str(path), _frame([(syn.disc(SIZE, (80.3, 60.7), 8.0), (60, 60, 60))]))
    assert cli.main(["track", str(path), "--color", color]) == 1
    assert "no blob" in capsys.readouterr().err
