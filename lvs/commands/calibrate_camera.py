"""Camera intrinsics from images of a planar grid of dots, written to CAM.json.

Our dot search finds the grid in each image and orders its dots; OpenCV's calibrateCamera
fits px, py, u0, v0 (with --distortion also ViSP's radial kud and kdu; see
lvs.vision.intrinsics for the model mapping). CAM.json holds px, py, u0, v0, kud, kdu [px or
unitless], rms_px (the reprojection RMS over every dot), rms_per_image_px, images,
resolution [w, h], grid and spacing_mm; --camera CAM.json of lvs servo, record, calibrate and
track reads it.

example:
  lvs calibrate-camera circles-*.jpg --grid 6x6 --spacing-mm 34 --out cam.json
"""

from __future__ import annotations

import argparse
import json

HELP = "camera intrinsics (ViSP's px, py, u0, v0, kud, kdu) from images of a dot grid"


def _grid(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give COLSxROWS, e.g. 6x6") from None
    if cols < 2 or rows < 2:
        raise argparse.ArgumentTypeError(f"{text!r}: at least 2x2 dots")
    return cols, rows


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = 0.0
    if not x > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give a positive number of millimetres")
    return x


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("images", nargs="+", metavar="IMAGE", help="images of the whole grid, one pose each")
    p.add_argument("--grid", type=_grid, required=True, metavar="COLSxROWS", help="dots per row x rows")
    p.add_argument("--spacing-mm", type=_positive, required=True, metavar="S",
                   help="distance between neighbouring dots' centres [mm]")
    p.add_argument("--out", required=True, metavar="CAM.json", help="where to write the intrinsics")
    p.add_argument("--distortion", action="store_true", help="also fit ViSP's radial kud (and kdu)")
    p.add_argument("--json", action="store_true", help="print CAM.json's content")


def run(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from lvs.vision.intrinsics import calibrate_intrinsics  # import cost: see lvs.commands
    from lvs.vision.sequence import expand_inputs  # import cost: see lvs.commands

    cols, rows = args.grid
    cal = calibrate_intrinsics(expand_inputs(args.images), cols, rows, args.spacing_mm, args.distortion)
    cal.save(args.out)
    if args.json:
        print(json.dumps(asdict(cal)))
    else:
        print(f"lvs calibrate-camera: {len(cal.images)} images {cal.resolution[0]}x{cal.resolution[1]}, "
              f"reprojection RMS {cal.rms_px:.3f} px (worst image {max(cal.rms_per_image_px):.3f})")
        print(f"  px={cal.px:.2f} py={cal.py:.2f} u0={cal.u0:.2f} v0={cal.v0:.2f}"
              + (f" kud={cal.kud:.5f} kdu={cal.kdu:.5f}" if cal.distortion else ""))
        print(f"  wrote {args.out}")
    return 0
