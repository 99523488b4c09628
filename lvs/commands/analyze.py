"""Model-based analyses of the paper.

  geometry    Sec 2.4-2.5: least squares of j = R V + C (eq 5) over the fitting region
              (j0 = 0, 20 <= j1 <= 60 deg, 60 <= j2 <= 100 deg), the 10-degree grid that
              reproduces eq (6), the design study of Figs 7 and 8, and Sec 2.4's neck claim
              (zeta folded into theta: R and the vergence under neck turns). --map-out writes
              the model-based map of the (believed) geometry as MAP.json.

  attraction  Sec 4: dU/dt of eq (12) for planar L-VS (the model-based R of eq 6) on a
              joint grid around the target; the largest level set U < U0 (eq 13) on which
              dU/dt <= 0, strictly and within the movable area; the share of the fitting
              region inside; a simulated basin (kinematic closed loop); Figs 9 and 10.

Examples:
  lvs analyze geometry --json
  lvs analyze geometry --grid-deg 10 --set W_mm=-160 --out out/geometry
  lvs analyze geometry --set Lu_mm=325 --set Lf_mm=494 --map-out out/believed.json
  lvs analyze attraction --target-joints 0,40,80 --movable 'j2>=30' --out out/attraction
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from lvs.model.geometry import Geometry

HELP = "model-based analyses: geometry (eq 5-6, Figs 2-8), attraction (Sec 4, Figs 9-10)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("what", choices=sorted(ANALYSES), help="which analysis")
    p.add_argument("--grid-deg", type=float, default=0.5, metavar="STEP",
                   help="joint grid step of the fit, and of the attraction grid [deg] (default "
                   "0.5, dense)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a geometry parameter, e.g. W_mm=-160 (repeatable)")
    p.add_argument("--target-joints", default=None, metavar="J0,J1,J2",
                   help="attraction: target joints [deg], J0 = 0 (default 0,40,80, the centre "
                   "of the fitting region)")
    p.add_argument("--movable", default=None, metavar="CONSTRAINTS",
                   help="attraction: the movable area besides the joint limits, e.g. 'j2>=30' or "
                   "'j2>=30,j1<=120' (deg); '' for the joint limits alone (default j2>=30)")
    p.add_argument("--basin-deg", type=float, default=None, metavar="STEP",
                   help="attraction: start grid step of the simulated basin, one servo-loop "
                   "episode per start, run as one batch (default 5: 1,088 starts) [deg]")
    p.add_argument("--batch", choices=("on", "off"), default=None,
                   help="attraction: run the basins' starts as one batch of the servo loop (on, "
                   "default) or one by one (off: the same numbers, one loop per start)")
    p.add_argument("--neck-deg", default=None, metavar="Z1,Z2,...",
                   help="geometry: neck angles at which Sec 2.4's folding of zeta into theta is "
                   "measured [deg] (default -20,0,20)")
    p.add_argument("--map-out", metavar="MAP.json",
                   help="geometry: write the model-based map of this (believed) geometry, eq (5) "
                   "over the paper's region, in the MAP.json format that lvs servo --map reads")
    p.add_argument("--out", metavar="DIR", help="write plots (PNG and PDF) and result.json here")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def _geometry(args) -> dict:
    if not (np.isfinite(args.grid_deg) and 0.05 <= args.grid_deg <= 20):
        raise ValueError(f"--grid-deg {args.grid_deg}: use a step between 0.05 and 20 deg")
    try:
        zetas = [float(v) for v in args.neck_deg.split(",")]
    except ValueError:
        zetas = []
    if not zetas or not all(np.isfinite(zetas)) or max(abs(z) for z in zetas) > 60:
        raise ValueError(f"--neck-deg {args.neck_deg}: expected neck angles in degrees within "
                         "+-60, for example -20,0,20")
    if args.map_out:
        _check_out_file(args.map_out, "--map-out")
    g = Geometry().with_overrides(args.set)
    from lvs.calibration.design import geometry_study  # import cost: see lvs.commands
    from lvs.studies.neck import neck_study  # import cost: see lvs.commands

    study = geometry_study(g, step_deg=args.grid_deg)
    neck = neck_study(g, zetas, step_deg=max(args.grid_deg, 1.0))
    if args.out:
        study.plot(args.out)
        neck.plot(args.out)
    result = study.to_dict()
    result["neck"] = neck.to_dict()
    if args.map_out:
        from lvs.calibration.design import model_map
        model_map(g, step_deg=args.grid_deg).save(args.map_out)
    if not args.json:
        R, C = np.array(result["R"]), np.array(result["C"])
        p10 = result["paper_grid_10deg"]
        print(f"eq (5) over the fitting region, {args.grid_deg:g}-deg grid "
              f"({result['samples']} samples):")
        print(f"  R = {np.round(R, 3).tolist()}  C = {np.round(C, 3).tolist()}  "
              f"rms = {result['rms_deg']} deg (j1, j2)")
        print(f"  10-deg grid: R = {np.round(p10['R'], 2).tolist()}  C = {np.round(p10['C'], 2).tolist()}"
              f"   (paper eq 6: R = [[-12.1, -2.26], [22.9, 1.94]], C = [2.93, -1.98])")
        print(f"Fig 7: SSD minimum at W = {result['W_opt_mm']:.0f} mm (paper: -160)")
        print(f"Fig 8: at W = -160, SSD minimum over the (K, G) grid at {result['KG_opt_mm']} mm; "
              f"along K (G = 0) at {result['K_opt_at_G0_mm']:.0f}, along G (K = -200) at "
              f"{result['G_opt_at_K_minus200_mm']:.0f} (paper: near (-200, 0))")
        n = result["neck"]
        print("Sec 2.4, neck zeta folded into theta (R's change: each entry relative to its row's "
              "largest, against R at zeta = 0):")
        for row in n["per_angle"]:
            print(f"  zeta {row['zeta_deg']:+g} deg: R = {row['R']}, change up to "
                  f"{np.max(row['R_change_pct']):.1f} %; vergence change up to "
                  f"{row['gamma_change_max_deg']:.3f} deg ({row['gamma_change_max_pct']:.1f} %)")
        print(f"  one R fitted over all {len(n['per_angle'])} angles: change up to "
              f"{n['pooled_R_change_pct']:.1f} %, rms {n['pooled']['rms_deg']} deg (at zeta = 0: "
              f"{n['rms_zeta0_deg']} deg)")
        if args.map_out:
            print(f"wrote the model-based map of this geometry to {args.map_out}")
    return result


def _check_out_file(path: str, option: str) -> None:
    """An output file name whose directory exists and that is not a directory itself."""
    import os
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"{option} {path}: directory {folder} does not exist")
    if os.path.isdir(path):
        raise ValueError(f"{option} {path}: is a directory; give a file name such as MAP.json")


def _attraction(args) -> dict:
    from lvs.calibration.design import model_fit  # import cost: see lvs.commands
    from lvs.studies.stability import attraction_analysis, parse_movable  # import cost: see lvs.commands

    if not (np.isfinite(args.grid_deg) and 0.1 <= args.grid_deg <= 5):
        raise ValueError(f"--grid-deg {args.grid_deg}: use a step between 0.1 and 5 deg for "
                         "the attraction grid")
    try:
        target = np.radians([float(v) for v in args.target_joints.split(",")])
    except ValueError:
        target = np.array([])
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"--target-joints {args.target_joints}: expected J0,J1,J2 in degrees, "
                         "for example 0,40,80")
    if not (np.isfinite(args.basin_deg) and 1 <= args.basin_deg <= 45):
        raise ValueError(f"--basin-deg {args.basin_deg}: use a step between 1 and 45 deg")
    t0 = time.perf_counter()
    g = Geometry().with_overrides(args.set)
    fit = model_fit(g, args.grid_deg)
    a = attraction_analysis(g, fit.R, target, parse_movable(args.movable), step_deg=args.grid_deg,
                            basin_step_deg=args.basin_deg, batch=args.batch == "on")
    if args.out:
        a.plot(args.out)
    result = a.to_dict()
    result["wall_time_s"] = round(time.perf_counter() - t0, 3)
    if not args.json:
        print(f"planar L-VS around j = {result['target_joints_deg']} deg, R = {result['R']}")
        def why(key):
            lim = result["U0_limited_by"][key]
            return f"bounded by {lim['reason']} at (j1, j2) = {lim['j_deg']} deg" if lim else "unbounded"
        print(f"  strict:  U0 = {result['U0']:.4g} rad^2 ({why('strict')}), fitting region inside: "
              f"{100 * result['region_fraction']:.1f} %")
        print(f"  movable area ({', '.join(result['movable']) or 'joint limits'}): U0 = "
              f"{result['U0_movable']:.4g} rad^2 ({why('movable')}), fitting region inside: "
              f"{100 * result['region_fraction_movable']:.1f} %")
        print(f"  dU/dt <= 0 everywhere in the fitting region: {result['dUdt_nonpositive_in_region']}")
        print(f"  simulated basin: {100 * result['simulated_basin_fraction']:.1f} % of "
              f"{result['basin_starts']} starts converge "
              f"({100 * result['simulated_basin_fraction_in_region']:.1f} % of those in the region) "
              "in the servo loop with exact binocular coordinates")
        img = result["simulated_basin_image_loop"]
        print(f"  image-feature loop (gaze on): {100 * img['fraction']:.1f} % of {img['starts']} starts "
              f"converge ({100 * img['fraction_in_region']:.1f} % of those in the region)")
        print(f"  ({result['wall_time_s']:.1f} s)")
    return result


ANALYSES = {"geometry": _geometry, "attraction": _attraction}


#: The options only one analysis reads, and their defaults there.
ONLY = {"attraction": {"target_joints": "0,40,80", "movable": "j2>=30", "basin_deg": 5.0, "batch": "on"},
        "geometry": {"neck_deg": "-20,0,20", "map_out": None}}


def run(args) -> int:
    from lvs.options import check_set

    check_set(args.set)
    for what, defaults in ONLY.items():
        for key, default in defaults.items():
            given = getattr(args, key) is not None
            if given and what != args.what:
                raise ValueError(f"--{key.replace('_', '-')}: applies to lvs analyze {what} only; "
                                 "drop it")
            if not given:
                setattr(args, key, default)
    result = ANALYSES[args.what](args)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / "result.json.tmp"
        tmp.write_text(json.dumps(result, indent=2))
        tmp.replace(out / "result.json")
    if args.json:
        json.dump(result, sys.stdout)
        sys.stdout.write("\n")
    return 0
