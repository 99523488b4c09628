"""Run the blob tracker on image files (PNG/JPEG) and print each blob's centre.

One line per image: ``IMAGE u v area flags`` (pixels, pixel centres at integers, u right, v
down), or with --json one JSON object per line: ``{"image", "u", "v", "area", "bbox",
"flags", "method"}`` or ``{"image", "error"}``. The exit status is 1 if any image failed.
"""

from __future__ import annotations

import argparse
import json
import sys

HELP = "find a coloured blob's sub-pixel centre in image files"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("images", nargs="+", metavar="IMAGE", help="PNG or JPEG files")
    p.add_argument("--color", default="hand", metavar="R,G,B|hand|target",
                   help="marker colour: R,G,B in 0..255, or 'hand' (255,0,0) / 'target' (0,255,0)"
                        " (default: hand)")
    p.add_argument("--json", action="store_true", help="one JSON object per image and line")


def run(args: argparse.Namespace) -> int:
    from vision.blob import (  # import cost: see servo.commands
        FeatureLostError,
        ImageReadError,
        parse_color,
        track_image,
    )

    color = parse_color(args.color)
    failed = 0
    for path in args.images:
        try:
            blob = track_image(path, color)
        except (FeatureLostError, ImageReadError) as exc:
            failed += 1
            if path not in str(exc):
                exc = f"{path}: {exc}"
            if args.json:
                print(json.dumps({"image": path, "error": str(exc)}))
            else:
                print(f"lvs track: {exc}", file=sys.stderr)
            continue
        if args.json:
            print(json.dumps({"image": path, **blob.to_dict()}))
        else:
            print(f"{path} u={blob.u:.4f} v={blob.v:.4f} area={blob.area:.2f} "
                  f"flags={','.join(blob.flags) or '-'}")
    return 1 if failed else 0
