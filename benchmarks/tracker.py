"""Blob tracker vs cv2.SimpleBlobDetector on the same synthetic 320x240 frames.

Run: ``PYTHONPATH=. python benchmarks/tracker.py [--frames N] [--json]``. Reports, for clean
frames and for sigma = 5 grey-level noise, the centre RMS error [px] and time per frame [ms] of

* ``detect``: a fresh BlobTracker on the full frame (no track: whole image searched);
* ``track-full``: a running track given full frames (searches a window around the prediction);
* ``track-window``: a running track given only a float32 window at (u0, v0), as the plant renders;
* ``simpleblob``: cv2.SimpleBlobDetector on the grey image,

and the ratios to SimpleBlobDetector, all measured in one run (timings vary between machines).
"""

from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np

from lvs.vision import synthetic as syn
from lvs.vision.blob import BlobTracker

SIZE = (320, 240)


def _simpleblob():
    p = cv2.SimpleBlobDetector_Params()
    p.filterByColor, p.blobColor = True, 0  # red (grey 76) on grey 128: dark blob
    p.filterByArea, p.minArea, p.maxArea = True, 20, 5000
    p.filterByCircularity = p.filterByConvexity = p.filterByInertia = False
    p.minThreshold, p.maxThreshold, p.thresholdStep = 50, 120, 10
    return cv2.SimpleBlobDetector_create(p)


def _sequence(rng, n, sigma):
    """A disc moving ~1.5 px/frame with a random radius 4..20 px: frames (uint8, float) and truth."""
    r = rng.uniform(4, 20)
    c = np.array([rng.uniform(60, 100), rng.uniform(60, 180)])
    vel = rng.uniform(-1.5, 1.5, 2) + np.array([1.5, 0.0])
    out = []
    for _ in range(n):
        c = c + vel
        img = syn.compose(SIZE, (128, 128, 128), [(syn.disc(SIZE, c, r), (255, 0, 0))])
        if sigma:
            img = syn.add_noise(img, sigma, rng)
        out.append((syn.to_uint8(img), img.astype(np.float32), c.copy()))
    return out


def run(frames: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    det = _simpleblob()
    res = {}
    for sigma in (0.0, 5.0):
        errs = {k: [] for k in ("detect", "track-full", "track-window", "simpleblob")}
        times = {k: 0.0 for k in errs}
        n_seq = max(frames // 20, 1)
        for _ in range(n_seq):
            seq = _sequence(rng, 20, sigma)
            tf, tw = BlobTracker("hand"), BlobTracker("hand", image_size=SIZE)
            tf.track(seq[0][0])
            tw.track(seq[0][0])
            for u8, f32, c in seq[1:]:
                t0 = time.perf_counter()
                b = BlobTracker("hand").track(u8)
                times["detect"] += time.perf_counter() - t0
                errs["detect"].append(b.center - c)
                t0 = time.perf_counter()
                b = tf.track(u8)
                times["track-full"] += time.perf_counter() - t0
                errs["track-full"].append(b.center - c)
                u0, v0, w, h = tw.window()
                win = f32[v0:v0 + h, u0:u0 + w]
                t0 = time.perf_counter()
                b = tw.track(win, (u0, v0))
                times["track-window"] += time.perf_counter() - t0
                errs["track-window"].append(b.center - c)
                grey = cv2.cvtColor(u8, cv2.COLOR_RGB2GRAY)
                t0 = time.perf_counter()
                kp = det.detect(grey)
                times["simpleblob"] += time.perf_counter() - t0
                if kp:
                    best = min(kp, key=lambda k: np.hypot(k.pt[0] - c[0], k.pt[1] - c[1]))
                    errs["simpleblob"].append(np.array(best.pt) - c)
                else:
                    errs["simpleblob"].append(np.array([np.nan, np.nan]))
        n = len(errs["detect"])
        row = {}
        for k in errs:
            e = np.array(errs[k])
            ok = ~np.isnan(e).any(axis=1)
            row[k] = {"rms_px": float(np.sqrt((e[ok] ** 2).sum(axis=1).mean())),
                      "ms_per_frame": 1e3 * times[k] / n, "found_fraction": float(ok.mean())}
        sb = row["simpleblob"]
        for k in ("detect", "track-full", "track-window"):
            row[k]["rms_ratio_to_simpleblob"] = row[k]["rms_px"] / sb["rms_px"]
            row[k]["time_ratio_to_simpleblob"] = row[k]["ms_per_frame"] / sb["ms_per_frame"]
        res[f"sigma_{sigma:g}"] = row
        res["frames"] = n
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = run(args.frames)
    if args.json:
        print(json.dumps(res, indent=1))
        return
    print(f"{res['frames']} frames per noise level, 320x240, disc radius 4..20 px")
    for key in ("sigma_0", "sigma_5"):
        print(key)
        for k, r in res[key].items():
            extra = ""
            if "rms_ratio_to_simpleblob" in r:
                extra = (f"  rms x{r['rms_ratio_to_simpleblob']:.3f}"
                         f"  time x{r['time_ratio_to_simpleblob']:.2f} of SimpleBlobDetector")
            print(f"  {k:13s} rms {r['rms_px']:.4f} px  {r['ms_per_frame']:.3f} ms/frame  "
                  f"found {r['found_fraction']:.0%}{extra}")


if __name__ == "__main__":
    main()
