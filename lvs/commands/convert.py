"""Write a run log as a ROS 2 bag (MCAP), for Foxglove, ros2 bag and the other robotics tools.

Every topic of ``lvs servo --bag`` but the images and their camera info (a run log holds no
image): joint states, the commands, the measured and smoothed features, the truth of a
simulated run, and the run log's metadata on ``/lvs/meta``. Logs of every schema version lvs
reads convert (version 1 included). The topic list is in the README. Needs the extra ``.[ros]``.

Examples:
  lvs convert out/run/run.npz out/run.mcap
"""

from __future__ import annotations

import argparse

HELP = "write a run log (.npz) as a ROS 2 bag (.mcap)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="RUN.npz", help="run log written by lvs record or lvs servo")
    p.add_argument("out", metavar="OUT.mcap", help="the bag to write (must not exist)")


def run(args: argparse.Namespace) -> int:
    from lvs.runtime.bag import BagWriter, convert_log  # import cost: see lvs.commands
    from lvs.runtime.log import load_log  # import cost: see lvs.commands

    BagWriter.check_path(args.out)
    log = load_log(args.log)
    n = convert_log(log, args.out)
    print(f"wrote {n} messages ({len(log)} periods, schema version {log.meta['schema_version']}) "
          f"to {args.out}")
    return 0
