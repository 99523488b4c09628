"""Image-in-the-loop servoing on the PyBullet hand-eye system.

Default: the paper's first situation (hand from (x, z) = (-300, 200) mm to (100, 300) mm),
L-VS with the model-based map of eq (6) in the arctangent form, gaze on, 320x240,
supersampled marker windows. Everything the law sees comes from the rendered images.

Examples:
  lvs servo
  lvs servo --scenario paper-2 --law cvs --miscalibrate baseline_pct=10 --out out/cvs
  lvs servo --scenario region --model-set focal_mm=4.2 --model-set principal_px=20,0
  lvs servo --start -250,0,350 --target 0,40,420 --camera-turn 5,1 --json
  lvs servo --faults occluder:start=1 --out out/occluded --video out/occluded/run.mp4
  lvs servo --scenario region --learn online --map out/start.json --out out/learned
  lvs servo --bag out/run.mcap
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys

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
from lvs.options import (
    SEED,
    check_camera_turn,
    check_set,
    number,
    owned_out,
    refuse_unused,
    unique_keys,
    whole,
)
from lvs.plant import DEFAULT_RENDERER
from lvs.servo.stop import TOL_PX
from lvs.servo.task import LAMBDA

HELP = "servo the arm to a target from stereo images (L-VS eq 7/8 or C-VS eq 14)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    s = p.add_argument_group("scenario (mm, deg, in Sigma_0: x lateral, y down, z forward)")
    s.add_argument("--scenario", choices=["paper-1", "paper-2", "region", "region-back"],
                   help="a named start/target pair (default paper-1)")
    s.add_argument("--start", metavar="X,Y,Z", help="hand start [mm]")
    s.add_argument("--target", metavar="X,Y,Z", help="target point [mm]")
    s.add_argument("--start-joints", metavar="J0,J1,J2", help="start joints [deg]")
    s.add_argument("--target-joints", metavar="J0,J1,J2", help="target = hand at these joints [deg]")
    c = p.add_argument_group("control")
    c.add_argument("--law", choices=["lvs", "cvs"], default="lvs",
                   help="lvs: eq (7)/(8) with a constant map; cvs: eq (14), calibrated (default lvs)")
    c.add_argument("--map", metavar="MAP.json", help="L-VS map from 'lvs calibrate' (default: model-based)")
    c.add_argument("--form", choices=["atan", "linear"], default="atan",
                   help="eq (4) with atan(x) (default) or the paper's linear x")
    c.add_argument("--gain", dest="lambda_", metavar="LAMBDA", type=number(1e-3, 100), default=LAMBDA,
                   help=f"the gain lambda [1/s], 0.001 to 100 (default {LAMBDA})")
    c.add_argument("--miscalibrate", action="append", default=[], metavar="KEY=VALUE",
                   help="what C-VS believes wrongly: camera_position_mm, baseline_pct, focal_pct, "
                        "camera_angle_deg, link_pct, camera_angles=frozen (repeatable)")
    c.add_argument("--learn", choices=["off", "online"], default="off",
                   help="online: L-VS learns R from the loop's increments while it servoes, "
                        "starting from --map (or the model map); --out DIR gets map.json")
    c.add_argument("--gaze", choices=["on", "off"], default="on",
                   help="cameras fixate the hand-target midpoint from the images (default on)")
    c.add_argument("--neck", choices=["on", "off"], default="off",
                   help="on: the neck turns slowly to bring the pans (limited to +-30 deg) back "
                        "to the middle, so hand and target stay in view beyond the pans' reach "
                        "(default off, as in the paper)")
    c.add_argument("--camera-turn", metavar="AMP_DEG,FREQ_HZ[,in-phase|opposite]",
                   help="sinusoidal pan disturbance no law is told about, e.g. 5,1")
    v = p.add_argument_group("cameras and loop")
    add_plant_options(v)
    v.add_argument("--resolution", metavar="WxH",
                   help="image size (default 320x240); the simulator's markers are tracked from "
                        "240x180 to 4096x4096 (smaller images lose the hand: docs/decisions.md)")
    add_camera_options(v)
    add_camera_file_option(v)
    v.add_argument("--noise-px", type=number(0, 50), default=0.0, metavar="S",
                   help="Gaussian noise on every feature [px], 0 to 50 (default 0)")
    v.add_argument("--latency-frames", type=whole(0, 30), default=0, metavar="N",
                   help="the law sees the features of N frames ago, 0 to 30 (default 0)")
    v.add_argument("--faults", action="append", default=[], metavar="SPEC",
                   help="inject a fault (repeatable): occlusion:marker=hand,start=2,frames=10 | "
                        "drop:start=2,frames=3 | outlier:start=1.5,px=30 | jerk:start=2,deg=5 | "
                        "occluder:start=3 | distractor:start=1 (docs/faults.md)")
    v.add_argument("--resume-on-reappear", action="store_true",
                   help="a marker lost and measured again resumes the run (default: stop at the loss)")
    v.add_argument("--tol-px", type=number(1e-4, 100), default=TOL_PX,
                   help="convergence: the image error settled below this over 2 s, widened by the "
                        "measured feature noise (lvs.servo.stop.SettledError), 0.0001 to 100 "
                        "(default %(default)s)")
    v.add_argument("--max-time", type=number(0.1, 3600), default=20.0, metavar="S",
                   help="timeout [s] of simulated time, 0.1 to 3600 (default 20)")
    v.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a geometry parameter of the true system, e.g. baseline_mm=65, "
                        f"or of the imaging model: {IMAGING_SET_HELP}")
    add_imaging_options(v)
    v.add_argument("--model-set", action="append", default=[], metavar="KEY=VALUE",
                   help="the model the controller is designed for, as edits of the true system "
                        "(both laws and the gaze; default calibrated): the --set keys, e.g. "
                        "focal_mm=4.2, and principal_px=DU,DV (repeatable)")
    v.add_argument("--renderer", choices=["compiled", "tiny", "egl"], default=DEFAULT_RENDERER,
                   help="compiled: windows by the numba rasteriser, full frames by TinyRenderer; "
                        "tiny: TinyRenderer for both; egl: PyBullet's EGL plugin "
                        f"(default {DEFAULT_RENDERER})")
    v.add_argument("--realtime", action="store_true",
                   help="run at wall-clock rate (30 Hz), as a real robot must; metrics.json "
                        "reports deadline_misses and worst_overrun_ms")
    v.add_argument("--seed", type=SEED, default=0,
                   help="seed of every random source, 0 to 2^32-1 (default 0)")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="write metrics.json, run.npz and plots here")
    o.add_argument("--json", action="store_true", help="print metrics.json on stdout, nothing else")
    o.add_argument("--video", metavar="OUT.mp4",
                   help="draw every period (both eyes, windows, marks, states, faults) into an MP4")
    o.add_argument("--frames", metavar="DIR", help="the same pictures as PNG files, one per period")
    o.add_argument("--bag", metavar="OUT.mcap",
                   help="write the run as a ROS 2 bag (MCAP): images, camera info, joint states, "
                        "features, commands, truth (topics: README; needs .[ros])")


def spec_from_args(args):
    """Parse and check every option into an EpisodeSpec before anything runs."""
    from lvs.calibration.maps import load_map  # import cost: see lvs.commands
    from lvs.runtime.faults import parse_faults  # import cost: see lvs.commands
    from lvs.servo.gaze import CameraTurn  # import cost: see lvs.commands
    from lvs.servo.laws import parse_miscalibration  # import cost: see lvs.commands
    from lvs.servo.loop import LoopConfig  # import cost: see lvs.commands
    from lvs.servo.scenarios import check_in_view, scenario_from_args  # import cost: see lvs.commands

    resolve_camera_options(args)
    if args.resolution:
        try:
            Geometry().with_overrides([f"resolution={args.resolution}"])
        except ValueError:
            raise ValueError(f"--resolution {args.resolution}: expected WxH, 16 to 4096 pixels a side, "
                             "for example 640x480") from None
    check_set(args.set)
    imaging, background, geometry_sets = imaging_from_args(args)
    overrides = geometry_sets + (
        [f"resolution={args.resolution}"] if args.resolution else [])
    refuse_unused("--miscalibrate", bool(args.miscalibrate), args.law == "cvs",
                  "only C-VS has a model to miscalibrate; use it with --law cvs")
    refuse_unused("--map", bool(args.map), args.law == "lvs", "C-VS (--law cvs) uses no map; drop "
                  "--map or use --law lvs")
    unique_keys("--faults", args.faults)
    keys = [m.split("=", 1)[0].strip() for m in args.miscalibrate]
    if len(set(keys)) != len(keys):
        twice = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"--miscalibrate {', '.join(twice)}: given twice; give each key once")
    check_camera_turn(args.camera_turn)
    g = Geometry().with_overrides(overrides)
    sc = scenario_from_args(g, args.scenario, args.start, args.target, args.start_joints,
                            args.target_joints)
    m = load_map(args.map) if args.map else None
    if m is not None and sc.planar is False and m.dims == "planar":
        raise ValueError(f"--map {args.map}: a planar map cannot servo a 3-D target; "
                         "record and calibrate with j0 in use")
    try:
        check_in_view(g, sc)
    except ValueError as exc:
        if not (args.resolution or args.set):
            raise
        raise ValueError(f"{exc} (with {' '.join(f'--set {o}' for o in args.set)}"
                         f"{' --resolution ' + args.resolution if args.resolution else ''})") from None
    faults = parse_faults(args.faults)
    for f in faults:
        if f.start_s >= args.max_time:
            raise ValueError(f"--faults {f.kind}: starts at {f.start_s:g} s, after the run ends "
                             f"(--max-time {args.max_time:g}); start it earlier or run longer")
    plant, markers = plant_from_args(args)
    if args.neck == "on" and (args.gaze == "off" or args.law != "lvs"):
        raise ValueError("--neck on turns the neck with the gaze for L-VS: use it with --gaze on "
                         "and --law lvs (C-VS's model has no neck)")
    learner = None
    if args.learn == "online":
        if args.law != "lvs":
            raise ValueError("--learn online learns L-VS's R: use it with --law lvs")
        from lvs.calibration.design import model_map
        from lvs.calibration.online import OnlineForwardMap
        m = m or model_map(g, form=args.form, dims="planar" if sc.planar else "3d")
        learner = OnlineForwardMap(m.R, m.region, m.dims)
    from lvs.servo.episode import EpisodeSpec, parse_model  # import cost: see lvs.commands

    model, model_camera = parse_model(g, args.model_set)
    return EpisodeSpec(
        geometry=g, model=model, model_camera=model_camera, scenario=sc, law=args.law, form=args.form, map=m,
        miscalibration=parse_miscalibration(args.miscalibrate), gaze=args.gaze == "on",
        neck=args.neck == "on",
        camera_turn=CameraTurn.parse(args.camera_turn) if args.camera_turn else None,
        render=args.render, supersample=args.supersample, readout_given=args.readout_given,
        lambda_=args.lambda_, renderer=args.renderer,
        faults=faults, realtime=args.realtime, learner=learner,
        camera=load_camera_file(args, g.resolution), markers=markers, plant=plant,
        imaging=imaging, background=background,
        loop=LoopConfig(max_time_s=args.max_time, tol_px=args.tol_px, latency_frames=args.latency_frames,
                        noise_px=args.noise_px, seed=args.seed,
                        resume_on_reappear=args.resume_on_reappear))


def _check_outputs(video: str | None, frames: str | None) -> None:
    """--video must name an .mp4 file in a writable place, --frames a folder."""
    if video is not None:
        if not video.lower().endswith(".mp4"):
            raise ValueError(f"--video {video}: give a file name ending in .mp4")
        if os.path.isdir(video):
            raise ValueError(f"--video {video}: is a directory; give a file name ending in .mp4")
    if frames is not None and os.path.exists(frames) and not os.path.isdir(frames):
        raise ValueError(f"--frames {frames}: is a file; give a directory for the PNG files")


def run(args) -> int:
    spec = spec_from_args(args)
    if args.out and os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out {args.out}: is a file; give a directory for metrics.json, "
                         "run.npz and the plots")
    if args.video or args.frames:
        _check_outputs(args.video, args.frames)
    with owned_out("--out", args.out) if args.out else contextlib.nullcontext():
        observer = None
        if args.video or args.frames:
            from lvs.studies.video import VideoObserver  # import cost: see lvs.commands
            observer = VideoObserver(args.video, args.frames, planar=spec.scenario.planar)
        if args.bag:
            from lvs.model.camera import CameraParameters  # import cost: see lvs.commands
            from lvs.runtime.bag import BagObserver, BagWriter  # import cost: see lvs.commands

            g = spec.geometry
            camera = spec.camera or CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
            observer = BagObserver(BagWriter(args.bag, camera), then=observer)
        return _run(args, spec, observer)


def _run(args, spec, observer) -> int:
    from lvs.servo.episode import run_episode  # import cost: see lvs.commands

    ep = run_episode(spec, args.out, observer=observer)
    ep.metrics["complete"] = True  # metrics.json is written once the run has ended
    if args.out:
        ep.save(args.out)
        ep.plot(args.out)
    learned = None
    if spec.learner is not None:
        from lvs.calibration.design import model_map
        from lvs.calibration.online import learned_map
        start = spec.map or model_map(spec.geometry, form=spec.form,
                                      dims="planar" if spec.scenario.planar else "3d")
        learned = learned_map(spec.learner, start, episodes=1, scenario=spec.scenario.name)
        if args.out:
            learned.save(os.path.join(args.out, "map.json"))
    m = ep.metrics
    if args.json:
        json.dump(m, sys.stdout)
        sys.stdout.write("\n")
    else:
        def num(x, fmt):
            return "n/a" if x is None else format(x, fmt)
        print(f"{m['law']} {m['scenario']}: {m['stop_reason']} after {m['sim_time_s']:.2f} s "
              f"({m['steps']} frames, {num(m['realtime_factor'], '.1f')}x real time)")
        print(f"  final error {num(m['final_error_mm'], '.3f')} mm in 3-D; image error "
              f"{num(m['final_image_error_px'], '.4f')} px measured, "
              f"{num(m['final_image_error_true_px'], '.4f')} px true")
        print(f"  joint path deviation {num(m['joint_path_deviation_deg'], '.2f')} deg, hand path "
              f"{num(m['hand_path_length_mm'], '.1f')} mm")
        ran = m.get("spec", {})
        if (ran.get("render"), ran.get("supersample")) not in ((args.render, args.supersample), (None, None)):
            k = f" at k = {ran['supersample']}" if ran["render"] == "windows" else ""
            print(f"  read {'full frames' if ran['render'] == 'full' else 'windows'}{k}: the plant's "
                  f"cameras cannot read the default windows at k = {args.supersample}")
        if m["deadline_misses"] is not None:
            print(f"  real time (30 Hz): {m['deadline_misses']} deadline misses, worst "
                  f"overrun {m['worst_overrun_ms']:.1f} ms")
        if m["stop_reason"] != "converged":
            print(f"  stopped at frame {m['steps'] - 1}, t = {m['sim_time_s']:.3f} s"
                  + (f": {m['stop_detail']}" if m.get("stop_detail") else ""))
            for where in (args.video, args.frames and f"{args.frames}/frame_{m['steps'] - 1:06d}.png"):
                if where:
                    print(f"  look at {where}")
        if learned is not None:
            state = "determined" if spec.learner.determined else "not yet determined (R: the start map's)"
            with np.printoptions(precision=3, suppress=True):
                print(f"  learned online: {spec.learner.updates} updates, {spec.learner.refused} "
                      f"refused, model {state}; R (rad/rad) = {np.array2string(learned.R, separator=', ')}"
                      .replace("\n", ""))
        if args.out:
            print(f"  wrote {args.out}/metrics.json, run.npz and fig12-15 plots (PNG and PDF)"
                  + (", map.json" if learned is not None else ""))
        for what, where in (("video", args.video), ("frames", args.frames), ("bag", args.bag)):
            if where:
                print(f"  wrote the {what} {where}")
    return 0 if m["stop_reason"] in ("converged",) else 1
