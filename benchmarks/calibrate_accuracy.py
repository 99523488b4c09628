"""Accuracy of the learned R against the model-based R, over seeds (synthetic logs).

    PYTHONPATH=. python benchmarks/calibrate_accuracy.py [--seeds 5]

Logs from the analytic model (tests/_synthlog.py: raster sweeps over the region at 10 deg/s,
30 Hz, 0.1 px noise; ``saccade``: cameras re-pointed by up to 6 deg pan / 4 deg tilt every 8
sweeps, no camera angle logged). Error: the largest |R - R_model| of a row relative to the
largest entry of that row of R_model (the issue's 5 % criterion); mean and max over seeds.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from _synthlog import synthetic_log  # noqa: E402

from lvs.calibration.design import model_map  # noqa: E402
from lvs.calibration.fit import calibrate  # noqa: E402
from lvs.calibration.maps import PAPER_REGION, REGION_3D  # noqa: E402
from lvs.model.geometry import Geometry  # noqa: E402
from lvs.runtime.log import load_log  # noqa: E402


def row_error(R, R_ref):
    keep = np.abs(R_ref).sum(axis=1) > 0
    R, R_ref = R[keep], R_ref[keep]
    return float(np.max(np.abs(R - R_ref) / np.max(np.abs(R_ref), axis=1, keepdims=True)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--3d", dest="three", action="store_true", help="also the 3-D region")
    args = ap.parse_args()
    g = Geometry()
    regions = [("planar", PAPER_REGION, 10.0)] + ([("3d", REGION_3D, 40.0)] if args.three else [])
    with tempfile.TemporaryDirectory() as d:
        for name, region, speed in regions:
            ref = model_map(g, region=region).R
            rows: dict[str, list[float]] = {}
            for seed in range(args.seeds):
                for cams in ("fixed", "saccade"):
                    for outl in (0.0, 0.05):
                        path = os.path.join(d, "log.npz")
                        synthetic_log(path, region=region, seed=seed, cameras=cams, speed_deg_s=speed,
                                      log_angles=cams == "fixed", outlier_share=outl, step_deg=4 if name ==
                                      "planar" else 8)
                        log = load_log(path)
                        for mode in ("absolute", "differential"):
                            if mode == "absolute" and cams == "saccade":
                                continue
                            for form in ("atan", "linear"):
                                for robust in (False, True):
                                    if outl and not robust and form == "linear":
                                        continue
                                    key = (f"{name:6} {mode:12} {form:6} cams={cams:7} "
                                           f"outliers={outl:.0%} {'robust' if robust else 'plain '}")
                                    m = calibrate(log, mode, form, robust=robust)
                                    rows.setdefault(key, []).append(row_error(m.R, ref))
            for key, v in rows.items():
                print(f"{key}  mean {100 * np.mean(v):5.1f} %  max {100 * np.max(v):5.1f} %", flush=True)


if __name__ == "__main__":
    main()
