"""Re-render a logged servo run from its logged state and draw what the cameras saw.

Every period of RUN.npz (``lvs servo --out DIR`` writes DIR/run.npz) is put back into the
simulator -- arm joints, camera angles, target, the faults' occluder and distractor spheres --
and the windows each tracker read are rendered again at their logged rectangles and
supersampling: pixel for pixel what the loop saw (the renders are bit-identical). The
pictures are those of ``lvs servo --video``: both eyes side by side, the windows, the
measurement, the smoother's output and prediction, the ground truth, each marker's state,
the fault events, and the windows magnified.

Examples:
  lvs replay out/servo/run.npz --video out/servo/replay.mp4
  lvs replay out/faulted/run.npz --video out/faulted/loss.mp4 --periods 30:45
  lvs replay out/servo/run.npz --frames out/servo/pictures      # one PNG per period
"""

from __future__ import annotations

import argparse
import os
import re

HELP = "re-render a logged servo run into a video of what the cameras saw"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="RUN.npz", help="run log written by lvs servo --out DIR")
    p.add_argument("--video", metavar="OUT.mp4", help="the pictures as an MP4 (mp4v, 30 fps)")
    p.add_argument("--periods", metavar="A:B", help="only periods A..B-1 (Python slice; default all)")
    p.add_argument("--frames", metavar="DIR", help="the pictures as PNG files, one per period (as "
                   "lvs servo --frames)")


def _periods(text: str | None, n: int) -> range:
    """``A:B`` (either side may be empty, negatives count from the end) -> range of periods."""
    if text is None:
        return range(n)
    a, sep, b = text.partition(":")
    try:
        if not sep:
            raise ValueError
        rng = range(n)[slice(int(a) if a.strip() else None, int(b) if b.strip() else None)]
    except ValueError:
        raise ValueError(f"--periods {text}: expected A:B, e.g. 30:45 (periods 30 to 44)") from None
    if len(rng) == 0:
        raise ValueError(f"--periods {text}: no period of the {n} in the log; choose A < B <= {n}")
    return rng


def run(args: argparse.Namespace) -> int:
    from lvs.runtime.log import load_log  # import cost: see lvs.commands

    if not args.video and not args.frames:
        raise ValueError("nothing to write: give --video OUT.mp4 and/or --frames DIR")
    if args.video and not args.video.lower().endswith(".mp4"):
        raise ValueError(f"--video {args.video}: give a file name ending in .mp4")
    if args.frames and re.fullmatch(r"-?\d*:-?\d*", args.frames):
        raise ValueError(f"--frames {args.frames}: --frames names the folder for the PNG files; "
                         f"choose periods with --periods {args.frames}")
    if args.frames and os.path.exists(args.frames) and not os.path.isdir(args.frames):
        raise ValueError(f"--frames {args.frames}: is a file; give a directory for the PNG files")
    log = load_log(args.log)
    if log.meta["kind"] != "servo":
        raise ValueError(f"{args.log}: a {log.meta['kind']} log; lvs replay replays lvs servo runs")
    if len(log) == 0:
        raise ValueError(f"{args.log}: holds no frames (the run was cut before its first period); "
                         "nothing to replay")
    frames = _periods(args.periods, len(log))
    from lvs.model.geometry import Geometry  # import cost: see lvs.commands
    from lvs.plant.sim import HandEyeSim  # import cost: see lvs.commands
    from lvs.studies.video import replay  # import cost: see lvs.commands

    g = Geometry.from_cli_dict(log.meta["geometry"])
    with HandEyeSim(g, renderer=log.meta["extra"].get("renderer", "tiny")) as sim:
        n = replay(log, sim, frames, video=args.video, frames_dir=args.frames)
    for what, where in (("video", args.video), ("PNG files in", args.frames)):
        if where:
            print(f"lvs replay: {n} periods ({frames.start}..{frames.stop - 1}) of {args.log}; "
                  f"wrote the {what} {where}")
    return 0
