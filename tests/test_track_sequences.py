"""`lvs track` on sequences and videos: --init, --search, --csv, --json, --overlay, lost dots."""

import csv
import json

import cv2
import numpy as np
import pytest

from lvs import cli
from lvs.vision import synthetic as syn

SIZE = (160, 120)


def _main(monkeypatch, argv):
    monkeypatch.setattr(cli, "COMMANDS", {"track": "track"})
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return exc.code


def _path(k, n):
    """Three light dots on a dark board moving along known paths (radius 5, 6, 7 px)."""
    t = k / n
    return [np.array([30 + 60 * t, 30 + 10 * np.sin(3 * t)]), np.array([120 - 40 * t, 40 + 30 * t]),
            np.array([50 + 20 * t, 90 - 5 * t])]


def _sequence(tmp_path, n=20, vanish=None):
    truth = []
    for k in range(n):
        cs = _path(k, n)
        radii = (5.0, 6.0, 7.0)
        layers = [(syn.disc(SIZE, cs[j], radii[j]), (235,) * 3) for j in range(3)
                  if not (vanish is not None and j == 1 and k >= vanish)]
        img = syn.to_uint8(syn.compose(SIZE, (35,) * 3, layers))[:, :, 0]
        cv2.imwrite(str(tmp_path / f"image.{k + 1:04d}.png"), img)
        truth.append(cs)
    return np.array(truth)  # (n, 3, 2)


def _read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_init_csv_json_and_overlay_video(tmp_path, monkeypatch, capsys):
    truth = _sequence(tmp_path)
    init = [f"{round(c[0])},{round(c[1])}" for c in truth[0]]
    argv = ["track", str(tmp_path / "image.%04d.png"), "--csv", str(tmp_path / "out.csv"),
            "--overlay", str(tmp_path / "out.mp4"), "--json"]
    for p in init:
        argv += ["--init", p]
    assert _main(monkeypatch, argv) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) == 20 and [d["dot"] for d in lines[5]["dots"]] == [0, 1, 2]
    rows = _read_csv(tmp_path / "out.csv")
    assert list(rows[0]) == ["frame", "dot", "u", "v", "area", "flags"] and len(rows) == 60
    uv = np.array([[float(r["u"]), float(r["v"])] for r in rows]).reshape(20, 3, 2)
    assert np.abs(uv - truth).max() < 0.05
    assert np.allclose(uv[:, :, 0], [[d["u"] for d in x["dots"]] for x in lines], atol=1e-3)
    # the overlay video decodes, one frame per input frame (and the insets' strip below)
    cap = cv2.VideoCapture(str(tmp_path / "out.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 20
    # lossless PNGs: the red 1-px cross centred where the CSV says (a 9 x 9 patch: the cross,
    # inside the circle; the video's 4:2:0 chroma smears 1-px lines)
    argv[argv.index("--overlay") + 1] = str(tmp_path / "png")
    assert _main(monkeypatch, argv) == 0
    frames = [cv2.imread(str(tmp_path / "png" / f"frame_{k:06d}.png")).astype(float) for k in range(20)]
    worst = 0.0
    for k, f in enumerate(frames):
        red = np.clip(f[:, :, 2] - np.maximum(f[:, :, 0], f[:, :, 1]), 0, None)
        for j in range(3):
            u, v = uv[k, j]
            u0, v0 = int(round(u)) - 4, int(round(v)) - 4
            patch = red[v0:v0 + 9, u0:u0 + 9]
            patch = np.where(patch > 0.3 * patch.max(), patch, 0)
            m = cv2.moments(patch.astype(np.float32))
            worst = max(worst, np.hypot(m["m10"] / m["m00"] + u0 - u, m["m01"] / m["m00"] + v0 - v))
    assert worst < 0.3, worst


def test_search_glob_png_overlay_and_a_lost_dot(tmp_path, monkeypatch, capsys):
    truth = _sequence(tmp_path, n=16, vanish=8)
    out = tmp_path / "frames"
    argv = ["track", str(tmp_path / "image.*.png"), "--search", "--csv", str(tmp_path / "s.csv"),
            "--overlay", str(out)]
    assert _main(monkeypatch, argv) == 1
    err = capsys.readouterr().err
    assert err.count("lost") == 1 and "dot 1 lost at frame" in err and "image.00" in err
    rows = _read_csv(tmp_path / "s.csv")
    assert len(rows) == 16 * 3 and len(list(out.glob("frame_*.png"))) == 16
    by = {(int(r["frame"]), int(r["dot"])): r for r in rows}
    # raster order: dot 0 is the top one; the vanished dot's rows are empty once lost
    assert abs(float(by[0, 0]["u"]) - truth[0, 0, 0]) < 0.05
    lost = [k for k in range(16) if by[k, 1]["u"] == ""]
    assert lost and lost[0] >= 8 and lost == list(range(lost[0], 16)) and "lost" in by[15, 1]["flags"]
    assert all(by[k, 2]["u"] != "" for k in range(16))


def test_video_input_and_colour_markers(tmp_path, monkeypatch, capsys):
    w = cv2.VideoWriter(str(tmp_path / "in.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, SIZE)
    truth = []
    for k in range(10):
        c = np.array([40.0 + 3 * k, 60.0])
        img = syn.to_uint8(syn.compose(SIZE, (255,) * 3, [(syn.disc(SIZE, c, 8.0), (255, 0, 0)),
                                                            (syn.disc(SIZE, (120, 60), 8.0), (60, 60, 60))]))
        w.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        truth.append(c)
    w.release()
    argv = ["track", str(tmp_path / "in.avi"), "--color", "hand", "--init", "40,60", "--json"]
    assert _main(monkeypatch, argv) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) == 10
    uv = np.array([[x["dots"][0]["u"], x["dots"][0]["v"]] for x in lines])
    assert np.abs(uv - np.array(truth)).max() < 0.3  # through JPEG compression
    # the grey disc is no coloured marker: an init on it finds nothing there
    assert _main(monkeypatch, ["track", str(tmp_path / "in.avi"), "--color", "hand", "--init", "120,60"]) == 2
    assert "no blob of colour" in capsys.readouterr().err


@pytest.mark.parametrize("argv, what", [
    (["--gray"], "--init"), (["--init", "3,4", "--search"], "not both"),
    (["--search", "--color", "hand"], "--gray"), (["--init", "x"], "U,V"), (["--area", "1,2,3"], "X,Y,W,H"),
    (["--search", "--expect", "0"], "positive"), (["--init", "3,4", "--max-area-fraction", "2"], "]0, 1]"),
    (["--init", "3,4", "--expect", "2"], "--search"), (["--init", "3,4", "--pattern", "rigid"], "four")])
def test_bad_options_are_one_line(tmp_path, monkeypatch, capsys, argv, what):
    _sequence(tmp_path, n=2)
    code = _main(monkeypatch, ["track", str(tmp_path / "image.0001.png"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and what in err and "Traceback" not in err


def test_a_camera_of_another_image_size_is_refused(tmp_path, monkeypatch, capsys):
    truth = _sequence(tmp_path, n=2)
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"px": 300.0, "py": 300.0, "u0": 159.5, "v0": 119.5, "resolution": [320, 240]}))
    u, v = (round(x) for x in truth[0, 0])
    argv = ["track", str(tmp_path / "image.%04d.png"), "--init", f"{u},{v}", "--camera", str(cam),
            "--csv", str(tmp_path / "c.csv")]
    assert _main(monkeypatch, argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "calibrated at 320x240" in err and "160x120" in err
    assert not (tmp_path / "c.csv").exists()  # nothing half-written
