"""Find coloured markers in image files, or track grey-level (or coloured) dots through image
sequences and videos.

Without --init or --search: one coloured blob per image file, one line per image:
``IMAGE u v area flags`` (pixels, pixel centres at integers, u right, v down), or with --json
one JSON object per line: ``{"image", "u", "v", "area", "bbox", "flags", "method"}`` or
``{"image", "error"}``. The exit status is 2 if any file was no readable image, else 1 if a
blob was not found.

With --init U,V (repeatable; dots numbered from 0 in that order) or --search [--area X,Y,W,H]
(every dot of the first frame, in raster order of each dot's top-left pixel), the inputs
are one sequence: image files, a glob ('img/*.png'), a ViSP-style pattern (image.%04d.png)
or a video. --gray tracks
grey-level dots (vpDot2-like, bounds learned at init; the default), --color coloured markers.
Per frame one line, or with --json one object ``{"frame", "image", "dots": [{"dot", "u",
"v", "area", "flags"}]}``; --csv OUT.csv has one row per frame and dot
(``frame,dot,u,v,area,flags``, empty u, v for a lost dot; with --camera also x, y);
--overlay OUT.mp4 (or a folder) draws each dot's centre, window and number. A lost dot is
named on standard error with its frame, the others go on, and the exit status is 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from lvs.commands import add_camera_file_option, load_camera_file

HELP = "find coloured blobs in images, or track dots through sequences and videos"


def _point(text: str) -> tuple[float, float]:
    try:
        u, v = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give U,V in pixels, e.g. 160,213") from None
    if not (math.isfinite(u) and math.isfinite(v) and 0 <= u <= 1e5 and 0 <= v <= 1e5):
        raise argparse.ArgumentTypeError(f"{text!r}: U,V must be finite pixels in the image, "
                                         "e.g. 160,213")
    return u, v


def _area(text: str) -> tuple[int, int, int, int]:
    try:
        x, y, w, h = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give X,Y,W,H in pixels, e.g. 0,0,320,240") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: width and height must be positive")
    return x, y, w, h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("images", nargs="+", metavar="IMAGE",
                   help="image files (PNG, JPEG, PGM), a glob, a pattern such as image.%%04d.png, or a video")
    p.add_argument("--color", default=None, metavar="R,G,B|hand|target",
                   help="coloured markers: R,G,B in 0..255, or 'hand' (255,0,0) / 'target' (0,255,0)"
                        " (default without --init/--search: hand)")
    p.add_argument("--gray", action="store_true",
                   help="grey-level dots, bounds learned from each dot at init "
                        "(default with --init/--search)")
    p.add_argument("--init", action="append", type=_point, default=[], metavar="U,V",
                   help="start a dot at this pixel of the first frame (repeatable; dots numbered from 0)")
    p.add_argument("--search", action="store_true", help="track every dot of the first frame")
    p.add_argument("--area", type=_area, metavar="X,Y,W,H", help="with --search: only in this rectangle")
    p.add_argument("--csv", metavar="OUT.csv", help="one row per frame and dot: frame,dot,u,v,area,flags")
    p.add_argument("--overlay", metavar="OUT.mp4|DIR",
                   help="write every frame with each dot's centre, window and number drawn")
    p.add_argument("--json", action="store_true", help="one JSON object per image and line")
    add_camera_file_option(p)


def run(args: argparse.Namespace) -> int:
    if not args.init and not args.search:
        for opt in ("gray", "area", "csv", "overlay"):
            if getattr(args, opt):
                raise ValueError(f"--{opt} needs --init U,V or --search")
        return _run_images(args)
    if args.init and args.search:
        raise ValueError("give --init U,V or --search, not both")
    if args.gray and args.color is not None:
        raise ValueError("give --gray or --color, not both")
    if args.area is not None and not args.search:
        raise ValueError("--area goes with --search")
    return _run_sequence(args)


def _run_images(args: argparse.Namespace) -> int:
    from lvs.vision.blob import (  # import cost: see lvs.commands
        FeatureLostError,
        ImageReadError,
        parse_color,
        track_image,
    )

    color = parse_color(args.color or "hand")
    failed = unreadable = 0  # exit 2 if any file was no image (bad input), else 1 if a blob was missed
    for path in args.images:
        try:
            blob = track_image(path, color)
        except (FeatureLostError, ImageReadError) as exc:
            failed += 1
            unreadable += isinstance(exc, ImageReadError)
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
    return 2 if unreadable else 1 if failed else 0


def _run_sequence(args: argparse.Namespace) -> int:
    from lvs.vision.blob import parse_color  # import cost: see lvs.commands
    from lvs.vision.sequence import (  # import cost: see lvs.commands
        CsvLog,
        Overlay,
        SequenceTracker,
        expand_inputs,
        read_frames,
    )

    color = None if args.color is None else parse_color(args.color)
    camera = load_camera_file(args)
    files = expand_inputs(args.images)
    tracker = SequenceTracker(init=args.init, search=args.search, area=args.area, color=color,
                              camera=camera)
    csv_log = CsvLog(args.csv, camera is not None) if args.csv else None
    overlay = Overlay(args.overlay) if args.overlay else None
    lost = 0
    try:
        for k, (name, img) in enumerate(read_frames(files, grey=color is None)):
            if k == 0:
                recs = tracker.start(img, name)
            else:
                recs, newly = tracker.step(img, name)
                for err in newly:
                    lost += 1
                    print(f"lvs track: {err}", file=sys.stderr)
            if csv_log:
                csv_log.write(k, recs)
            if overlay:
                overlay.write(img, recs)
            if args.json:
                print(json.dumps({"frame": k, "image": name, "dots": [r.to_dict() for r in recs]}))
            else:
                cells = " ".join(f"{r.dot}:lost" if r.u is None else f"{r.dot}:{r.u:.3f},{r.v:.3f}"
                                 for r in recs)
                print(f"{name} {cells}")
    finally:
        if csv_log:
            csv_log.close()
        if overlay:
            overlay.close()
    return 1 if lost else 0
