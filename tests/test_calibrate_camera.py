"""`lvs calibrate-camera`: intrinsics from a dot grid, against a synthetic camera and ViSP's
real calibration images."""

import json

import numpy as np
import pytest
from _realdata import real

from lvs import cli
from lvs.model.camera import CameraParameters
from lvs.vision import synthetic as syn
from lvs.vision.intrinsics import calibrate_intrinsics, kdu_from_kud

SIZE = (320, 240)


def _main(monkeypatch, argv):
    monkeypatch.setattr(cli, "COMMANDS", {"calibrate-camera": "calibrate_camera"})
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code


def _look_at(position, target=(0.0, 0.0, 0.0)):
    """Camera pose (4x4, camera in the board's frame): z to the target, x right, y down."""
    p = np.asarray(position, float)
    z = np.asarray(target, float) - p
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    M[:3, 3] = p
    return M


def _grid_images(tmp_path, camera):
    import cv2
    paths = []
    poses = [(0.05, 0.02, -0.55), (-0.25, 0.05, -0.5), (0.2, -0.2, -0.5), (0.0, 0.25, -0.45)]
    for k, pos in enumerate(poses):
        M = _look_at(pos)
        layers = []
        for r in range(6):
            for c in range(6):
                centre = ((c - 2.5) * 0.034, (r - 2.5) * 0.034, 0.0)
                C = syn.circle_conic(camera, M, centre, (0.0, 0.0, 1.0), 0.011)
                layers.append((syn.conic(SIZE, C), (20, 20, 20)))
        img = syn.to_uint8(syn.compose(SIZE, (200, 200, 200), layers))
        paths.append(str(tmp_path / f"grid-{k}.png"))
        cv2.imwrite(paths[-1], img)
    return paths


def test_synthetic_camera_recovered(tmp_path, monkeypatch, capsys):
    truth = CameraParameters(300.0, 296.0, 161.3, 117.2, *SIZE)
    paths = _grid_images(tmp_path, truth)
    out = tmp_path / "cam.json"
    assert _main(monkeypatch, ["calibrate-camera", *paths, "--grid", "6x6", "--spacing-mm", "34",
                               "--out", str(out)]) == 0
    cam = json.loads(out.read_text())
    for key in ("px", "py", "u0", "v0", "kud", "kdu", "rms_px", "images", "resolution"):
        assert key in cam
    assert cam["resolution"] == list(SIZE) and len(cam["images"]) == 4
    # the dot centroids are not the circles' projected centres (up to ~0.1 px here): a small RMS
    assert cam["rms_px"] < 0.1
    assert abs(cam["px"] / truth.px - 1) < 0.01 and abs(cam["py"] / truth.py - 1) < 0.01
    assert abs(cam["u0"] - truth.u0) < 1.5 and abs(cam["v0"] - truth.v0) < 1.5
    back = CameraParameters.from_json(str(out))
    assert back.px == pytest.approx(cam["px"]) and (back.width, back.height) == SIZE


def test_kdu_inverts_kud():
    cam = CameraParameters(272.0, 269.0, 163.0, 113.0, *SIZE, kud=0.03)
    cam = CameraParameters(cam.px, cam.py, cam.u0, cam.v0, *SIZE, kud=0.03, kdu=kdu_from_kud(0.03, cam))
    xy = cam.pixel_to_meter(np.array([[0.0, 0.0], [319.0, 239.0], [100.0, 50.0]]))
    assert np.abs(cam.meter_to_pixel(xy) - [[0, 0], [319, 239], [100, 50]]).max() < 0.05


def test_visp_circles_rms(tmp_path, monkeypatch, capsys):
    paths = sorted(str(p) for p in real("visp-circles").glob("circles-*.jpg"))
    assert len(paths) == 5
    out = tmp_path / "cam.json"
    assert _main(monkeypatch, ["calibrate-camera", *paths, "--grid", "6x6", "--spacing-mm", "34",
                               "--out", str(out)]) == 0
    cam = json.loads(out.read_text())
    assert cam["rms_px"] <= 0.35 and cam["resolution"] == [320, 240]
    assert abs(cam["px"] / cam["py"] - 1) < 0.03  # square-ish pixels, as a webcam's
    cal = calibrate_intrinsics(paths, 6, 6, 34.0, distortion=True)
    assert cal.rms_px <= cam["rms_px"] and cal.kud != 0.0 and cal.kdu * cal.kud < 0


def test_wrong_grid_is_one_line(tmp_path, monkeypatch, capsys):
    paths = _grid_images(tmp_path, CameraParameters(300.0, 300.0, 160.0, 120.0, *SIZE))[:2]
    code = _main(monkeypatch, ["calibrate-camera", *paths, "--grid", "6x5", "--spacing-mm", "34",
                               "--out", str(tmp_path / "c.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "found 36 dots" in err
    assert _main(monkeypatch, ["calibrate-camera", *paths, "--grid", "6", "--spacing-mm", "34",
                               "--out", "c.json"]) == 2
