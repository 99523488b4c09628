"""Learn the matrix R of eq (5) (and R_px of eq 8) from a run log; write MAP.json.

Modes:
  absolute      fit j = R V + C over every valid frame, V from the hand's image
                features by eq (4) plus the logged camera angles (or cameras fixed).
  differential  from pairs of frames between which the cameras were still: the mean
                forward map dV = M dj, R = M^-1. Needs no camera angle and no intercept.

The fit is planar (the paper's level plane: R 2x2 from (gamma, theta) to (j1, j2)) or 3-D
(j0 in use, R 3x3, delta enters): chosen from the logged spread of j0 unless --dims says.
Prints the residual RMS (deg), the condition numbers of the data and of R, the share of the region the data
cover and the samples used. Degenerate data is refused with one line naming the cause;
data too thin to trust (under 25 % of the region, a planar fit of 3-D data) is refused too,
or fitted with a warning under --force.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings

import numpy as np

from lvs.commands import add_camera_file_option, load_camera_file

HELP = "learn R (eq 5) from a run log and write MAP.json"


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="run log (.npz) written by lvs record or lvs servo")
    p.add_argument("--out", required=True, metavar="MAP.json", help="where to write the map")
    p.add_argument("--mode", choices=("absolute", "differential"), default="absolute",
                   help="absolute: eq (5) with camera angles or fixed cameras; differential: "
                        "still stretches only, no camera angle (default: absolute)")
    p.add_argument("--form", choices=("atan", "linear"), default="atan",
                   help="image part of eq (4): arctangent (default) or the paper's linear form")
    p.add_argument("--robust", action="store_true",
                   help="robust loss (scipy least_squares) against tracker outliers")
    p.add_argument("--loss", choices=("cauchy", "soft_l1", "huber", "arctan"), default=None,
                   help="the robust loss with --robust (default: cauchy for absolute, soft_l1 "
                        "for differential)")
    p.add_argument("--dims", choices=("auto", "planar", "3d"), default="auto",
                   help="planar (j1, j2 from gamma, theta) or 3d; auto: 3d when j0 moves")
    p.add_argument("--features", choices=("raw", "smooth"), default="raw",
                   help="hand features to use (default: raw tracker output)")
    p.add_argument("--lag", type=_positive_int, default=None,
                   help="differential mode: frames between the two frames of a pair (default 5)")
    p.add_argument("--force", action="store_true",
                   help="fit data that is refused otherwise (coverage under 25 %%, e.g. a single "
                        "servo path; a planar fit of data whose j0 moves), with a warning")
    p.add_argument("--json", action="store_true", help="print the map as JSON on standard output")
    add_camera_file_option(p)


def run(args: argparse.Namespace) -> int:
    from lvs.calibration.maps import MapError, region_to_deg  # import cost: see lvs.commands
    from lvs.runtime.log import load_log  # import cost: see lvs.commands

    out_dir = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(out_dir):
        raise MapError(f"--out {args.out}: directory {out_dir} does not exist")
    if os.path.isdir(args.out):
        raise MapError(f"--out {args.out}: is a directory; give a file name such as MAP.json")
    if os.path.exists(args.out) and os.path.exists(args.log) and os.path.samefile(args.out, args.log):
        raise MapError(f"--out {args.out}: is the input log; choose another file name")
    if args.lag is not None and args.mode != "differential":
        raise ValueError("--lag applies to --mode differential only")
    if args.loss is not None and not args.robust:
        raise ValueError(f"--loss {args.loss}: the loss is that of the robust fit; add --robust")
    log = load_log(args.log)
    cam = load_camera_file(args, (log.camera.width, log.camera.height))
    if cam is not None:  # the features are normalised with the believed intrinsics
        log.meta["camera"] = cam.to_dict()
    from lvs.calibration.fit import (  # import cost: see lvs.commands
        DEFAULT_LAG,
        CalibrationWarning,
        calibrate,
    )

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CalibrationWarning)
        m = calibrate(log, args.mode, args.form, robust=args.robust, loss=args.loss, dims=args.dims,
                      features=args.features, lag=args.lag or DEFAULT_LAG, force=args.force)
    for w in caught:
        print(f"lvs calibrate: WARNING (--force): {w.message}", file=sys.stderr)
    m.save(args.out)
    if args.json:
        print(json.dumps(m.to_json_dict(), indent=2))
        return 0
    names = ("j0", "j1", "j2") if m.residual_space == "joint" else ("gamma", "theta", "delta")
    used = m.residual_rms_deg[m.residual_rms_deg > 0]
    total = float(np.sqrt(np.mean(used**2))) if len(used) else 0.0
    region = ", ".join(f"{k[:2]} {lo:g}..{hi:g}" for k, (lo, hi) in region_to_deg(m.region).items())
    what = "frames" if m.mode == "absolute" else "frame pairs"
    print(f"{m.mode} fit, {m.form} form, {m.dims}{', robust ' + m.provenance['loss'] if m.robust else ''}: "
          f"{m.samples} {what} used of {len(log)} logged")
    print(f"residual RMS: {total:.3f} deg in {m.residual_space} space ("
          + ", ".join(f"{n} {v:.3f}" for n, v in zip(names, m.residual_rms_deg, strict=True)) + " deg)")
    data = "centred V" if m.mode == "absolute" else "dj"
    print(f"condition number: data ({data}) {m.condition_number:.3g}, R {m.R_condition_number:.3g}")
    print(f"coverage: {100 * m.coverage:.0f} % of the region ({region} deg)")
    with np.printoptions(precision=3, suppress=True):
        print("R (rad/rad, rows j0 j1 j2, columns gamma theta delta):")
        print(np.array2string(m.R, prefix=""))
        if m.C is not None:
            print(f"C (deg): {np.degrees(m.C)}")
    print(f"wrote {args.out}")
    return 0
