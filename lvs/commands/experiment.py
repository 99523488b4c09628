"""Run the paper's experiments end to end and write a report.

  paper   Sec 2 (eq 6, Figs 2, 4, 6), the design study (Figs 7, 8), the domain of
          attraction (Figs 9, 10), the trajectory comparison of L-VS and C-VS with and
          without calibration error (Sec 5.2, Fig 12) and camera turning (Sec 5.3, Figs
          13-15) in the PyBullet loop. Writes DIR/report.md (each claim of the paper, our
          number beside it, a verdict HELD / PARTLY / DID NOT HOLD and the likely reason),
          the figures, results.json and episodes/*.json. A progress bar on stderr.
          The simulated basin's 1,088 loop runs take most of the time; --quick (coarser
          grids, fewer episodes) a fraction of it (docs/performance.md).

  imaging each effect of the imaging model (lvs.model.imaging) alone and all together on
          the four scenarios, with the model's own checks: DIR/imaging.md (docs/imaging.md
          is `lvs experiment imaging --out docs`).

Examples:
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
    p.add_argument("what", choices=["paper", "imaging"],
                   help="which experiment set: the paper's, or the imaging effects")
    p.add_argument("--out", metavar="DIR", default="out/paper",
                   help="where report.md, figures and results go (default out/paper)")
    p.add_argument("--quick", action="store_true",
                   help="coarser grids, fewer knobs and turning runs (about 40 %% of the time)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="K",
                   help="processes for the PyBullet episodes (default 2; 1 = none)")
    p.add_argument("--engine", choices=["pool", "dask"], default="pool",
                   help="where the episodes run: local processes (default) or a Dask cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="with --engine dask: the scheduler's address (default: a local cluster)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def run(args) -> int:
    from lvs.studies.experiments import PaperPlan, run_paper  # import cost: see lvs.commands

    if not 1 <= args.workers <= 64:
        raise ValueError(f"--workers {args.workers}: use 1 to 64 processes")
    if args.what == "imaging":
        from lvs.studies.experiments.imaging import write_page  # import cost: see lvs.commands
        from lvs.studies.runner import open_executor  # import cost: see lvs.commands
        with open_executor(args.engine, args.workers, args.scheduler) as pool:
            path = write_page(args.out, pool)
        print(f"wrote {path}")
        return 0
    plan = PaperPlan.quick() if args.quick else PaperPlan.full()
    report = run_paper(args.out, plan, workers=args.workers, engine=args.engine,
                       scheduler=args.scheduler, progress_stream=None if args.no_progress else sys.stderr)
    print(f"wrote {args.out}/report.md ({len(report.traces)} episodes, {report.wall_time_s:.0f} s)")
    for i, r in enumerate(report.results, 1):
        for j, c in enumerate(r.claims, 1):
            print(f"  {i}.{j} {r.key:12s} {c.verdict}")
    return 0
