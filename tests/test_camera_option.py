"""`--camera CAM.json`: what the vision believes of the camera, for track, calibrate, servo and record."""

import argparse
import csv
import json

import cv2
import numpy as np
import pytest
from _synthlog import synthetic_log

from lvs import cli
from lvs.calibration.maps import PAPER_REGION
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.vision import synthetic as syn


def _cam_file(path, px=300.0, py=290.0, u0=150.0, v0=110.0, resolution=(320, 240)):
    path.write_text(json.dumps({"px": px, "py": py, "u0": u0, "v0": v0, "kud": 0.0, "kdu": 0.0,
                                "resolution": list(resolution), "rms_px": 0.1, "images": []}))
    return str(path)


def _main(monkeypatch, name, argv):
    monkeypatch.setattr(cli, "COMMANDS", {name: name})
    try:
        return cli.main([name, *argv])
    except SystemExit as exc:
        return exc.code


def test_track_writes_normalised_coordinates(tmp_path, monkeypatch):
    size = (160, 120)
    img = syn.to_uint8(syn.compose(size, (40,) * 3, [(syn.disc(size, (60.3, 50.7), 6.0), (230,) * 3)]))
    cv2.imwrite(str(tmp_path / "a.png"), img)
    cam = _cam_file(tmp_path / "cam.json", resolution=size)
    assert _main(monkeypatch, "track", [str(tmp_path / "a.png"), "--init", "60,51", "--csv",
                                        str(tmp_path / "o.csv"), "--camera", cam]) == 0
    with open(tmp_path / "o.csv") as f:
        row = next(csv.DictReader(f))
    assert float(row["x"]) == pytest.approx((float(row["u"]) - 150.0) / 300.0, abs=1e-6)
    assert float(row["y"]) == pytest.approx((float(row["v"]) - 110.0) / 290.0, abs=1e-6)


def test_calibrate_uses_the_believed_camera(tmp_path, monkeypatch, capsys):
    log = tmp_path / "log.npz"
    synthetic_log(log, region=PAPER_REGION, speed_deg_s=20.0, segments=20, step_deg=10.0, seed=1)
    g = Geometry()
    true = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    cams = [None, _cam_file(tmp_path / "c.json", true.px, true.py, true.u0, true.v0),
            _cam_file(tmp_path / "w.json", 1.2 * true.px, 1.2 * true.py, true.u0, true.v0)]
    R = []
    for k, cam in enumerate(cams):
        out = tmp_path / f"m{k}.json"
        argv = [str(log), "--out", str(out)] + (["--camera", cam] if cam else [])
        assert _main(monkeypatch, "calibrate", argv) == 0
        R.append(np.array(json.loads(out.read_text())["R"]))
    assert np.allclose(R[0], R[1])  # the log's own camera, given as a file: the same map
    assert not np.allclose(R[0], R[2], rtol=0.02)  # a 20 % longer focal length: another R
    bad = _cam_file(tmp_path / "b.json", resolution=(640, 480))
    argv = [str(log), "--out", str(tmp_path / "x.json"), "--camera", bad]
    assert _main(monkeypatch, "calibrate", argv) == 2
    assert "640x480" in capsys.readouterr().err


def test_servo_and_record_take_the_camera(tmp_path):
    from lvs.commands import record, servo
    cam = _cam_file(tmp_path / "c.json")
    p = argparse.ArgumentParser()
    record.add_arguments(p)
    assert p.parse_args(["--out", str(tmp_path / "o.npz"), "--camera", cam]).camera == cam
    p = argparse.ArgumentParser()
    servo.add_arguments(p)
    spec = servo.spec_from_args(p.parse_args(["--camera", cam]))
    assert spec.camera == CameraParameters(300.0, 290.0, 150.0, 110.0, 320, 240)
    with pytest.raises(ValueError, match="calibrated at 640x480"):
        bad = _cam_file(tmp_path / "b.json", resolution=(640, 480))
        servo.spec_from_args(p.parse_args(["--camera", bad]))


def test_maps_and_logs_keep_their_camera_readable(tmp_path):
    from lvs.calibration.design import model_map
    from lvs.calibration.maps import load_map
    g = Geometry()
    model_map(g).save(str(tmp_path / "m.json"))  # a camera without distortion: the six keys
    assert set(load_map(str(tmp_path / "m.json")).camera) == {"px", "py", "u0", "v0", "width", "height"}
    cam = CameraParameters(300.0, 290.0, 150.0, 110.0, 320, 240, kud=0.03, kdu=-0.029)
    assert CameraParameters(**cam.to_dict()) == cam


def test_the_law_features_undistort_with_the_believed_kdu():
    """The features every law, the gaze and the calibration read (normalise_features) map each
    eye's pixel as ViSP's pixel-to-meter conversion with distortion does,
    x = (u - u0)/px (1 + kdu r_d^2): written out here per eye, with and without kdu."""
    from lvs.model.camera import normalise_features

    I_px = np.array([[10.0, 250.0, 20.0, 200.0], [150.0, 160.0, 110.0, 100.0]])  # (X^L, X^R, Y^L, Y^R)
    for kdu in (0.0, -0.2, 0.15):
        cam = CameraParameters(300.0, 290.0, 150.0, 110.0, 320, 240, 0.0, kdu)
        expect = np.empty_like(I_px)
        for row, out in zip(I_px, expect, strict=True):
            for e in (0, 1):  # left, right
                x, y = (row[e] - 150.0) / 300.0, (row[2 + e] - 110.0) / 290.0
                f = 1.0 + kdu * (x * x + y * y)
                out[e], out[2 + e] = x * f, y * f
        assert np.allclose(normalise_features(I_px, cam), expect, rtol=0, atol=1e-15)
        assert np.allclose(normalise_features(I_px[0], cam), expect[0], rtol=0, atol=1e-15)
    assert abs(expect[0, 0] - (10.0 - 150.0) / 300.0) > 0.01  # the distortion moves this one by ~5 %
