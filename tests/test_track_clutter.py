"""`lvs track` in clutter: a whole-frame search that drops what is no dot (with its reason), a
motion gate that flags a blob taking a dot's place (``jump``, then ``lost``), a rigid pattern
that flags a dot leaving it, a large border-cut ellipse under ``--max-area-fraction``.

Truth: synthetic frames with exactly known centres (anti-aliased discs), and for the real
ellipse the centroid of its own connected component at the tracker's grey-level bounds."""

import csv
import json
import re

import cv2
import numpy as np
from _realdata import real

from lvs import cli
from lvs.vision import synthetic as syn

SIZE = (200, 150)
DOTS = [(30.3, 30.6), (100.2, 25.4), (170.7, 35.1), (40.4, 110.8), (150.6, 115.3)]


def _main(monkeypatch, argv):
    monkeypatch.setattr(cli, "COMMANDS", {"track": "track"})
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return exc.code


def _save(path, layers, size=SIZE):
    img = syn.to_uint8(syn.compose(size, (30,) * 3, layers))[:, :, 0]
    cv2.imwrite(str(path), img)


def test_whole_frame_search_keeps_the_dots_and_drops_the_clutter_with_reasons(tmp_path, monkeypatch, capsys):
    layers = [(syn.disc(SIZE, c, 6.0), (230,) * 3) for c in DOTS]
    layers += [(syn.capsule(SIZE, (85, 75), (115, 75), 3.0), (230,) * 3),   # a plus sign
               (syn.capsule(SIZE, (100, 60), (100, 90), 3.0), (230,) * 3),
               (syn.capsule(SIZE, (90, 110), (110, 110), 3.0), (230,) * 3),  # an L
               (syn.capsule(SIZE, (90, 110), (90, 135), 3.0), (230,) * 3),
               (syn.disc(SIZE, (20, 72), 10.0), (230,) * 3),                 # a crescent
               (syn.disc(SIZE, (26, 72), 8.0), (30,) * 3)]
    _save(tmp_path / "clutter.png", layers)
    code = _main(monkeypatch, ["track", str(tmp_path / "clutter.png"), "--search", "--verbose", "--json"])
    out, err = capsys.readouterr()
    assert code == 0
    dots = json.loads(out.splitlines()[0])["dots"]
    got = sorted((d["u"], d["v"]) for d in dots)
    assert len(got) == len(DOTS) and np.abs(np.array(got) - np.array(sorted(DOTS))).max() < 0.05
    dropped = [x for x in err.splitlines() if "dropped the candidate" in x]
    assert len(dropped) >= 3 and all("not an ellipse" in x or "max-area-fraction" in x for x in dropped)
    at = [(np.array(re.search(r"at \((\d+), (\d+)\)", x).groups(), float), x) for x in dropped]
    for u, v in ((100, 75), (95, 118), (14, 72)):  # each clutter blob is named with its reason
        assert any(np.hypot(*(p - (u, v))) < 16 and "not an ellipse" in x for p, x in at), (u, v)
    # --expect keeps the best two of the five
    argv = ["track", str(tmp_path / "clutter.png"), "--search", "--expect", "2", "--json"]
    assert _main(monkeypatch, argv) == 0
    assert len(json.loads(capsys.readouterr().out.splitlines()[0])["dots"]) == 2


def test_a_blob_taking_a_dots_place_is_flagged_jump_never_taken_then_lost(tmp_path, monkeypatch, capsys):
    n, swap = 16, 8
    path = [np.array([40.0 + 2.0 * k, 70.0 + 0.5 * k]) for k in range(n)]
    other = [np.array([150.0, 40.0 + 1.0 * k]) for k in range(n)]  # a second dot, undisturbed
    for k in range(n):
        layers = [(syn.disc(SIZE, other[k], 5.0), (230,) * 3)]
        if k < swap:
            layers.append((syn.disc(SIZE, path[k], 5.0), (230,) * 3))
        else:  # the dot is gone; a look-alike stands 12 px off where it would be
            layers.append((syn.disc(SIZE, path[swap] + [0.0, 12.0], 5.0), (230,) * 3))
        _save(tmp_path / f"f.{k:04d}.png", layers)
    argv = ["track", str(tmp_path / "f.%04d.png"), "--init", "40,70", "--init", "150,40",
            "--csv", str(tmp_path / "t.csv")]
    assert _main(monkeypatch, argv) == 1
    err = capsys.readouterr().err
    assert "dot 0 lost at frame" in err and "(jump)" in err and err.count("lost at") == 1
    with open(tmp_path / "t.csv") as f:
        rows = {(int(r["frame"]), int(r["dot"])): r for r in csv.DictReader(f)}
    blob = path[swap] + [0.0, 12.0]
    assert rows[swap, 0]["flags"] == "jump"  # flagged in the very frame of the swap
    for k in range(swap, n):  # never the blob's centre
        r = rows[k, 0]
        assert r["flags"] in ("jump", "lost"), (k, r)
        if r["u"]:
            assert np.hypot(float(r["u"]) - blob[0], float(r["v"]) - blob[1]) > 8.0, k
    assert rows[n - 1, 0]["flags"] == "lost"
    for k in range(n):  # the other dot is tracked throughout, unflagged
        assert rows[k, 1]["flags"] == "" and abs(float(rows[k, 1]["v"]) - other[k][1]) < 0.05


def test_pattern_rigid_flags_a_dot_moved_3px_off_a_12_dot_pattern(tmp_path, monkeypatch, capsys):
    grid = np.array([[30.0 + 40 * i, 30.0 + 30 * j] for j in range(3) for i in range(4)])  # 12 dots
    n, moved, k_off = 8, 5, 4
    truth = []
    for k in range(n):
        a, t = np.radians(0.5 * k), np.array([1.5 * k, 0.8 * k])
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        c = (grid - 80.0) @ R.T + 80.0 + t
        if k == k_off:
            c[moved] += [3.0, 0.0]  # one dot leaves the pattern, this frame only
        truth.append(c)
        _save(tmp_path / f"g.{k:04d}.png", [(syn.disc(SIZE, p, 4.0), (230,) * 3) for p in c])
    argv = ["track", str(tmp_path / "g.%04d.png"), "--search", "--pattern", "rigid", "--json"]
    assert _main(monkeypatch, argv) == 0
    frames = [json.loads(x)["dots"] for x in capsys.readouterr().out.splitlines()]
    assert len(frames) == n and all(len(f) == 12 for f in frames)
    flagged = {(k, d["dot"]) for k, f in enumerate(frames) for d in f if "pattern" in d["flags"]}
    # dots numbered in raster order of the first frame: the grid's own order
    assert flagged == {(k_off, moved)}
    d = frames[k_off][moved]
    assert abs(d["u"] - truth[k_off][moved][0]) < 0.05  # measured where it is, and flagged


def test_ellipse1_border_cut_ellipse_with_max_area_fraction(monkeypatch, capsys):
    d = real("visp-ellipse1")
    frames = [cv2.imread(str(d / f"image.{k:04d}.png"), cv2.IMREAD_GRAYSCALE) for k in range(1, 51)]
    t, _ = cv2.threshold(frames[0], 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    _, lab, stats, cents = cv2.connectedComponentsWithStats((frames[0] > t).view(np.uint8))
    u, v = np.rint(cents[1 + int(np.argmax(stats[1:, 4]))]).astype(int)  # the visible centre
    pattern = str(d / "image.%04d.png")
    assert _main(monkeypatch, ["track", pattern, "--init", f"{u},{v}"]) == 2  # refused, one line
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "max_area_fraction=0.25" in err[0] and "--max-area-fraction" in err[0]
    assert _main(monkeypatch, ["track", pattern, "--init", f"{u},{v}", "--max-area-fraction", "0.6",
                               "--json"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) == 50
    from lvs.vision.dot import DotParameters, DotTracker

    tr, worst = DotTracker(DotParameters(max_area_fraction=0.6)), 0.0
    for k, img in enumerate(frames):
        dot = lines[k]["dots"][0]
        assert dot["flags"] == ["border"], k
        got = tr.init(img, (u, v)) if k == 0 else tr.track(img)  # the bounds of this frame
        mask = ((img >= got.bounds[0][0]) & (img <= got.bounds[1][0])).view(np.uint8)
        _, lab = cv2.connectedComponents(mask, connectivity=8)
        ys, xs = np.nonzero(lab == lab[int(round(dot["v"])), int(round(dot["u"]))])
        worst = max(worst, np.hypot(xs.mean() - dot["u"], ys.mean() - dot["v"]))
    assert worst <= 0.5, worst


def test_search_and_init_agree_on_a_notched_disc():
    from lvs.vision.dot import DotTracker, FeatureLostError, find_dots

    for notch in (3.0, 9.0, 12.0):  # from a nick to a bite: the shape test decides, once
        layers = [(syn.disc(SIZE, (100.3, 75.6), 14.0), (230,) * 3),
                  (syn.disc(SIZE, (113.0, 75.6), notch), (30,) * 3)]
        img = syn.to_uint8(syn.compose(SIZE, (30,) * 3, layers))[:, :, 0]
        dropped = []
        found = find_dots(img, dropped=dropped)
        try:
            d = DotTracker().init(img, (94, 76))
        except FeatureLostError as exc:
            assert not found and any(str(exc).split(": ", 1)[1] == why for _, why in dropped), notch
            continue
        assert len(found) == 1 and np.allclose(found[0].center, d.center, atol=1e-9), notch
