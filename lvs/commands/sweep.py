"""Monte Carlo campaigns of servo episodes on a process pool or a Dask cluster (studies/sweep.py).

Episode i's parameters come from the sweep seed and i alone; one CSV row per episode is
appended as it finishes, and a rerun of the same command skips the finished episodes.

Examples:
  lvs sweep --out out/sweep --episodes 200 --vary pair
  lvs sweep --out out/cvs --episodes 500 --vary pair,law,miscalibration,noise --workers 2
  lvs sweep --out out/faults --episodes 100 --faults drop:start=1,frames=3 --max-time 10
  lvs sweep --out out/big --episodes 10000 --engine dask --scheduler tcp://10.0.0.5:8786
  lvs sweep --out out/learned --episodes 1000 --map F.json --resolution 640x480 --gain 2
"""

from __future__ import annotations

import json
import sys

from lvs.commands import add_camera_options, add_plant_options, plant_from_args, resolve_camera_options
from lvs.options import SEED, WORKERS, check_camera_turn, check_set, number, owned_out, unique_keys, whole
from lvs.servo.stop import TOL_PX
from lvs.servo.task import LAMBDA

HELP = "Monte Carlo sweep of servo episodes over targets, laws, miscalibration, noise, faults"


def add_arguments(p) -> None:
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder of episodes.csv, sweep.json, summary.json and plots (resumable)")
    p.add_argument("--episodes", type=whole(1, 1_000_000), default=100, metavar="N",
                   help="episodes, 1 to 1000000 (default 100)")
    p.add_argument("--workers", type=WORKERS, metavar="K", help="processes, 1 to 64 (default: every core)")
    p.add_argument("--seed", type=SEED, default=0, help="sweep seed, 0 to 2^32-1 (default 0)")
    p.add_argument("--vary", default="pair", metavar="A,B",
                   help="what is drawn at random: pair, law, miscalibration, camera_turn, noise "
                        "(comma-separated; default pair)")
    p.add_argument("--faults", action="append", default=[], metavar="SPEC",
                   help="fault spec for lvs.runtime.faults.parse_faults (repeatable)")
    p.add_argument("--latency-frames", type=whole(0, 30), default=0, metavar="N",
                   help="every episode's law sees the features of N frames ago (default 0)")
    p.add_argument("--resume-on-reappear", action="store_true",
                   help="a marker lost and measured again resumes the episode (default: stop)")
    p.add_argument("--max-time", type=number(0.1, 3600), default=20.0, metavar="S",
                   help="timeout of each episode [s] of simulated time, 0.1 to 3600 (default 20)")
    p.add_argument("--map", metavar="MAP.json", help="L-VS map from 'lvs calibrate' (default: model-based)")
    p.add_argument("--gain", type=number(1e-3, 100), default=LAMBDA,
                   help=f"lambda [1/s], 0.001 to 100 (default {LAMBDA})")
    p.add_argument("--law", choices=["lvs", "cvs"],
                   help="the law of every episode (default lvs; --vary law draws it instead)")
    p.add_argument("--tol-px", type=number(1e-4, 100), default=TOL_PX, metavar="PX",
                   help="convergence threshold of the settled image error [px], 0.0001 to 100 "
                        "(default %(default)s)")
    p.add_argument("--resolution", metavar="WxH",
                   help="image size (default 320x240); the simulator's markers are tracked from "
                        "240x180 to 4096x4096 (smaller images lose the hand: docs/decisions.md)")
    p.add_argument("--camera-turn", metavar="AMP_DEG,FREQ_HZ[,in-phase|opposite]",
                   help="the same pan disturbance in every episode (--vary camera_turn draws it)")
    add_camera_options(p)
    add_plant_options(p)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a geometry parameter of the true system")
    p.add_argument("--engine", choices=["pool", "dask"], default="pool",
                   help="where episodes run: a local process pool (default) or a Dask cluster "
                        "(pip install '.[dask]')")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="with --engine dask: the scheduler's address, e.g. tcp://10.0.0.5:8786 "
                        "(default: a local cluster of --workers processes on 127.0.0.1)")
    p.add_argument("--batch", type=whole(1, 1_000_000), metavar="B",
                   help="episodes per task, 1 to 1000000 (default: sized so the engine costs < 2 %% of the "
                        "work; on the kinematic plant a quarter of a worker's share, at most 2500)")
    p.add_argument("--one-by-one", action="store_true",
                   help="--plant kinematic: run each episode alone through the loop (the same "
                   "rows; to compare speed)")
    p.add_argument("--start-method", choices=["spawn", "fork"], default="spawn",
                   help="how worker processes start (default spawn)")
    p.add_argument("--json", action="store_true", help="print summary.json on stdout, nothing else")


def run(args) -> int:
    resolve_camera_options(args)
    vary = [v.strip() for v in args.vary.split(",") if v.strip()]
    plant, markers = plant_from_args(args)
    if len(set(vary)) != len(vary):
        raise ValueError(f"--vary {args.vary}: names one thing twice; give each once")
    unique_keys("--faults", args.faults)
    check_set(args.set)
    check_camera_turn(args.camera_turn)
    if args.map and args.law == "cvs":
        raise ValueError("--map: C-VS (--law cvs) uses no map; drop --map or use --law lvs")
    if args.one_by_one and plant.name != "kinematic":
        raise ValueError(f"--one-by-one: only --plant kinematic runs a task's episodes as one batch; "
                         f"--plant {plant.name} runs them one by one already: drop --one-by-one")
    for f in args.faults:
        from lvs.runtime.faults import parse_faults  # import cost: see lvs.commands
        start = parse_faults([f])[0].start_s
        if start >= args.max_time:
            raise ValueError(f"--faults {f}: starts at {start:g} s, after each episode ends "
                             f"(--max-time {args.max_time:g}); start it earlier or run longer")
    if args.scheduler and args.workers:
        raise ValueError("--workers: the cluster at --scheduler has its own workers; drop --workers")

    def progress(done: int, total: int, row: dict) -> None:
        if not args.json:
            print(f"  {done}/{total} episode {row['episode']}: {row['stop_reason']} "
                  f"final error {row['final_error_mm'] or '-'} mm", file=sys.stderr, flush=True)

    with owned_out("--out", args.out):
        s = _sweep(args, vary, progress, plant, markers)
    if args.json:
        json.dump(s, sys.stdout)
        sys.stdout.write("\n")
    else:
        a = s["all"]
        print(f"{a['episodes']} episodes in {args.out}/episodes.csv ({s['episodes_run']} run now, "
              f"{s['wall_time_s']} s of wall time on {s['workers']} worker"
              f"{'s' if s['workers'] != 1 else ''}): success rate {a['success_rate']}, "
              f"median final error {a['final_error_mm_median']} mm")
    if s["failed"]:
        print(f"lvs sweep: {s['failed']} episode(s) failed with an error ({s['first_failure']}); "
              "run the same command again to retry them", file=sys.stderr)
        return 1
    return 0


def _sweep(args, vary, progress, plant, markers) -> dict:
    from lvs.studies.sweep import run_sweep  # import cost: see lvs.commands

    return run_sweep(args.out, episodes=args.episodes, workers=args.workers, seed=args.seed, vary=vary,
                     faults=args.faults, max_time_s=args.max_time, render=args.render,
                     supersample=args.supersample, overrides=args.set, start_method=args.start_method,
                     latency_frames=args.latency_frames, resume_on_reappear=args.resume_on_reappear,
                     map_path=args.map, gain=args.gain, law=args.law, tol_px=args.tol_px,
                     resolution=args.resolution, camera_turn=args.camera_turn, engine=args.engine,
                     scheduler=args.scheduler, batch=args.batch, progress=progress, plant=plant,
                     markers=markers, batch_loop=not args.one_by_one)
