"""Run the paper's experiments end to end and write a report.

  paper   Sec 2 (eq 6, Figs 2, 4, 6), the design study (Figs 7, 8), the domain of
          attraction (Figs 9, 10), the trajectory comparison of L-VS and C-VS with and
          without calibration error (Sec 5.2, Fig 12) and camera turning (Sec 5.3, Figs
          13-15) in the PyBullet loop. Writes DIR/report.md (each claim of the paper, our
          number beside it, a verdict HELD / PARTLY / DID NOT HOLD and the likely reason),
          the figures, results.json and episodes/*.json. A progress bar on stderr.
          The robustness curves below (about 2,500 episodes, resumable in DIR/robustness)
          take most of the time; --quick (coarser grids, fewer episodes, the quick curves)
          a fraction of it.

  robustness
          where each law breaks: success of L-VS and C-VS against the size of each
          calibration error of the model (focal length, links, baseline, head, principal
          point, together; the angle readings C-VS reads), 20 seeded start/target pairs a
          point, image loop and kinematic plant; DIR/report.md (claims 6.2 and 6.3 from the
          break points), robustness.csv (counts per point), robustness_success.png; resumable.
          lvs experiment paper runs it too (--quick: two magnitudes an error, 6 pairs).

  imaging each effect of the imaging model (lvs.model.imaging) alone and all together on
          the four scenarios, with the model's own checks: DIR/imaging.md (docs/imaging.md
          is `lvs experiment imaging --out docs`).

Examples:
  lvs experiment robustness --quick --out out/robustness-quick
  lvs experiment paper --out out/paper
  lvs experiment paper --quick --out /tmp/paper-quick
  lvs experiment paper --quick --engine dask --out /tmp/paper-dask
"""

from __future__ import annotations

import argparse
import os
import sys

HELP = "run the paper's experiments end to end and write report.md with figures and verdicts"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("what", choices=["paper", "robustness", "imaging"],
                   help="the paper's experiments, the robustness curves alone, or the imaging effects")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="where report.md, figures and results go (default out/paper, "
                        "out/robustness or out/imaging)")
    p.add_argument("--quick", action="store_true",
                   help="coarser grids, fewer knobs and turning runs; the robustness curves at two "
                        "magnitudes an error, 6 pairs a point; the imaging study on paper-1 alone")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="K",
                   help="processes for the PyBullet episodes (default 2; 1 = none)")
    p.add_argument("--engine", choices=["pool", "dask"], default="pool",
                   help="where the episodes run: local processes (default) or a Dask cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="with --engine dask: the scheduler's address (default: a local cluster)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def run(args) -> int:
    if not 1 <= args.workers <= 64:
        raise ValueError(f"--workers {args.workers}: use 1 to 64 processes")
    args.out = args.out or f"out/{args.what}"
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out {args.out}: is a file; give a directory")
    if args.what == "robustness":
        return _robustness(args)
    if args.what == "imaging":
        from lvs.studies.experiments.imaging import SCENARIOS_BY_PLAN, write_page  # import cost
        from lvs.studies.runner import open_executor  # import cost: see lvs.commands
        with open_executor(args.engine, args.workers, args.scheduler) as pool:  # --quick: paper-1 alone
            path = write_page(args.out, pool, SCENARIOS_BY_PLAN["quick" if args.quick else "full"])
        print(f"wrote {path}")
        return 0
    from lvs.studies.experiments import PaperPlan, run_paper  # import cost: see lvs.commands

    plan = PaperPlan.quick() if args.quick else PaperPlan.full()
    report = run_paper(args.out, plan, workers=args.workers, engine=args.engine,
                       scheduler=args.scheduler, progress_stream=None if args.no_progress else sys.stderr)
    print(f"wrote {args.out}/report.md ({len(report.traces)} episodes, {report.wall_time_s:.0f} s)")
    for i, r in enumerate(report.results, 1):
        for j, c in enumerate(r.claims, 1):
            print(f"  {i}.{j} {r.key:12s} {c.verdict}")
    return 0


def _robustness(args) -> int:
    from lvs.studies.experiments.robustness import robustness_claims, write_report  # import cost
    from lvs.studies.robustness import RobustnessPlan, run_robustness  # import cost: see lvs.commands
    from lvs.studies.runner import check_engine  # import cost: see lvs.commands

    check_engine(args.engine, args.scheduler)
    plan = RobustnessPlan.quick() if args.quick else RobustnessPlan.full()

    def tick(what: str) -> None:
        if not args.no_progress:
            sys.stderr.write(f"  {what}\n")
    res = run_robustness(args.out, plan, workers=args.workers, engine=args.engine,
                         scheduler=args.scheduler, progress=tick)
    path = write_report(res, args.out)
    c62, c63, _ = robustness_claims(res)
    again = "" if not res.read_back else (
        f"; {res.read_back} of {res.sweeps} sweeps were already in {args.out} from an earlier run and "
        "were read back, not run again (use another --out to run them anew)")
    print(f"wrote {path}, robustness.csv and robustness_success.png ({len(res.points)} points, "
          f"{res.wall_time_s:.0f} s{again})")
    print(f"  6.2 trajectories  {c62.verdict}\n  6.3 convergence   {c63.verdict}")
    return 0
