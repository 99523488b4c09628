"""`lvs track` on image files: JSON lines, exit status, clear errors."""

import json

import cv2
import numpy as np

from lvs import cli
from lvs.vision import synthetic as syn


def _main(monkeypatch, argv):
    monkeypatch.setattr(cli, "COMMANDS", {"track": "track"})
    return cli.main(argv)


def test_track_json_lines_and_exit_status(tmp_path, monkeypatch, capsys):
    size = (320, 240)
    layers = [(syn.disc(size, (100.3, 80.7), 6.0), (255, 0, 0)),
              (syn.disc(size, (200.6, 150.2), 9.0), (0, 255, 0))]
    img = syn.to_uint8(syn.compose(size, (128, 128, 128), layers))
    good = tmp_path / "a.png"
    cv2.imwrite(str(good), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    assert _main(monkeypatch, ["track", str(good), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert abs(rec["u"] - 100.3) < 0.01 and abs(rec["v"] - 80.7) < 0.01 and rec["flags"] == []
    assert _main(monkeypatch, ["track", str(good), "--color", "target", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert abs(rec["u"] - 200.6) < 0.01 and rec["area"] > 200
    assert _main(monkeypatch, ["track", str(good), str(junk), str(tmp_path / "missing.png"), "--json"]) == 2
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert "u" in lines[0] and "not a readable image" in lines[1]["error"]
    assert "no such file" in lines[2]["error"]
    assert _main(monkeypatch, ["track", str(good), "--color", "0,0,255"]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "no blob" in captured.err


def test_bad_colour_is_one_line(tmp_path, monkeypatch, capsys):
    assert _main(monkeypatch, ["track", "x.png", "--color", "purple"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "colour" in err
    assert np.isfinite(1.0)
