"""Every bad input we try on the ``lvs`` command line, and what the program answered.

Each case runs ``python -m lvs.cli ARGS`` in a subprocess on files made here (a valid run
log, map and image first, then broken copies: empty, truncated, wrong type, wrong schema,
NaN inside, pickled); the answer is the process's standard error and exit status. Run::

    PYTHONPATH=. python benchmarks/bad_inputs.py            # writes docs/bad-inputs.md

``tests/test_bad_input.py`` runs the same cases and asserts one line, no traceback, a
non-zero status and the expected words in the line.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import tempfile
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# (command, arguments with {d} = the fixture folder, a word the answer must contain)
CASES: list[tuple[str, list[str], str]] = [
    # the top level
    ("lvs", [], "required"),
    ("lvs", ["nosuch"], "invalid choice"),
    # lvs servo: arguments
    ("servo", ["servo", "--gain", "abc"], "--gain"),
    ("servo", ["servo", "--set", "bits=9"], "bits"),
    ("servo", ["servo", "--set", "exposure_ms=fast"], "exposure_ms"),
    ("servo", ["servo", "--background", "no-such-image.png"], "--background"),
    ("servo", ["servo", "--gain", "nan"], "--gain"),
    ("servo", ["servo", "--gain", "inf"], "--gain"),
    ("servo", ["servo", "--gain", "-1"], "--gain"),
    ("servo", ["servo", "--max-time", "0"], "--max-time"),
    ("servo", ["servo", "--latency-frames", "-1"], "--latency-frames"),
    ("servo", ["servo", "--supersample", "0"], "--supersample"),
    ("servo", ["servo", "--noise-px", "1e400"], "--noise-px"),
    ("servo", ["servo", "--start", "1,2", "--target", "100,0,300"], "--start"),
    ("servo", ["servo", "--start", "a,b,c", "--target", "100,0,300"], "--start"),
    ("servo", ["servo", "--start", "nan,0,200", "--target", "100,0,300"], "--start"),
    ("servo", ["servo", "--start", "-300,0,200", "--target", "5000,0,0"], "reach"),
    ("servo", ["servo", "--start-joints", "0,500,0", "--target", "100,0,300"], "limit"),
    ("servo", ["servo", "--start", "-300,0,200", "--target", "0,0,-300"], "target"),
    ("servo", ["servo", "--start", "-300,0,200"], "target"),
    ("servo", ["servo", "--scenario", "paper-1", "--start", "-300,0,200"], "scenario"),
    ("servo", ["servo", "--resolution", "0x0"], "resolution"),
    ("servo", ["servo", "--resolution", "big"], "resolution"),
    ("servo", ["servo", "--set", "baseline_mm=nan"], "baseline_mm"),
    ("servo", ["servo", "--set", "nosuchkey=1"], "nosuchkey"),
    ("servo", ["servo", "--set", "baseline_mm="], "baseline_mm"),
    ("servo", ["servo", "--set", "Lu_mm=-5"], "Lu_mm"),
    ("servo", ["servo", "--law", "cvs", "--miscalibrate", "baseline_pct=x"], "baseline_pct"),
    ("servo", ["servo", "--law", "cvs", "--miscalibrate", "nosuch=1"], "nosuch"),
    ("servo", ["servo", "--camera-turn", "5"], "--camera-turn"),
    ("servo", ["servo", "--camera-turn", "nan,1"], "--camera-turn"),
    ("servo", ["servo", "--faults", "bogus:start=1"], "unknown fault kind"),
    ("servo", ["servo", "--faults", "occlusion:start=abc"], "not a"),
    ("servo", ["servo", "--faults", "occlusion:frames=3"], "start"),
    ("servo", ["servo", "--faults", "outlier:start=1,px=inf"], "out of range"),
    ("servo", ["servo", "--faults", "jerk:start=1,deg=90"], "out of range"),
    ("servo", ["servo", "--faults", "drop:start=1,marker=hand"], "not 'marker'"),
    ("servo", ["servo", "--faults", "latency:frames=2"], "--latency-frames"),
    ("servo", ["servo", "--faults", "occlusion:start=1,frames"], "KEY=VALUE"),
    # lvs servo: map files
    ("servo", ["servo", "--map", "{d}/missing.json"], "missing.json"),
    ("servo", ["servo", "--map", "{d}/empty.json"], "empty.json"),
    ("servo", ["servo", "--map", "{d}/truncated.json"], "truncated.json"),
    ("servo", ["servo", "--map", "{d}/list.json"], "JSON object"),
    ("servo", ["servo", "--map", "{d}/nan.json"], "NaN"),
    ("servo", ["servo", "--map", "{d}/schema.json"], "schema version"),
    ("servo", ["servo", "--map", "{d}/R_string.json"], "numeric"),
    ("servo", ["servo", "--map", "{d}/good.png"], "good.png"),
    ("servo", ["servo", "--map", "{d}"], "is a directory"),
    ("servo", ["servo", "--out", "{d}/good.png"], "is a file"),
    # lvs record
    ("record", ["record"], "--out"),
    ("record", ["record", "--out", "{d}/r.npz", "--samples", "0"], "--samples"),
    ("record", ["record", "--out", "{d}/r.npz", "--samples", "many"], "--samples"),
    ("record", ["record", "--out", "{d}/no/such/dir/r.npz"], "does not exist"),
    ("record", ["record", "--out", "{d}/r.npz", "--region", "j1=60:20"], "LO <= HI"),
    ("record", ["record", "--out", "{d}/r.npz", "--region", "garbage"], "--region"),
    ("record", ["record", "--out", "{d}/r.npz", "--region", "j1=0:400"], "limits"),
    ("record", ["record", "--out", "{d}/r.npz", "--set", "resolution=8x8"], "resolution"),
    ("record", ["record", "--out", "{d}/r.npz", "--set", "focal_mm=inf"], "focal_mm"),
    ("record", ["record", "--out", "{d}", "--samples", "2"], "directory"),
    # lvs calibrate: log files
    ("calibrate", ["calibrate", "{d}/missing.npz", "--out", "{d}/m.json"], "missing.npz"),
    ("calibrate", ["calibrate", "{d}/empty.npz", "--out", "{d}/m.json"], "empty.npz"),
    ("calibrate", ["calibrate", "{d}/truncated.npz", "--out", "{d}/m.json"], "truncated.npz"),
    ("calibrate", ["calibrate", "{d}/text.npz", "--out", "{d}/m.json"], "text.npz"),
    ("calibrate", ["calibrate", "{d}/pickle.npz", "--out", "{d}/m.json"], "pickle"),
    ("calibrate", ["calibrate", "{d}/nan.npz", "--out", "{d}/m.json"], "NaN"),
    ("calibrate", ["calibrate", "{d}/schema.npz", "--out", "{d}/m.json"], "schema"),
    ("calibrate", ["calibrate", "{d}/nometa.npz", "--out", "{d}/m.json"], "meta"),
    ("calibrate", ["calibrate", "{d}/shape.npz", "--out", "{d}/m.json"], "shape"),
    ("calibrate", ["calibrate", "{d}/strings.npz", "--out", "{d}/m.json"], "joints"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/m.json"], "frames"),
    ("calibrate", ["calibrate", "{d}/good.json", "--out", "{d}/m.json"], "good.json"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}"], "directory"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/m.json", "--lag", "0"], "--lag"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/m.json", "--lag", "3"], "differential"),
    # lvs track: image files
    ("track", ["track"], "IMAGE"),
    ("track", ["track", "{d}/missing.png"], "missing.png"),
    ("track", ["track", "{d}/empty.png"], "empty.png"),
    ("track", ["track", "{d}/truncated.png"], "truncated.png"),
    ("track", ["track", "{d}/text.png"], "text.png"),
    ("track", ["track", "{d}/blank.png"], "blank.png"),
    ("track", ["track", "{d}/good.png", "--color", "300,0,0"], "300"),
    ("track", ["track", "{d}/good.png", "--color", "red"], "red"),
    # lvs analyze
    ("analyze", ["analyze"], "what"),
    ("analyze", ["analyze", "nosuch"], "invalid choice"),
    ("analyze", ["analyze", "geometry", "--grid-deg", "0"], "--grid-deg"),
    ("analyze", ["analyze", "geometry", "--grid-deg", "nan"], "--grid-deg"),
    ("analyze", ["analyze", "geometry", "--set", "W_mm=inf"], "W_mm"),
    ("analyze", ["analyze", "attraction", "--target-joints", "1,2"], "--target-joints"),
    ("analyze", ["analyze", "attraction", "--target-joints", "0,nan,80"], "--target-joints"),
    ("analyze", ["analyze", "geometry", "--neck-deg", "a,b"], "--neck-deg"),
    ("analyze", ["analyze", "geometry", "--map-out", "{d}/no/m.json"], "--map-out"),
    # lvs learn, and learning in lvs servo
    ("learn", ["learn", "--map", "{d}/missing.json", "--out", "{d}/o"], "missing.json"),
    ("learn", ["learn", "--map", "{d}/good.json", "--out", "{d}/o", "--episodes", "0"], "--episodes"),
    ("learn", ["learn", "--map", "{d}/good.json", "--out", "{d}/o", "--method", "x"], "invalid choice"),
    ("learn", ["learn", "--map", "{d}/good.json", "--out", "{d}/short.npz"], "is a file"),
    ("servo", ["servo", "--learn", "online", "--law", "cvs"], "--law lvs"),
    ("servo", ["servo", "--neck", "on", "--law", "cvs"], "--neck on"),
    ("servo", ["servo", "--neck", "on", "--gaze", "off"], "--gaze on"),
    ("servo", ["servo", "--neck", "sideways"], "invalid choice"),
    ("servo", ["servo", "--map", "{d}/metrics.json"], "not a map"),
    ("servo", ["servo", "--camera", "{d}/good.json"], "camera file"),
    ("analyze", ["analyze", "attraction", "--basin-deg", "0"], "--basin-deg"),
    # lvs replay
    ("replay", ["replay", "{d}/missing.npz", "--video", "{d}/o.mp4"], "no such file"),
    ("replay", ["replay", "{d}/text.npz", "--video", "{d}/o.mp4"], "not an .npz"),
    ("replay", ["replay", "{d}/short.npz", "--video", "{d}/o.avi"], ".mp4"),
    ("replay", ["replay", "{d}/short.npz", "--video", "{d}/o.mp4"], "lvs servo runs"),
    # lvs calibrate-camera and dot tracking
    ("calibrate-camera", ["calibrate-camera", "{d}/missing.png", "--grid", "6x6", "--spacing-mm", "34",
                          "--out", "{d}/c.json"], "no such file"),
    ("calibrate-camera", ["calibrate-camera", "{d}/good.png", "--grid", "6", "--spacing-mm", "34",
                          "--out", "{d}/c.json"], "COLSxROWS"),
    ("calibrate-camera", ["calibrate-camera", "{d}/good.png", "--grid", "6x6", "--spacing-mm", "-3",
                          "--out", "{d}/c.json"], "positive"),
    ("calibrate-camera", ["calibrate-camera", "{d}/good.png", "--grid", "6x6", "--spacing-mm", "34",
                          "--out", "{d}/c.json"], "at least 2 images"),
    ("track", ["track", "{d}/good.png", "--init", "5"], "U,V"),
    ("track", ["track", "{d}/good.png", "--search", "--area", "1,2"], "X,Y,W,H"),
    # --plant, --plant-arg, --markers (servo, record, learn, sweep alike)
    ("servo", ["servo", "--plant", "nosuch.module:make"], "--plant"),
    ("servo", ["servo", "--plant", "examples.opencv_plant:make", "--faults", "jerk:start=1"],
     "set_camera_angles"),
    ("servo", ["servo", "--plant", "examples.opencv_plant:make", "--plant-arg", "width=640"], "--resolution"),
    ("servo", ["servo", "--markers", "{d}/nope.json"], "--markers"),
    ("record", ["record", "--out", "{d}/r.npz", "--plant-arg", "x"], "KEY=VALUE"),
    # lvs sweep, experiment, bench
    ("sweep", ["sweep", "--out", "{d}/sw", "--episodes", "0"], "--episodes"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--workers", "0"], "--workers"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--vary", "bogus"], "unknown"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--one-by-one"], "--one-by-one"),
    ("learn", ["learn", "--map", "{d}/good.json", "--out", "{d}/l", "--set", "Lu_mm=300"],
     "lvs learn --help"),
    ("experiment", ["experiment", "nosuch"], "invalid choice"),
    ("experiment", ["experiment", "paper", "--out", "{d}/e", "--workers", "0"], "--workers"),
    ("bench", ["bench", "--resolution", "7"], "WxH"),
] + [
    # --- second round (issue 27): every example of the issue, and the classes around them ---
    # seeds and counts: typed options with a stated range, refused before anything runs
    *[(c, [c, *out, "--seed", v], "--seed") for c, out in (
        ("servo", ["--out", "{d}/s"]), ("record", ["--out", "{d}/r.npz"]), ("sweep", ["--out", "{d}/sw"]),
        ("learn", ["--map", "{d}/good.json", "--out", "{d}/o"])) for v in ("-1", "abc", "4294967296")],
    ("sweep", ["sweep", "--out", "{d}/sw", "--workers", "1000"], "--workers"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--episodes", "-5"], "--episodes"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--batch", "0"], "--batch"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--latency-frames", "31"], "--latency-frames"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--gain", "0"], "--gain"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--max-time", "nan"], "--max-time"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--tol-px", "-1"], "--tol-px"),
    ("experiment", ["experiment", "paper", "--out", "{d}/e", "--workers", "1000"], "--workers"),
    ("servo", ["servo", "--gain", "1e9"], "--gain"),
    ("servo", ["servo", "--noise-px", "-1"], "--noise-px"),
    ("servo", ["servo", "--tol-px", "0"], "--tol-px"),
    ("servo", ["servo", "--max-time", "1e9"], "--max-time"),
    ("servo", ["servo", "--latency-frames", "31"], "--latency-frames"),
    ("servo", ["servo", "--latency-frames", "x"], "--latency-frames"),
    ("servo", ["servo", "--supersample", "17"], "--supersample"),
    ("record", ["record", "--out", "{d}/r.npz", "--samples", "1"], "--samples"),
    ("record", ["record", "--out", "{d}/r.npz", "--samples", "200000"], "--samples"),
    ("record", ["record", "--out", "{d}/r.npz", "--segment", "0", "--cameras", "saccade"], "--segment"),
    ("learn", ["learn", "--map", "{d}/good.json", "--out", "{d}/o", "--episodes", "10001"], "--episodes"),
    ("bench", ["bench", "--episode-time", "nan"], "--episode-time"),
    ("bench", ["bench", "--repeats", "0"], "--repeats"),
    # options that do nothing in this run: refused
    ("servo", ["servo", "--miscalibrate", "baseline_pct=5"], "--law cvs"),
    ("servo", ["servo", "--law", "cvs", "--map", "{d}/good.json"], "--map"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--law", "cvs", "--map", "{d}/good.json"], "--map"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/m.json", "--loss", "cauchy"], "--robust"),
    ("analyze", ["analyze", "geometry", "--target-joints", "0,40,80"], "--target-joints"),
    ("analyze", ["analyze", "geometry", "--movable", "j2>=30"], "--movable"),
    ("analyze", ["analyze", "geometry", "--basin-deg", "5"], "--basin-deg"),
    ("analyze", ["analyze", "attraction", "--neck-deg", "0"], "--neck-deg"),
    ("analyze", ["analyze", "attraction", "--map-out", "{d}/m.json"], "--map-out"),
    ("record", ["record", "--out", "{d}/r.npz", "--segment", "4"], "--segment"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--scheduler", "tcp://127.0.0.1:1"], "--engine dask"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--engine", "dask", "--scheduler", "tcp://127.0.0.1:1",
               "--workers", "2"], "--workers"),
    # a key given twice (the last would silently win)
    ("servo", ["servo", "--faults", "occlusion:start=1,start=2"], "twice"),
    ("servo", ["servo", "--faults", "drop:start=1,frames=2,frames=3"], "twice"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--faults", "occlusion:start=1,start=2"], "twice"),
    ("record", ["record", "--out", "{d}/r.npz", "--region", "j1=20:60,j1=30:40"], "twice"),
    ("servo", ["servo", "--set", "baseline_mm=70", "--set", "baseline_mm=80"], "twice"),
    ("record", ["record", "--out", "{d}/r.npz", "--set", "W_mm=-200", "--set", "W_mm=-150"], "twice"),
    ("analyze", ["analyze", "geometry", "--set", "Lu_mm=250", "--set", "Lu_mm=260"], "twice"),
    ("servo", ["servo", "--law", "cvs", "--miscalibrate", "baseline_pct=5", "--miscalibrate",
               "baseline_pct=6"], "twice"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--vary", "pair,pair"], "--vary"),
    # a fault after the run ends
    ("servo", ["servo", "--faults", "drop:start=30", "--max-time", "5"], "--max-time"),
    ("servo", ["servo", "--faults", "occluder:start=20"], "--max-time"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--faults", "jerk:start=12", "--max-time", "10"], "--max-time"),
    # ranges of geometry overrides and disturbances
    ("servo", ["servo", "--set", "focal_mm=1e-9"], "focal_mm"),
    ("servo", ["servo", "--set", "baseline_mm=1e6"], "baseline_mm"),
    ("servo", ["servo", "--set", "sensor_mm=0.01x3.6"], "sensor_mm"),
    ("servo", ["servo", "--set", "pan_limit_deg=500"], "pan_limit_deg"),
    ("servo", ["servo", "--set", "Lf_mm=1e5"], "Lf_mm"),
    ("record", ["record", "--out", "{d}/r.npz", "--set", "focal_mm=1e-9"], "focal_mm"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--set", "focal_mm=1e-9"], "focal_mm"),
    ("analyze", ["analyze", "geometry", "--set", "focal_mm=1e-9"], "focal_mm"),
    ("servo", ["servo", "--camera-turn", "1000,1"], "--camera-turn"),
    ("servo", ["servo", "--camera-turn", "5,100"], "--camera-turn"),
    ("servo", ["servo", "--camera-turn", "-5,1"], "--camera-turn"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--camera-turn", "1000,1"], "--camera-turn"),
    ("servo", ["servo", "--resolution", "16x16"], "--resolution 16x16"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--resolution", "16x16"], "--resolution 16x16"),
    ("servo", ["servo", "--start-joints", "0,nan,80", "--target", "100,0,300"], "--start-joints"),
    ("servo", ["servo", "--start", "-300,0,200", "--target", "inf,0,300"], "--target"),
    ("servo", ["servo", "--scenario", "nosuch"], "invalid choice"),
    ("servo", ["servo", "--renderer", "nosuch"], "invalid choice"),
    ("lvs", ["servo", "--nosuch"], "unrecognized"),
    # CAM.json: one schema, checked where it is read, naming the file and the key
    *[(c, [c, *a, "--camera", f"{{d}}/{f}"], w)
      for c, a in (("servo", []), ("record", ["--out", "{d}/r.npz"]))
      for f, w in (("cam_kud.json", "kud"), ("cam_pxbool.json", "px"), ("cam_u0nan.json", "u0"),
                   ("cam_u0far.json", "u0"), ("cam_res.json", "resolution"), ("cam_list.json", "object"),
                   ("cam_nopx.json", "px"), ("good.png", "not a text"), ("missing.json", "missing.json"))],
    ("servo", ["servo", "--camera", "{d}"], "directory"),
    ("servo", ["servo", "--camera", "{d}/cam_kdu.json"], "kdu"),
    ("servo", ["servo", "--camera", "{d}/cam_pyneg.json"], "py"),
    ("track", ["track", "{d}/good.png", "--init", "10,10", "--camera", "{d}/cam_kud.json"], "kud"),
    # MAP.json: R refused when L-VS would idle or go wrong, by every command that reads a map
    *[(c, [c, *a(f)], f) for f in ("zero.json", "rank1.json", "scaled.json", "planar_j0.json")
      for c, a in (("servo", lambda f: ["--map", f"{{d}}/{f}"]),
                   ("sweep", lambda f: ["--out", "{d}/sw", "--map", f"{{d}}/{f}"]),
                   ("learn", lambda f: ["--map", f"{{d}}/{f}", "--out", "{d}/o"]),
                   ("learn", lambda f: ["--map", "{d}/good.json", "--reference", f"{{d}}/{f}",
                                        "--out", "{d}/o"]))],
    ("servo", ["servo", "--learn", "online", "--map", "{d}/rank1.json"], "rank-deficient"),
    ("learn", ["learn", "--map", "{d}/nan.json", "--out", "{d}/o"], "NaN"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--map", "{d}/nan.json"], "NaN"),
    ("learn", ["learn", "--map", "{d}/map3d.json", "--out", "{d}/o"], "planar"),
    ("learn", ["learn", "--map", "{d}/good.png", "--out", "{d}/o"], "good.png"),
    ("learn", ["learn", "--map", "{d}/good.json", "--out", "{d}/good.png"], "is a file"),
    # messages that name the option or the file
    ("track", ["track", "{d}/good.png", "--init", "nan,30"], "--init"),
    ("track", ["track", "{d}/good.png", "--init", "5,inf"], "--init"),
    ("track", ["track", "{d}/good.png", "--init", "-5,3"], "--init"),
    ("track", ["track", "{d}/x.png"], "directory"),
    ("track", ["track", "{d}/x.png", "--init", "10,10"], "directory"),
    ("track", ["track", "{d}/fake.mp4", "--init", "10,10"], "fake.mp4"),
    ("track", ["track", "{d}/img.%04d.png", "--init", "10,10"], "no such file"),
    ("track", ["track", "{d}/good.png", "--csv", "{d}/t.csv"], "--init"),
    ("track", ["track", "{d}/good.png", "--init", "10,10", "--search"], "not both"),
    ("track", ["track", "{d}/good.png", "--gray", "--color", "hand", "--init", "10,10"], "not both"),
    ("track", ["track", "{d}/good.png", "--area", "0,0,5,5"], "--search"),
    ("track", ["track", "{d}/good.png", "--search", "--area", "0,0,0,5"], "positive"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--engine", "dask", "--scheduler", "notaurl"], "--scheduler"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--engine", "dask", "--scheduler", "tcp://host"], "--scheduler"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--engine", "dask", "--scheduler", "http://h:1/x"], "--scheduler"),
    ("sweep", ["sweep", "--out", "{d}/sw", "--engine", "dask", "--scheduler", "tcp://127.0.0.1:1"],
     "cannot connect"),
    ("replay", ["replay", "{d}/zero.npz", "--video", "{d}/o.mp4"], "no frames"),
    ("replay", ["replay", "{d}/servo.npz", "--video", "{d}/o.mp4", "--periods", "5:2"], "--periods"),
    ("replay", ["replay", "{d}/servo.npz", "--video", "{d}/o.mp4", "--periods", "x"], "--periods"),
    ("replay", ["replay", "{d}/servo.npz"], "nothing to write"),
    ("replay", ["replay", "{d}/servo.npz", "--frames", "3:5"], "--periods"),
    ("replay", ["replay", "{d}/servo.npz", "--frames", "{d}/good.png"], "is a file"),
    ("replay", ["replay", "{d}", "--video", "{d}/o.mp4"], "directory"),
    ("calibrate", ["calibrate", "{d}/zero.npz", "--out", "{d}/m.json"], "frames"),
    ("calibrate", ["calibrate", "{d}", "--out", "{d}/m.json"], "directory"),
    ("calibrate", ["calibrate", "{d}/good.png", "--out", "{d}/m.json"], "good.png"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/m.json", "--mode", "nosuch"],
     "invalid choice"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/m.json", "--lag", "x"], "--lag"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/no/m.json"], "does not exist"),
    ("calibrate", ["calibrate", "{d}/short.npz", "--out", "{d}/short.npz"], "input log"),
    ("analyze", ["analyze", "geometry", "--grid-deg", "inf"], "--grid-deg"),
    ("analyze", ["analyze", "attraction", "--grid-deg", "10"], "--grid-deg"),
    ("analyze", ["analyze", "attraction", "--movable", "bogus"], "--movable"),
    ("record", ["record", "--out", "{d}/r.npz", "--cameras", "nosuch"], "invalid choice"),
    ("record", ["record", "--out", "{d}/r.npz", "--motion", "nosuch"], "invalid choice"),
    ("record", ["record", "--out", "{d}/x.png"], "directory"),
    # partial outputs and results that claim too much
    ("servo", ["servo", "--out", "{d}/s", "--seed", "-1"], "--seed"),
    ("record", ["record", "--out", "{d}/r.npz", "--region", "j0=-60:60,j1=-30:135,j2=5:160", "--samples",
                "4", "--quiet"], "tracked"),
    ("servo", ["servo", "--out", "{d}/s", "--video", "{d}/o.avi"], ".mp4"),
    ("servo", ["servo", "--out", "{d}/s", "--video", "{d}"], ".mp4"),
    ("servo", ["servo", "--out", "{d}/s", "--frames", "{d}/good.png"], "is a file"),
    ("servo", ["servo", "--out", "{d}/s", "--map", "{d}/zero.json"], "zero"),
    # lvs convert and --bag: the run log and the bag's path
    ("convert", ["convert", "{d}/missing.npz", "{d}/o.mcap"], "missing.npz"),
    ("convert", ["convert", "{d}/text.npz", "{d}/o.mcap"], "text.npz"),
    ("convert", ["convert", "{d}/nan.npz", "{d}/o.mcap"], "NaN"),
    ("convert", ["convert", "{d}/short.npz", "{d}/good.png"], "good.png"),
    ("convert", ["convert", "{d}/short.npz", "{d}"], ".mcap"),
    ("servo", ["servo", "--bag", "{d}/good.png"], "good.png"),
    ("record", ["record", "--out", "{d}/r.npz", "--bag", "{d}/good.png"], "good.png"),
    # sweep tables: checked where they are read
    ("sweep", ["sweep", "--out", "{d}/sw_cut", "--episodes", "3"], "line 3"),
    ("sweep", ["sweep", "--out", "{d}/sw_text", "--episodes", "3"], "final_error_mm"),
    ("sweep", ["sweep", "--out", "{d}/sw_bool", "--episodes", "3"], "converged"),
    ("sweep", ["sweep", "--out", "{d}/sw_header", "--episodes", "3"], "header"),
]


def _png(path: Path, rgb: np.ndarray) -> None:
    """Write an 8-bit RGB PNG with zlib alone (no image library needed here)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[i].astype(np.uint8).tobytes() for i in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def make_fixtures(d: Path) -> None:
    """Valid files and broken copies of them in folder ``d``."""
    from lvs.calibration.design import model_map
    from lvs.model.camera import CameraParameters
    from lvs.model.geometry import Geometry
    from lvs.runtime.log import RunLogWriter

    g = Geometry()
    cam = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    # a short but valid log (too few frames to calibrate on)
    with RunLogWriter(str(d / "short.npz"), kind="record", geometry=g, camera=cam, seed=0) as log:
        for k in range(5):
            j = np.radians([0.0, 40.0 + k, 80.0])
            log.append(t=k / 30, joints=j, joint_velocity_cmd=np.zeros(3), camera_angles=np.zeros(3),
                       hand_raw=np.array([160.0 + k, 150.0 + k, 120.0, 120.0]),
                       hand_smooth=np.array([160.0 + k, 150.0 + k, 120.0, 120.0]),
                       target_raw=np.full(4, np.nan), target_smooth=np.full(4, np.nan),
                       hand_valid=True, target_valid=False, cameras_moving=False)
    good = (d / "short.npz").read_bytes()
    (d / "empty.npz").write_bytes(b"")
    (d / "truncated.npz").write_bytes(good[: len(good) // 2])
    (d / "text.npz").write_text("t,joints\n0,1\n")
    with np.load(d / "short.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    np.savez(d / "pickle.npz", **{**arrays, "joints": np.array([{"j": 1}] * 5, dtype=object)})
    nan = dict(arrays)
    nan["joints"] = arrays["joints"].copy()
    nan["joints"][2, 1] = np.nan
    np.savez(d / "nan.npz", **nan)
    np.savez(d / "schema.npz", **{**arrays, "meta": np.array(json.dumps({**meta, "schema_version": 99}))})
    np.savez(d / "nometa.npz", **{k: v for k, v in arrays.items() if k != "meta"})
    np.savez(d / "shape.npz", **{**arrays, "joints": arrays["joints"][:, :2]})
    np.savez(d / "strings.npz", **{**arrays, "joints": np.array([["a", "b", "c"]] * 5)})
    # maps
    m = model_map(g, step_deg=5.0)
    m.save(str(d / "good.json"))
    text = (d / "good.json").read_text()
    obj = json.loads(text)
    (d / "empty.json").write_text("")
    (d / "truncated.json").write_text(text[: len(text) // 2])
    (d / "list.json").write_text("[1, 2, 3]")
    (d / "nan.json").write_text(json.dumps({**obj, "R": [[float("nan")] * 3] * 3}))
    (d / "schema.json").write_text(json.dumps({**obj, "schema_version": 0}))
    (d / "R_string.json").write_text(json.dumps({**obj, "R": "identity"}))
    (d / "metrics.json").write_text(json.dumps({"converged": True, "final_error_mm": 0.1}))
    # maps whose R would leave L-VS idle or wrong (issue 27)
    R = np.array(obj["R"])
    u, sv, vt = np.linalg.svd(R[1:, :2])
    rank1, j0 = R.copy(), R.copy()
    rank1[1:, :2] = sv[0] * np.outer(u[:, 0], vt[0])
    j0[0, 0] = 0.5
    for name, a in (("zero", np.zeros((3, 3))), ("rank1", rank1), ("scaled", R * 1e-3), ("planar_j0", j0)):
        (d / f"{name}.json").write_text(json.dumps({**obj, "R": a.tolist()}))
    model_map(g, step_deg=5.0, dims="3d").save(str(d / "map3d.json"))
    # camera files
    c = {"px": cam.px, "py": cam.py, "u0": cam.u0, "v0": cam.v0, "resolution": [cam.width, cam.height]}
    for name, changed in (("kud", {"kud": 1e6}), ("kdu", {"kdu": -40.0}), ("pxbool", {"px": True}),
                          ("u0far", {"u0": 5000.0}), ("res", {"resolution": [320]}),
                          ("pyneg", {"py": -3.0})):
        (d / f"cam_{name}.json").write_text(json.dumps({**c, **changed}))
    (d / "cam_u0nan.json").write_text(json.dumps(c).replace(str(cam.u0), "NaN"))
    (d / "cam_nopx.json").write_text(json.dumps({k: v for k, v in c.items() if k != "px"}))
    (d / "cam_list.json").write_text("[1, 2]")
    # a log cut before its first frame, a short servo log, a text file posing as a video, a
    # directory posing as an image
    servo_meta = np.array(json.dumps({**meta, "kind": "servo"}))
    np.savez(d / "servo.npz", **{**arrays, "meta": servo_meta})
    np.savez(d / "zero.npz", **{k: (servo_meta if k == "meta" else v[:0]) for k, v in arrays.items()})
    (d / "fake.mp4").write_text("not a video\n")
    from lvs.studies.sweep import COLUMNS
    row = {c: "" for c in COLUMNS}
    row.update(episode="0", seed="0", law="lvs", converged="1", stop_reason="converged", final_error_mm="0.1")
    for name, rows in (("cut", [row, {**row, "episode": "1", "law": None}, {**row, "episode": "2"}]),
                       ("text", [{**row, "final_error_mm": "abc"}]), ("bool", [{**row, "converged": "yes"}])):
        (d / f"sw_{name}").mkdir()
        lines = [",".join(COLUMNS)] + [",".join(v for v in r.values() if v is not None) for r in rows]
        (d / f"sw_{name}" / "episodes.csv").write_text("\n".join(lines) + "\n")
    (d / "sw_header").mkdir()
    (d / "sw_header" / "episodes.csv").write_text("id,result\n0,ok\n")
    (d / "x.png").mkdir()
    # images
    img = np.full((60, 80, 3), 255, np.uint8)
    yy, xx = np.mgrid[:60, :80]
    img[(yy - 30) ** 2 + (xx - 40) ** 2 <= 36] = (255, 0, 0)
    _png(d / "good.png", img)
    _png(d / "blank.png", np.full((60, 80, 3), 255, np.uint8))
    png = (d / "good.png").read_bytes()
    (d / "empty.png").write_bytes(b"")
    (d / "truncated.png").write_bytes(png[: len(png) // 2])
    (d / "text.png").write_text("not an image\n")


#: Output arguments that get a name of their own per case, so that cases run at once never
#: meet on one output (whose lock would refuse the second).
OUTPUTS = ("{d}/sw", "{d}/o", "{d}/s", "{d}/r.npz", "{d}/e")


def run_case(args: list[str], d: Path, timeout: float = 60.0, case: int = 0) -> tuple[int, str]:
    """Run ``lvs ARGS`` ({d} replaced); return (exit status, standard error)."""
    argv = [(f"{a}-{case}" if a in OUTPUTS else a).replace("{d}", str(d)) for a in args]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("LVS_DEBUG", None)
    p = subprocess.run([sys.executable, "-m", "lvs.cli", *argv], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stderr


def run_all(d: Path, workers: int = 3) -> list[tuple[str, list[str], str, int, str]]:
    """Every case: (command, args, expected word, exit status, stderr)."""
    with ThreadPoolExecutor(workers) as pool:
        answers = list(pool.map(lambda ic: run_case(ic[1][1], d, case=ic[0]), enumerate(CASES)))
    return [(*c, rc, err) for c, (rc, err) in zip(CASES, answers, strict=True)]


def table(results, d: Path) -> str:
    """The markdown table of docs/bad-inputs.md."""
    rows = ["| # | command | exit | what the program answered (stderr) |", "|---|---|---|---|"]
    for i, (_, args, _, rc, err) in enumerate(results, 1):
        cmd = " ".join(["lvs", *args]).replace("{d}/", "").replace("{d}", "DIR")
        ans = err.strip().replace(str(d) + "/", "").replace(str(d), "DIR").replace("|", "\\|")
        rows.append(f"| {i} | `{cmd}` | {rc} | {ans} |")
    return "\n".join(rows)


def snapshot(d: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under ``d``: relative path -> (size, modification time in ns) of a
    file, (-1, 0) of a folder (a lock taken and removed in it changes its time, not its content)."""
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns) if p.is_file() else (-1, 0)
            for p in d.rglob("*")}


#: The one case that is no bad input: an image without the blob is a result of tracking (exit 1).
NOT_BAD_INPUT = {("track", "{d}/blank.png"): 1}


def clean(result) -> bool:
    """One line on stderr, exit status 2 (or the status of :data:`NOT_BAD_INPUT`), no traceback."""
    _, args, _, rc, err = result
    return (rc == NOT_BAD_INPUT.get(tuple(args), 2) and len(err.strip().splitlines()) == 1
            and "Traceback" not in err)


#: What no single command line can show: interruptions and two runs at once, and the test
#: that runs each (a Done-when line of the issue each).
INTERRUPTIONS = [
    ("Ctrl-C at 20 seeded moments of `lvs record` and 20 of `lvs servo` (compiled code included)",
     "exit 130 each; every file left loads and its header says `complete: false`; no temporary file "
     "or lock left", "tests/test_interrupt.py::test_twenty_sigints_of_record_and_twenty_of_servo_exit_"
     "130_with_files_marked"),
    ("two `lvs servo --out D` at once", "the second: one line naming --out, exit 2; D holds the first "
     "run, whole", "tests/test_interrupt.py::test_two_servo_runs_on_one_out"),
    ("a run SIGKILLed while it holds --out", "the next run owns D (the kernel dropped the lock)",
     "tests/test_interrupt.py::test_a_dead_run_leaves_no_lock_that_blocks"),
    ("SIGKILL of `lvs sweep --workers 2`", "no worker and no resource tracker alive 5 s later; the rerun "
     "runs the failed and the missing episodes only", "tests/test_sweep_kill.py"),
    ("SIGKILL of `lvs learn` at episode k", "the rerun resumes after the last saved episode and ends with "
     "the uninterrupted run's R, to the last bit", "tests/test_learning.py::test_learn_killed_at_episode_k_"
     "resumes_at_k_plus_1_and_ends_with_the_uninterrupted_map"),
]


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="lvs-bad-") as tmp:
        d = Path(tmp)
        make_fixtures(d)
        before = snapshot(d)
        results = run_all(d)
        after = snapshot(d)
        left = sorted(k for k in after if before.get(k) != after[k])
        bad = [r for r in results if not clean(r)]
        doc = ROOT / "docs" / "bad-inputs.md"
        doc.parent.mkdir(exist_ok=True)
        doc.write_text(
            "# Bad inputs and what lvs answers\n\n"
            f"Generated by `PYTHONPATH=. python benchmarks/bad_inputs.py` from real runs: {len(results)} "
            f"cases, {len(results) - len(bad)} answered with one line on stderr and exit status 2 "
            "(a usage or input error; 3 would be an internal error, a bug), but the blank image, which "
            "is no bad input (no blob found: exit 1); files written or changed "
            f"in DIR by all of them together: {len(left)}{' (' + ', '.join(left) + ')' if left else ''}.\n"
            "Files: DIR holds a valid short log (`short.npz`), map (`good.json`) and image (`good.png`) "
            "and broken copies (empty, truncated, wrong type, wrong schema, NaN inside, pickled); maps "
            "whose R is zero, rank-1, scaled by 1e-3 or planar with a j0 row; camera files with one "
            "bad key each (`cam_*.json`); a 0-frame log (`zero.npz`), a text file named `fake.mp4` "
            "and a folder named `x.png`. Outputs (`s`, `sw`, `o`, `r.npz`, `e`) get a name of their "
            "own per case.\n\n"
            + table(results, d) + "\n\n"
            "## Interruptions and two runs at once\n\n"
            "Not one command line each, so run by the tests named here (`pytest -m slow` runs them):\n\n"
            "| what | what must happen | test |\n|---|---|---|\n"
            + "".join(f"| {w} | {m} | `{t}` |\n" for w, m, t in INTERRUPTIONS))
        print(f"{len(results)} cases, {len(bad)} not one clean line with exit 2, {len(left)} files left "
              f"or changed; wrote {doc}")
        for r in bad:
            print("  BAD:", r[1], r[3], r[4].strip()[-300:])
        for k in left:
            print("  LEFT:", k)
        return 1 if bad or left else 0


if __name__ == "__main__":
    sys.exit(main())
