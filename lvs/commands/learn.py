"""Learn R online over successive L-VS episodes between random pairs of the paper's region.

Each episode servoes from a random start to a random target of the fitting region (j0 = 0,
20 <= j1 <= 60, 60 <= j2 <= 100 deg) with L-VS, while lvs.calibration.online updates R from the
increments the loop sees: the forward map, a model of V cubic in the joints whose secants are
the increments dV (recursive least squares, or Broyden's update of uncalibrated servoing),
and R its least-squares inverse over the region (eq 5 fitted to the model, as lvs calibrate
fits it to a recording); updates that would make R ill-conditioned or flip the law's descent
are refused and counted. The map is carried
from one episode to the next. Episodes run on the kinematic model (ideal joint tracking,
exact features of the model cameras, gaze on): what is measured is the learner, not the
tracker, and 20 episodes take seconds instead of minutes.

Writes DIR/learning.csv (one row per episode, flushed as it goes), DIR/map.json (after
every episode, the MAP.json format, mode "online"), DIR/learner.npz (the learner's state after
every episode) and DIR/learning.png. The same command again resumes after the last episode
saved and ends with the map an uninterrupted run gives. Exit status 1 when an episode did not
converge. With --reference
MAP.json it also prints R's distance from that map after each episode (each entry relative
to its row's largest), the episodes to 5 %, and servoes the same pairs with the reference's
fixed R to compare the joint paths of the last 5 episodes.

Example:
  lvs analyze geometry --set Lu_mm=325 --set Lf_mm=494 --set W_mm=-260 --set K_mm=-260 \\
      --map-out out/start.json
  lvs learn --map out/start.json --episodes 20 --out out/learn
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from lvs.commands import add_plant_options, plant_from_args
from lvs.options import SEED, owned_out

HELP = "learn R online over L-VS episodes between random pairs of the region (RLS or Broyden)"


def _count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 10000:
        raise argparse.ArgumentTypeError(f"{text}: use a whole number from 1 to 10000")
    return n


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", required=True, metavar="START.json",
                   help="start map (MAP.json, planar), e.g. from lvs analyze geometry --map-out")
    p.add_argument("--episodes", type=_count, default=20, metavar="N", help="episodes (default 20)")
    p.add_argument("--out", required=True, metavar="DIR", help="where learning.csv, map.json go")
    p.add_argument("--method", choices=("rls", "broyden"), default="rls",
                   help="estimator: recursive least squares (default) or Broyden's update")
    p.add_argument("--seed", type=SEED, default=0,
                   help="seed of the start/target pairs, 0 to 2^32-1 (default 0)")
    p.add_argument("--reference", metavar="MAP.json",
                   help="a map to measure the learned R against (e.g. lvs record + lvs calibrate)")
    add_plant_options(p, default="kinematic")


def run(args: argparse.Namespace) -> int:
    from lvs.calibration.maps import load_map

    plant, markers = plant_from_args(args)
    start = load_map(args.map)
    reference = load_map(args.reference) if args.reference else None
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out {args.out}: is a file; give a directory")
    with owned_out("--out", args.out):
        return _learn(args, start, reference, plant, markers)


def _learn(args, start, reference, plant, markers) -> int:
    from lvs.studies.learning import fixed_map_episodes, learn_episodes, row_relative_error

    run = learn_episodes(start, args.episodes, method=args.method, seed=args.seed, out_dir=args.out,
                         plant=plant, markers=markers)
    R_ref = reference.R if reference is not None else None
    run.plot(args.out, R_ref)
    print(f"{args.method}: {len(run.rows)} episodes from {args.map}, seed {args.seed}"
          + (f", resumed after episode {run.resumed_after} of {args.out}/learning.csv"
             if run.resumed_after else ""))
    for r, R in zip(run.rows, run.R, strict=True):
        far = f", R {100 * row_relative_error(R, R_ref):.1f} % off the reference" if R_ref is not None else ""
        print(f"  {r['episode']:3d} {r['stop_reason']:>12s} {r['final_error_mm']:.3f} mm, joint path "
              f"{r['joint_path_deviation_deg']:.2f} deg, {r['updates']} updates, {r['refused']} refused"
              f"{'' if r['within_joint_limits'] else ', LEFT THE JOINT LIMITS'}{far}")
    converged = sum(r["converged"] for r in run.rows)
    print(f"converged {converged} of {len(run.rows)}; refused updates {sum(r['refused'] for r in run.rows)}; "
          f"within the joint limits: {all(r['within_joint_limits'] for r in run.rows)}")
    if reference is not None:
        to5 = run.episodes_to(R_ref, 0.05)
        print(f"R against {args.reference}: start {100 * row_relative_error(start.R, R_ref):.1f} %, "
              f"final {100 * row_relative_error(run.R[-1], R_ref):.1f} %, within 5 % from episode "
              f"{to5 if to5 is not None else 'never'} on")
        fixed = fixed_map_episodes(reference, args.episodes, seed=args.seed)
        last = slice(max(len(run.rows) - 5, 0), None)
        mine = float(np.mean([r["joint_path_deviation_deg"] for r in run.rows[last]]))
        theirs = float(np.mean([f.joint_path_deviation_deg for f in fixed[last]]))
        print(f"joint-path deviation, mean of the last {len(run.rows[last])} episodes: learned "
              f"{mine:.2f} deg, reference map on the same pairs {theirs:.2f} deg (ratio "
              f"{mine / theirs:.2f})")
    print(f"wrote {args.out}/learning.csv, map.json, learner.npz, learning.png")
    if converged < len(run.rows):
        print(f"lvs learn: {len(run.rows) - converged} of {len(run.rows)} episodes did not converge",
              file=sys.stderr)
        return 1
    return 0
