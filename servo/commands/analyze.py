"""Model-based analyses of the paper.

  geometry    Sec 2.4-2.5: least squares of j = R V + C (eq 5) over the fitting region
              (j0 = 0, 20 <= j1 <= 60 deg, 60 <= j2 <= 100 deg), the 10-degree grid that
              reproduces eq (6), and the design study of Figs 7 and 8.

Examples:
  lvs analyze geometry --json
  lvs analyze geometry --grid-deg 10 --set W_mm=-160 --out out/geometry
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from calibration.design import geometry_study
from plant.geometry import Geometry

HELP = "model-based analyses: geometry (eq 5-6, Figs 2-8)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("what", choices=sorted(ANALYSES), help="which analysis")
    p.add_argument("--grid-deg", type=float, default=0.5, metavar="STEP",
                   help="joint grid step of the fit [deg] (default 0.5, dense)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a geometry parameter, e.g. W_mm=-160 (repeatable)")
    p.add_argument("--out", metavar="DIR", help="write plots (PNG) and result.json here")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def _geometry(args) -> dict:
    if not (np.isfinite(args.grid_deg) and 0.05 <= args.grid_deg <= 20):
        raise ValueError(f"--grid-deg {args.grid_deg}: use a step between 0.05 and 20 deg")
    g = Geometry().with_overrides(args.set)
    study = geometry_study(g, step_deg=args.grid_deg)
    if args.out:
        study.plot(args.out)
    result = study.to_dict()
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
    return result


ANALYSES = {"geometry": _geometry}


def run(args) -> int:
    result = ANALYSES[args.what](args)
    if args.out:
        from pathlib import Path
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / "result.json.tmp"
        tmp.write_text(json.dumps(result, indent=2))
        tmp.replace(out / "result.json")
    if args.json:
        json.dump(result, sys.stdout)
        sys.stdout.write("\n")
    return 0
