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
    ("servo", ["servo", "--gain", "abc"], "invalid float"),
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
    ("servo", ["servo", "--miscalibrate", "baseline_pct=x"], "baseline_pct"),
    ("servo", ["servo", "--miscalibrate", "nosuch=1"], "nosuch"),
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
    ("record", ["record", "--out", "{d}/r.npz", "--samples", "many"], "invalid int"),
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
    ("experiment", ["experiment", "nosuch"], "invalid choice"),
    ("experiment", ["experiment", "paper", "--out", "{d}/e", "--workers", "0"], "--workers"),
    ("bench", ["bench", "--resolution", "7"], "WxH"),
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


def run_case(args: list[str], d: Path, timeout: float = 60.0) -> tuple[int, str]:
    """Run ``lvs ARGS`` ({d} replaced); return (exit status, standard error)."""
    argv = [a.replace("{d}", str(d)) for a in args]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("LVS_DEBUG", None)
    p = subprocess.run([sys.executable, "-m", "lvs.cli", *argv], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stderr


def run_all(d: Path, workers: int = 3) -> list[tuple[str, list[str], str, int, str]]:
    """Every case: (command, args, expected word, exit status, stderr)."""
    with ThreadPoolExecutor(workers) as pool:
        answers = list(pool.map(lambda c: run_case(c[1], d), CASES))
    return [(*c, rc, err) for c, (rc, err) in zip(CASES, answers, strict=True)]


def table(results, d: Path) -> str:
    """The markdown table of docs/bad-inputs.md."""
    rows = ["| # | command | exit | what the program answered (stderr) |", "|---|---|---|---|"]
    for i, (_, args, _, rc, err) in enumerate(results, 1):
        cmd = " ".join(["lvs", *args]).replace("{d}/", "").replace("{d}", "DIR")
        ans = err.strip().replace(str(d) + "/", "").replace(str(d), "DIR").replace("|", "\\|")
        rows.append(f"| {i} | `{cmd}` | {rc} | {ans} |")
    return "\n".join(rows)


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="lvs-bad-") as tmp:
        d = Path(tmp)
        make_fixtures(d)
        results = run_all(d)
        bad = [r for r in results if r[3] == 0 or len(r[4].strip().splitlines()) != 1
               or "Traceback" in r[4]]
        doc = ROOT / "docs" / "bad-inputs.md"
        doc.parent.mkdir(exist_ok=True)
        doc.write_text(
            "# Bad inputs and what lvs answers\n\n"
            f"Generated by `PYTHONPATH=. python benchmarks/bad_inputs.py` from real runs: {len(results)} "
            f"cases, {len(results) - len(bad)} answered with one line on stderr and a non-zero exit "
            "status. Exit 2 = a usage or input error; 3 would be an internal error (a bug).\n"
            "Files: DIR holds a valid short log (`short.npz`), map (`good.json`) and image (`good.png`) "
            "and broken copies (empty, truncated, wrong type, wrong schema, NaN inside, pickled).\n\n"
            + table(results, d) + "\n")
        print(f"{len(results)} cases, {len(bad)} not one clean line; wrote {doc}")
        for r in bad:
            print("  BAD:", r[1], r[3], r[4].strip()[-300:])
        return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
