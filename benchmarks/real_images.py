"""The dot tracker on real camera images: the figures of issue 13's Done-when lines.

Run: ``PYTHONPATH=. python benchmarks/real_images.py --data DIR [--json]``, DIR holding
``visp-mire2/``, ``visp-grid36/``, ``visp-circles/`` and ``visp-blob/`` (default
``$LVS_REAL_DATA``, else ``../shared/data/real`` next to the repository; see the README,
'Real images'). No ground truth comes with the images; each figure has its own reference:

* mire-2 (501 frames, ``--init`` at the disc and the four dots of frame 1, through
  ``lvs track`` with --csv and --overlay): dots lost, and each centre's distance to an
  independent estimate (the binary centroid of Otsu's threshold of the dot's own window);
  the largest frame-to-frame steps at frames 2-4 and 201; the overlay's frames and its drawn
  red centres against the CSV's;
* the grids: dots found per image and the RMS residual of the 6x6 grid's homography;
  ``lvs calibrate-camera``'s reprojection RMS on the five ``visp-circles`` images;
* the blob tutorial's target: dots found;
* synthetic grey-level dots (dark on light, light on dark, radii 3-30 px): centre RMS, clean
  and with noise of sigma 5 grey levels.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from lvs.vision import synthetic as syn
from lvs.vision.dot import DotTracker, find_dots
from lvs.vision.grid import homography_rms, order_grid

ROOT = Path(__file__).resolve().parent.parent
#: where a user clicks in mire-2's first frame: the disc, then the four small dots
MIRE2_INIT = [(160, 213), (85, 179), (215, 167), (243, 248), (93, 266)]


def otsu_centroid(img: np.ndarray, uv: np.ndarray, half: int) -> np.ndarray:
    """Independent centre (the tests' reference too): binary centroid of the region holding
    ``uv`` above Otsu's threshold of the window's own histogram (no code of the tracker)."""
    u, v = int(round(uv[0])), int(round(uv[1]))
    x0, y0 = max(u - half, 0), max(v - half, 0)
    win = img[y0:v + half + 1, x0:u + half + 1]
    t, _ = cv2.threshold(win, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    _, lab = cv2.connectedComponents((win > t).astype(np.uint8), connectivity=8)
    ys, xs = np.nonzero(lab == lab[v - y0, u - x0])
    return np.array([xs.mean() + x0, ys.mean() + y0])


def _lvs(*argv):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "lvs.cli", *argv], capture_output=True, text=True,
                          env=env, cwd=ROOT)


def mire2(data: Path, tmp: Path) -> dict:
    pattern = str(data / "visp-mire2" / "image.%04d.png")
    argv = ["track", pattern, "--csv", str(tmp / "mire2.csv"), "--overlay", str(tmp / "mire2.mp4")]
    for u, v in MIRE2_INIT:
        argv += ["--init", f"{u},{v}"]
    t0 = time.perf_counter()
    r = _lvs(*argv)
    wall = time.perf_counter() - t0
    with open(tmp / "mire2.csv") as f:
        rows = list(csv.DictReader(f))
    n = 1 + max(int(x["frame"]) for x in rows)
    k = len(MIRE2_INIT)
    lost = sum(1 for x in rows if x["u"] == "")
    uv = np.array([[float(x["u"] or "nan"), float(x["v"] or "nan")] for x in rows]).reshape(n, k, 2)
    halves = [45] + [12] * (k - 1)
    err = np.full((n, k), np.nan)
    for f in range(n):
        img = cv2.imread(pattern % (f + 1), cv2.IMREAD_GRAYSCALE)
        for j in range(k):
            if np.isfinite(uv[f, j, 0]):
                err[f, j] = np.hypot(*(otsu_centroid(img, uv[f, j], halves[j]) - uv[f, j]))
    step = np.hypot(*np.diff(uv, axis=0).transpose(2, 0, 1))
    cap = cv2.VideoCapture(str(tmp / "mire2.mp4"))
    drawn, worst = 0, 0.0
    while True:
        ok, fr = cap.read()
        if not ok:
            break
        red = np.clip(fr[:, :, 2].astype(float) - np.maximum(fr[:, :, 0], fr[:, :, 1]), 0, None)
        for j in range(k):
            u, v = uv[drawn, j]
            u0, v0 = int(u) - 6, int(v) - 6
            patch = red[v0:v0 + 13, u0:u0 + 13]
            patch = np.where(patch > 0.3 * patch.max(), patch, 0).astype(np.float32)
            m = cv2.moments(patch)
            worst = max(worst, float(np.hypot(m["m10"] / m["m00"] + u0 - u, m["m01"] / m["m00"] + v0 - v)))
        drawn += 1
    return {"frames": n, "dots": k, "exit_status": r.returncode, "lost_rows": lost,
            "coasted_rows": sum(1 for x in rows if "coasted" in x["flags"]),
            "centre_vs_otsu_median_px": float(np.nanmedian(err)),
            "centre_vs_otsu_p95_px": float(np.nanpercentile(err, 95)),
            "centre_vs_otsu_max_px": float(np.nanmax(err)),
            "per_dot_median_px": np.nanmedian(err, axis=0).round(3).tolist(),
            "per_dot_p95_px": np.nanpercentile(err, 95, axis=0).round(3).tolist(),
            "largest_step_frames_2_4_px": float(np.nanmax(step[0:3])),
            "steps_at_frame_201_px": step[199].round(2).tolist(),
            "overlay_frames": drawn, "overlay_worst_centre_px": worst,
            "lvs_track_wall_s": wall, "ms_per_frame": 1e3 * wall / n}


def grids(data: Path) -> dict:
    out = {}
    for folder, pattern in (("visp-grid36", "grid36-*.png"), ("visp-circles", "circles-*.jpg")):
        for p in sorted((data / folder).glob(pattern)):
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            dots = find_dots(img)
            rms = None
            if len(dots) == 36:
                rms = homography_rms(order_grid(np.array([d.center for d in dots]), 6, 6), 6, 6)
            out[p.name] = {"dots": len(dots), "homography_rms_px": rms}
    return out


def calibration(data: Path, tmp: Path) -> dict:
    images = [str(p) for p in sorted((data / "visp-circles").glob("circles-*.jpg"))]
    res = {}
    for name, extra in (("no_distortion", []), ("distortion", ["--distortion"])):
        out = tmp / f"cam-{name}.json"
        r = _lvs("calibrate-camera", *images, "--grid", "6x6", "--spacing-mm", "34", "--out", str(out),
                 *extra)
        if r.returncode:
            res[name] = {"error": r.stderr.strip()}
            continue
        cam = json.loads(out.read_text())
        res[name] = {k: cam[k] for k in ("px", "py", "u0", "v0", "kud", "kdu", "rms_px", "rms_per_image_px")}
    return res


def blob_target(data: Path) -> dict:
    img = cv2.imread(str(data / "visp-blob" / "target.pgm"), cv2.IMREAD_GRAYSCALE)
    return {"dots": len(find_dots(img))}


def synthetic(n: int = 200) -> dict:
    size = (160, 120)
    out = {}
    for dot, bg, name in ((30, 220, "dark_on_light"), (230, 40, "light_on_dark")):
        for sigma in (0.0, 5.0):
            rng = np.random.default_rng(int(sigma) + dot)
            err = []
            for _ in range(n):
                r = rng.uniform(3, 30)
                c = np.array([rng.uniform(r + 4, size[0] - r - 5), rng.uniform(r + 4, size[1] - r - 5)])
                img = syn.compose(size, (bg,) * 3, [(syn.disc(size, c, r), (dot,) * 3)])
                if sigma:
                    img = syn.add_noise(img, sigma, rng, grey=True)
                d = DotTracker().init(syn.to_uint8(img)[:, :, 0], np.rint(c))
                err.append(d.center - c)
            out[f"{name}_sigma{sigma:g}_rms_px"] = float(np.sqrt((np.array(err) ** 2).sum(axis=1).mean()))
    return out


def main() -> int:
    default = os.environ.get("LVS_REAL_DATA", str(ROOT.parent / "shared" / "data" / "real"))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=default, help=f"folder of the real image sets (default {default})")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    data = Path(args.data)
    if not (data / "visp-mire2").is_dir():
        print(f"real_images: {data} holds no visp-mire2/; give --data DIR (see the README, 'Real images')",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        res = {"mire2": mire2(data, Path(tmp)), "grids": grids(data),
               "calibrate_camera_circles": calibration(data, Path(tmp)), "blob_target": blob_target(data),
               "synthetic": synthetic()}
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    m = res["mire2"]
    print(f"mire-2: {m['frames']} frames x {m['dots']} dots, exit {m['exit_status']}, lost rows "
          f"{m['lost_rows']}, coasted rows {m['coasted_rows']}; centre vs Otsu centroid: median "
          f"{m['centre_vs_otsu_median_px']:.3f} px, 95th {m['centre_vs_otsu_p95_px']:.3f} px, "
          f"max {m['centre_vs_otsu_max_px']:.3f} px")
    print(f"  per dot median {m['per_dot_median_px']}, 95th {m['per_dot_p95_px']}")
    print(f"  largest step frames 2-4: {m['largest_step_frames_2_4_px']:.1f} px; steps at 201: "
          f"{m['steps_at_frame_201_px']} px; lvs track {m['ms_per_frame']:.1f} ms/frame")
    print(f"  overlay: {m['overlay_frames']} frames decoded, worst drawn centre "
          f"{m['overlay_worst_centre_px']:.2f} px from the CSV's")
    for name, g in res["grids"].items():
        rms = "-" if g["homography_rms_px"] is None else f"{g['homography_rms_px']:.3f} px"
        print(f"{name}: {g['dots']} dots, homography RMS {rms}")
    for name, c in res["calibrate_camera_circles"].items():
        if "error" in c:
            print(f"calibrate-camera visp-circles ({name}): {c['error']}")
            continue
        print(f"calibrate-camera visp-circles ({name}): RMS {c['rms_px']:.3f} px (worst image "
              f"{max(c['rms_per_image_px']):.3f}); px {c['px']:.1f} py {c['py']:.1f} u0 {c['u0']:.1f} "
              f"v0 {c['v0']:.1f} kud {c['kud']:.4f}")
    print(f"visp-blob/target.pgm: {res['blob_target']['dots']} dots")
    for k, v in res["synthetic"].items():
        print(f"synthetic {k}: {v:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
