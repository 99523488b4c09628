"""Speed-up of ``lvs sweep`` with 2 workers over 1, and the same table from both.

    PYTHONPATH=. python benchmarks/sweep_speed.py [--episodes 200] [--max-time 0.5] [--out /tmp/sweep-speed]

Runs one sweep (random in-view pairs, law and noise varied, seed 11) with 1 worker and
again with 2 in fresh folders; prints both wall times, their ratio, and whether the two
episodes.csv tables are equal apart from the timing columns. Keep --max-time small so
that episode start-up and pool overhead are part of what is measured, not hidden.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

from lvs.studies.sweep import TIMING_COLUMNS, load_table, run_sweep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--max-time", type=float, default=0.5)
    ap.add_argument("--out", default="/tmp/sweep-speed")
    args = ap.parse_args()
    walls, tables = {}, {}
    for w in (1, 2):
        out = Path(args.out) / f"workers{w}"
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        run_sweep(out, episodes=args.episodes, workers=w, seed=11, vary=["pair", "law", "noise"],
                  max_time_s=args.max_time)
        walls[w] = time.perf_counter() - t0
        tables[w] = [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                     for r in load_table(out / "episodes.csv")]
    print(json.dumps({"episodes": args.episodes, "max_time_s": args.max_time,
                      "wall_s_1_worker": round(walls[1], 2), "wall_s_2_workers": round(walls[2], 2),
                      "speedup": round(walls[1] / walls[2], 3), "same_table": tables[1] == tables[2]}))


if __name__ == "__main__":
    main()
