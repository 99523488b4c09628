"""Record exploration motions with the images in the loop, for 'lvs calibrate'.

The arm visits waypoints covering a joint region (default the paper's fitting region,
j0 = 0, 20 <= j1 <= 60 deg, 60 <= j2 <= 100 deg); every period the tracker's view of the
hand is logged with the joints. ``--plant`` records on any plant (built at the plan's start:
the arm at the first waypoint, the cameras on the region's centre); a waypoint the arm does
not reach (a stall, or 10 s) stops the recording with one line, keeping what was recorded.
The log is rewritten atomically about once a second, so an interrupted recording keeps what
it had.

Examples:
  lvs record --out explore.npz
  lvs record --out saccades.npz --cameras saccade --no-camera-angles
  lvs record --out explore3d.npz --region j0=-20:20,j1=20:60,j2=60:100 --samples 300
  lvs record --out explore.npz --bag explore.mcap
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from lvs.commands import (
    IMAGING_SET_HELP,
    add_camera_file_option,
    add_camera_options,
    add_imaging_options,
    add_plant_options,
    imaging_from_args,
    load_camera_file,
    plant_from_args,
    resolve_camera_options,
)
from lvs.model.geometry import Geometry
from lvs.options import SEED, check_set, owned_out, unique_keys, whole

HELP = "record exploration motions (images in the loop) for calibration"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="LOG", help="run log to write (.npz)")
    p.add_argument("--bag", metavar="OUT.mcap",
                   help="also write the run as a ROS 2 bag (MCAP): images, camera info, joint "
                        "states, features, commands, truth (topics: README; needs .[ros])")
    p.add_argument("--motion", choices=["grid", "random", "sweep"], default="grid",
                   help="waypoints: raster sweeps along each joint over a grid of the others "
                        "(default), uniform random, or a Lissajous sweep")
    p.add_argument("--samples", type=whole(2, 100000), default=44, metavar="N",
                   help="waypoints, 2 to 100000 (default 44: grid sweeps 4 deg apart on the paper's "
                        "region)")
    p.add_argument("--cameras", choices=["fixed", "saccade"], default="fixed",
                   help="fixed on the region (default) or re-pointed every --segment waypoints")
    p.add_argument("--segment", type=whole(1, 100000), default=None, metavar="N",
                   help="waypoints between saccades, with --cameras saccade, 1 to 100000 (default 8)")
    p.add_argument("--no-camera-angles", action="store_true",
                   help="do not log the camera encoders (the differential calibration needs none)")
    p.add_argument("--region", metavar="j0=LO:HI,j1=LO:HI,j2=LO:HI",
                   help="joint region [deg] (default j0=0:0,j1=20:60,j2=60:100)")
    add_camera_options(p)
    add_camera_file_option(p)
    add_plant_options(p)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a geometry parameter, e.g. resolution=640x480, or of the "
                        f"imaging model: {IMAGING_SET_HELP}")
    add_imaging_options(p)
    p.add_argument("--seed", type=SEED, default=0, help="seed, 0 to 2^32-1 (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    resolve_camera_options(args)
    if args.segment is not None and args.cameras != "saccade":
        raise ValueError("--segment: the cameras re-point every --segment waypoints only with "
                         "--cameras saccade; drop it or add --cameras saccade")
    segment = 8 if args.segment is None else args.segment
    if os.path.isdir(args.out):
        raise ValueError(f"--out {args.out}: is a directory; give a file name ending in .npz")
    if args.region:
        unique_keys("--region", [args.region])
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(out_dir):
        raise ValueError(f"--out {args.out}: directory {out_dir} does not exist")
    check_set(args.set)
    imaging, background, geometry_sets = imaging_from_args(args)
    g = Geometry().with_overrides(geometry_sets)
    from lvs.calibration.record import (  # import cost: see lvs.commands
        RecordSpec,
        RecordStopped,
        parse_region,
        progress_bar,
        record,
        start_pose,
    )
    from lvs.runtime.readout import READOUTS  # import cost: see lvs.commands

    region = parse_region(args.region) if args.region else parse_region("j1=20:60")
    lo, hi = np.array(g.joint_lower), np.array(g.joint_upper)
    if np.any(region[:, 0] < lo) or np.any(region[:, 1] > hi):
        raise ValueError(f"--region {args.region}: outside the joint limits "
                         f"{np.degrees(lo).round().tolist()}..{np.degrees(hi).round().tolist()} deg")
    spec = RecordSpec(geometry=g, motion=args.motion, samples=args.samples, region=region,
                      cameras=args.cameras, log_camera_angles=not args.no_camera_angles,
                      segment=segment, readout=READOUTS[args.render](args.supersample),
                      readout_given=args.readout_given,
                      seed=args.seed, camera=load_camera_file(args, g.resolution),
                      imaging=imaging, background=background)
    plant_spec, markers = plant_from_args(args)
    spec.markers = markers
    observer = None
    with owned_out("--out", args.out, directory=False):
        if args.bag:
            from lvs.model.camera import CameraParameters  # import cost: see lvs.commands
            from lvs.runtime.bag import BagObserver, BagWriter  # import cost: see lvs.commands

            camera = spec.camera or CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
            observer = BagObserver(BagWriter(args.bag, camera))
        joints, alpha = start_pose(spec)
        plant = plant_spec.build(g, joints=joints, camera_angles=alpha, target=None)
        try:
            n = record(spec, args.out, None if args.quiet else progress_bar("recording"), plant=plant,
                       observer=observer)
        except RecordStopped as stop:
            print(("" if args.quiet else "\n") + f"lvs record: stopped: {stop} in {args.out}"
                  + (f" and {args.bag}" if args.bag else ""))
            return 1
        finally:
            if plant is not None and hasattr(plant, "close"):
                plant.close()
    from lvs.runtime.log import load_log  # import cost: see lvs.commands

    tracked = int(load_log(args.out).hand_valid.sum())
    if tracked < 0.5 * n:  # a log mostly of nothing is no result: removed, not left to calibrate on
        for path in (args.out, args.bag):
            if path and os.path.exists(path):
                os.unlink(path)
        raise ValueError(f"--region {args.region or 'j1=20:60'}: the hand was tracked in only {tracked} "
                         f"of the {n} frames (nothing written); choose joints where the cameras see it")
    print(f"wrote {n} frames to {args.out}" + (f" and {args.bag}" if args.bag else "")
          + f", the hand tracked in {tracked}")
    return 0
