"""Find coloured markers in image files, or track grey-level (or coloured) dots through image
sequences and videos.

Without --init or --search: one coloured blob per image file, one line per image:
``IMAGE u=U v=V area=A flags=F`` (pixels, pixel centres at integers, u right, v down; F is
``-``, or ``partial`` when part of the marker is hidden or cut off, so that its centre is that
of what is seen, and ``border`` when it touches the image edge), or with --json one JSON
object per line: ``{"image", "u", "v", "area", "bbox", "flags", "method"}`` or ``{"image",
"error"}``. The exit status is 2 if any file was no readable image (named on standard error
after ``error:``), else 1 if a blob was not found.

A one-channel (grey) image without --init or --search is searched for grey-level dots
instead (one line per dot), and the tool says so on standard error.

With --init U,V (repeatable; dots numbered from 0 in that order) or --search [--area X,Y,W,H]
[--expect N] (every dot of the first frame that passes the same acceptance test as an init,
in raster order of each dot's top-left pixel; --verbose lists the dropped candidates and why),
the inputs are one sequence: image files, a glob ('img/*.png'), a ViSP-style pattern
(image.%04d.png) or a video. --gray tracks grey-level dots (vpDot2-like, bounds learned at
init; the default), --color coloured markers. Per frame one line ``IMAGE DOT:U,V,AREA[,FLAG;FLAG]
...``, or with --json one object ``{"frame", "image", "dots": [{"dot", "u", "v", "area",
"flags"}]}`` (flags a list); --csv OUT.csv has one row per frame and dot
(``frame,dot,u,v,area,flags``, flags ``;``-joined, empty u, v for a lost dot; with --camera also
x, y); --overlay OUT.mp4 (or a folder) draws each dot's centre, window and number. Flags:
``border`` (touches the image edge: its centre is biased; --refuse-border refuses it),
``jump`` (the nearest dot lies outside the motion gate: not taken, the centre is the
prediction), ``coasted`` (no dot: the prediction), ``reacquired``, ``pattern`` (off the rigid
pattern, --pattern rigid), ``lost``. A lost dot is named on standard error with its frame, the
others go on, and the exit status is 1.

A ROS 2 bag (.mcap, .db3 or a rosbag2 directory; needs the extra .[ros]) is read as a sequence
with --topic TOPIC, an Image (rgb8, bgr8, rgba8, bgra8, mono8) or CompressedImage (JPEG, PNG)
topic; its frames are named TOPIC@SEC.NANOSEC by their header stamps. The options are those
of a video.

Examples:
  lvs track run.mcap --topic /lvs/left/image/compressed --color hand
  lvs track run.mcap --topic /lvs/left/image/compressed --init 244,123 --color hand --csv left.csv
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


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give a positive whole number")
    return n


def _fraction(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = -1.0
    if not 0.0 < x <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}: give a share of the image in ]0, 1], e.g. 0.6")
    return x


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("images", nargs="+", metavar="IMAGE",
                   help="image files (PNG, JPEG, PGM), a glob, a pattern such as image.%%04d.png, or a video")
    p.add_argument("--topic", metavar="TOPIC", default=None,
                   help="with a ROS 2 bag as input: its Image or CompressedImage topic to read")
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
    p.add_argument("--expect", type=_positive_int, metavar="N",
                   help="with --search: keep the N best dots (fewest shape-test misses, then contrast)")
    p.add_argument("--verbose", action="store_true",
                   help="with --search: list the dropped candidates and why on standard error")
    p.add_argument("--max-area-fraction", type=_fraction, default=0.25, metavar="F",
                   help="largest dot, as a share of the image (default 0.25)")
    p.add_argument("--refuse-border", action="store_true",
                   help="refuse a dot that touches the image border (default: track it, flagged border)")
    p.add_argument("--pattern", choices=("rigid",), default=None,
                   help="rigid: the dots move as one plane; flag a dot that leaves it (4 or more dots)")
    p.add_argument("--pattern-tol", type=float, default=1.0, metavar="PX",
                   help="with --pattern rigid: largest distance from the pattern's map [px] (default 1)")
    p.add_argument("--csv", metavar="OUT.csv", help="one row per frame and dot: frame,dot,u,v,area,flags")
    p.add_argument("--overlay", metavar="OUT.mp4|DIR",
                   help="write every frame with each dot's centre, window and number drawn")
    p.add_argument("--json", action="store_true", help="one JSON object per image and line")
    add_camera_file_option(p, default="none: pixels only")


def _bag_input(args: argparse.Namespace) -> str | None:
    """The bag of the inputs, or None; a bag is the only input and needs --topic."""
    from lvs.runtime.bag import is_bag  # import cost: see lvs.commands

    bags = [p for p in args.images if is_bag(p)]
    if not bags:
        if args.topic is not None:
            raise ValueError("--topic reads a ROS 2 bag (.mcap, .db3 or a bag directory); none is given")
        return None
    if len(args.images) > 1:
        raise ValueError(f"{bags[0]}: a bag is read alone; give it as the only input")
    if args.topic is None:
        from lvs.runtime.bag import IMAGE_TYPES, Bag  # import cost: see lvs.commands

        with Bag(bags[0]) as bag:
            have = ", ".join(t for t, m in sorted(bag.topics.items()) if m in IMAGE_TYPES)
        raise ValueError(f"{bags[0]}: a bag needs --topic TOPIC; its image topics: {have or 'none'}")
    return bags[0]


def _frames(args: argparse.Namespace, bag: str | None, grey: bool):
    """(name, image) of the inputs: the bag's topic, or the files."""
    if bag is not None:
        from lvs.runtime.bag import image_frames  # import cost: see lvs.commands

        return image_frames(bag, args.topic, grey)
    from lvs.vision.sequence import expand_inputs, read_frames  # import cost: see lvs.commands

    return read_frames(expand_inputs(args.images), grey=grey)


def run(args: argparse.Namespace) -> int:
    for opt in ("area", "expect", "verbose"):
        if getattr(args, opt) not in (None, False) and not args.search:
            raise ValueError(f"--{opt} goes with --search")
    args.bag = _bag_input(args)
    if not args.init and not args.search:
        for opt in ("gray", "csv", "overlay", "pattern"):
            if getattr(args, opt):
                raise ValueError(f"--{opt} needs --init U,V or --search")
        return _run_images(args) if args.bag is None else _run_bag_images(args)
    if args.init and args.search:
        raise ValueError("give --init U,V or --search, not both")
    if args.gray and args.color is not None:
        raise ValueError("give --gray or --color, not both")
    if args.pattern and args.init and len(args.init) < 4:
        raise ValueError(f"--pattern rigid needs four or more dots, got {len(args.init)} --init")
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
        grey = _grey_image(path, args.json) if args.color is None else None
        if grey is not None:
            failed += grey
            continue
        try:
            blob = track_image(path, color)
        except (FeatureLostError, ImageReadError) as exc:
            failed += 1
            unreadable += isinstance(exc, ImageReadError)
            _one_blob(path, None, exc, args.json, isinstance(exc, ImageReadError))
            continue
        _one_blob(path, blob, None, args.json)
    return 2 if unreadable else 1 if failed else 0


def _one_blob(name: str, blob, exc, as_json: bool, bad_input: bool = False) -> None:
    """One image's line: ``NAME u=U v=V area=A flags=F`` on stdout, or its failure on stderr
    (after ``error:`` when the file was bad input); with ``as_json`` one JSON object either way."""
    if exc is not None:
        text = str(exc) if name in str(exc) else f"{name}: {exc}"
        if as_json:
            print(json.dumps({"image": name, "error": text}))
        else:
            print(f"lvs track: {'error: ' if bad_input else ''}{text}", file=sys.stderr)
    elif as_json:
        print(json.dumps({"image": name, **blob.to_dict()}))
    else:
        print(f"{name} u={blob.u:.4f} v={blob.v:.4f} area={blob.area:.2f} "
              f"flags={','.join(blob.flags) or '-'}")


def _grey_image(path: str, as_json: bool) -> int | None:
    """A one-channel image: its grey-level dots, one line each; 1 if none, None if the file
    is no one-channel image."""
    from lvs.vision.dot import find_dots  # import cost: see lvs.commands
    from lvs.vision.sequence import read_one_channel  # import cost: see lvs.commands

    img = read_one_channel(path)
    if img is None:
        return None
    print(f"lvs track: {path}: one channel, treated as grey: searching grey-level dots "
          "(give --color to look for a coloured marker)", file=sys.stderr)
    dots = find_dots(img)
    if not dots:
        print(f"lvs track: {path}: no grey-level dot found", file=sys.stderr)
    for d in dots:
        if as_json:
            print(json.dumps({"image": path, **d.to_dict(), "method": "grey-dot"}))
        else:
            print(f"{path} u={d.u:.4f} v={d.v:.4f} area={d.area:.2f} flags={';'.join(d.flags) or '-'}")
    return int(not dots)


def _cell(r) -> str:
    if r.u is None:
        return f"{r.dot}:lost"
    flags = ",".join([";".join(r.flags)] if r.flags else [])
    return f"{r.dot}:{r.u:.3f},{r.v:.3f},{r.area:.1f}" + (f",{flags}" if flags else "")


def _run_bag_images(args: argparse.Namespace) -> int:
    """One blob per image of the bag's topic, as for image files."""
    from lvs.vision.blob import BlobTracker, FeatureLostError, parse_color  # import cost: see lvs.commands

    color = parse_color(args.color or "hand")
    failed = 0
    for name, img in _frames(args, args.bag, grey=False):
        try:
            blob = BlobTracker(color).track(img)
        except FeatureLostError as exc:
            failed += 1
            _one_blob(name, None, exc, args.json)
            continue
        _one_blob(name, blob, None, args.json)
    return 1 if failed else 0


def _run_sequence(args: argparse.Namespace) -> int:
    from lvs.vision.blob import parse_color  # import cost: see lvs.commands
    from lvs.vision.dot import DotParameters  # import cost: see lvs.commands
    from lvs.vision.sequence import (  # import cost: see lvs.commands
        CsvLog,
        Overlay,
        SequenceTracker,
    )

    color = None if args.color is None else parse_color(args.color)
    camera = load_camera_file(args)
    frames = _frames(args, args.bag, grey=color is None)
    params = DotParameters(max_area_fraction=args.max_area_fraction, refuse_border=args.refuse_border)
    tracker = SequenceTracker(init=args.init, search=args.search, area=args.area, color=color,
                              camera=camera, params=params, expect=args.expect, pattern=args.pattern,
                              pattern_tol_px=args.pattern_tol)
    csv_log = CsvLog(args.csv, camera is not None) if args.csv else None
    overlay = Overlay(args.overlay) if args.overlay else None
    lost = 0
    try:
        for k, (name, img) in enumerate(frames):
            if k == 0:
                if camera is not None and (camera.width, camera.height) != (img.shape[1], img.shape[0]):
                    raise ValueError(f"--camera {args.camera}: calibrated at {camera.width}x{camera.height}, "
                                     f"the images are {img.shape[1]}x{img.shape[0]}; calibrate at that size")
                try:
                    recs = tracker.start(img, name)
                finally:
                    if args.verbose:
                        for (u, v), why in tracker.dropped:
                            print(f"lvs track: dropped the candidate at ({u}, {v}): {why}", file=sys.stderr)
                        if args.search:
                            print(f"lvs track: {len(tracker.trackers)} dots kept, {len(tracker.dropped)} "
                                  "candidates dropped", file=sys.stderr)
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
                print(f"{name} {' '.join(_cell(r) for r in recs)}")
    finally:
        if csv_log:
            csv_log.close()
        if overlay:
            overlay.close()
    return 1 if lost else 0
