"""Learn the matrix R of eq (5) (and R_px of eq 8) from a run log; write MAP.json.

Modes:
  absolute      fit j = R V + C over every valid frame, V from the hand's image
                features by eq (4) plus the logged camera angles (or cameras fixed).
  differential  from pairs of frames between which the cameras were still: the mean
                forward map dV = M dj, R = M^-1. Needs no camera angle and no intercept.

The fit is planar (the paper's level plane: R 2x2 from (gamma, theta) to (j1, j2)) or 3-D
(j0 in use, R 3x3, delta enters): chosen from the logged spread of j0 unless --dims says.
Prints the residual RMS (deg), the condition numbers of the data and of R, the share of the
region the data cover and the samples used. Degenerate data is refused with one line naming the cause;
data too thin to trust (under 25 % of the region, a planar fit of 3-D data) is refused too,
or fitted with a warning under --force.

From a ROS 2 bag (.mcap, .db3 or a rosbag2 directory; needs the extra .[ros]): --left and
--right name the image topics (Image rgb8/bgr8/rgba8/bgra8/mono8 or CompressedImage JPEG/PNG),
--joints the JointState topic. Left and right are paired by header stamp (pairs more than
--max-skew-ms apart are dropped and counted), the joints are interpolated by name at each
pair's time, the tracker runs on every pair, and the fit is the run log's. Without
--camera-joints no camera angle is known: the default mode is then differential. The
intrinsics are the left camera's CameraInfo unless --camera says otherwise.

Examples:
  lvs calibrate explore.npz --out map.json
  lvs calibrate explore.mcap --left /lvs/left/image/compressed --right /lvs/right/image/compressed \\
      --joints /lvs/joint_states --camera-joints alpha_L,alpha_R,alpha_D --out map.json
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
    p.add_argument("log", metavar="LOG|BAG",
                   help="run log (.npz) written by lvs record or lvs servo, or a ROS 2 bag")
    p.add_argument("--out", required=True, metavar="MAP.json", help="where to write the map")
    p.add_argument("--mode", choices=("absolute", "differential"), default=None,
                   help="absolute: eq (5) with camera angles or fixed cameras; differential: "
                        "still stretches only, no camera angle (default: absolute; differential "
                        "for a bag without --camera-joints)")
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
    p.add_argument("--lag", type=_positive_int, default=None, metavar="FRAMES",
                   help="differential mode: frames between the two frames of a pair, at least 1 "
                        "(default 5)")
    p.add_argument("--force", action="store_true",
                   help="fit data that is refused otherwise (coverage under 25 %%, e.g. a single "
                        "servo path; a planar fit of data whose j0 moves), with a warning")
    p.add_argument("--json", action="store_true", help="print the map as JSON on standard output")
    add_camera_file_option(p)
    b = p.add_argument_group("from a ROS 2 bag")
    b.add_argument("--left", metavar="TOPIC", help="left camera's Image or CompressedImage topic")
    b.add_argument("--right", metavar="TOPIC", help="right camera's Image or CompressedImage topic")
    b.add_argument("--joints", metavar="TOPIC", help="the JointState topic")
    b.add_argument("--arm-joints", metavar="NAME,NAME,NAME", default="j0,j1,j2",
                   help="names of j0, j1, j2 in the joint states (default j0,j1,j2)")
    b.add_argument("--camera-joints", metavar="NAME,NAME,NAME", default=None,
                   help="names of alpha_L, alpha_R, alpha_D (lvs writes alpha_L,alpha_R,alpha_D); "
                        "default none: camera-angle-free")
    b.add_argument("--max-skew-ms", type=float, default=10.0, metavar="MS",
                   help="largest stamp difference of a left-right pair (default 10)")
    b.add_argument("--markers", metavar="M.json", default=None,
                   help='marker colours and shapes: {"hand": {"shape": "sphere", "color": [R, G, B]}, '
                        '"target": {...}, "background": [R, G, B]}')


_BAG_ONLY = ("left", "right", "joints", "camera_joints", "markers")


def _log_from_bag(args: argparse.Namespace):
    """The bag's pairs as a run log; prints what was used and dropped."""
    from lvs.calibration.bag import log_from_bag  # import cost: see lvs.commands
    from lvs.model.markers import Markers  # import cost: see lvs.commands
    from lvs.runtime.bag import Bag  # import cost: see lvs.commands

    missing = [f"--{o}" for o in ("left", "right", "joints") if getattr(args, o) is None]
    if missing:
        with Bag(args.log) as bag:
            have = ", ".join(f"{t} ({m.rsplit('/', 1)[-1]})" for t, m in sorted(bag.topics.items()))
        raise ValueError(f"{args.log}: a bag needs {', '.join(missing)} TOPIC; it has {have or 'no topics'}")
    if not (np.isfinite(args.max_skew_ms) and args.max_skew_ms >= 0):
        raise ValueError(f"--max-skew-ms {args.max_skew_ms}: must be 0 or more")
    names = {o: None if getattr(args, o) is None else [n.strip() for n in getattr(args, o).split(",")]
             for o in ("arm_joints", "camera_joints")}
    cam = load_camera_file(args)
    log, stats = log_from_bag(args.log, args.left, args.right, args.joints,
                              arm_joints=names["arm_joints"], camera_joints=names["camera_joints"],
                              max_skew_s=args.max_skew_ms * 1e-3, camera=cam,
                              markers=Markers.load(args.markers) if args.markers else None)
    print(f"bag: {stats.used} pairs used, {stats.dropped_skew} dropped for skew (> {args.max_skew_ms:g} ms), "
          f"{stats.dropped_marker} for a missing marker, {stats.dropped_joints} outside the joint states; "
          f"intrinsics from {stats.camera_source}", file=sys.stderr if args.json else sys.stdout)
    if stats.used == 0:
        hints = [h for n, h in ((stats.dropped_marker, "the markers were not found: give --markers "
                                 "with the bag's marker colours"),
                                (stats.dropped_skew, "the eyes' stamps are apart: raise --max-skew-ms"),
                                (stats.dropped_joints,
                                 "no joint states at the images' times: check --joints"))
                 if n]
        raise ValueError(f"{args.log}: no stereo pair to calibrate from; " + ("; ".join(hints) or
                         "the bag has no image pairs on --left and --right"))
    return log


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
    from lvs.runtime.bag import is_bag  # import cost: see lvs.commands

    bag = is_bag(args.log)
    if args.mode is None:  # a bag without camera joints knows no camera angle
        args.mode = "differential" if bag and not args.camera_joints else "absolute"
    if args.lag is not None and args.mode != "differential":
        raise ValueError("--lag applies to --mode differential only")
    if args.loss is not None and not args.robust:
        raise ValueError(f"--loss {args.loss}: the loss is that of the robust fit; add --robust")
    if bag:
        log = _log_from_bag(args)
    else:
        given = [f"--{o.replace('_', '-')}" for o in _BAG_ONLY if getattr(args, o) is not None]
        if given:
            raise ValueError(f"{', '.join(given)}: for a ROS 2 bag only; {args.log} is a run log")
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
