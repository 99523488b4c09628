"""The ``lvs`` subcommands, one module each (``add_arguments(p)`` and ``run(args)``)."""

from __future__ import annotations

import argparse


def add_camera_options(p) -> None:
    """``--render`` and ``--supersample``: how the cameras are read, alike for every command
    that renders (servo, record, sweep)."""
    from calibration.perception import SUPERSAMPLE

    p.add_argument("--render", choices=["windows", "full"], default="windows",
                   help="windows around the markers (default) or full frames")
    p.add_argument("--supersample", type=_supersample, default=SUPERSAMPLE, metavar="K",
                   help=f"k x k supersampling of the windows (default {SUPERSAMPLE}; 1 = plain pixels)")


def _supersample(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        k = 0
    if not 1 <= k <= 16:
        raise argparse.ArgumentTypeError(f"{text}: use 1 to 16")
    return k
