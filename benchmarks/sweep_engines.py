"""The same sweep on the local process pool and on a local Dask cluster: same table? what cost?

    PYTHONPATH=. python benchmarks/sweep_engines.py [--episodes 40] [--workers 2] [--seed 0]
                                                    [--vary pair,law,noise] [--out /tmp/sweep-engines]

Runs the sweep with ``--engine pool`` and then ``--engine dask`` (a local cluster of the same
number of single-threaded worker processes on 127.0.0.1) in fresh folders, and prints:
whether the two episodes.csv tables are equal apart from the timing columns; each engine's
wall time; and each engine's overhead, the worker time not spent inside episodes,
``(workers * wall - sum of the episodes' own wall times) / episodes``, and Dask's extra
overhead per episode as a share of the mean episode (the figure the README quotes). The
overhead is taken from the episodes' own clocks so that a load change between the two runs
moves it less than it moves the wall times.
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
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vary", default="pair,law,noise")
    ap.add_argument("--max-time", type=float, default=20.0)
    ap.add_argument("--out", default="/tmp/sweep-engines")
    args = ap.parse_args()
    res, tables = {}, {}
    for engine in ("pool", "dask"):
        out = Path(args.out) / engine
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        s = run_sweep(out, episodes=args.episodes, workers=args.workers, seed=args.seed,
                      vary=args.vary.split(","), max_time_s=args.max_time, engine=engine)
        wall = time.perf_counter() - t0
        rows = load_table(out / "episodes.csv")
        inside = sum(float(r["wall_time_s"]) for r in rows if r["wall_time_s"])
        tables[engine] = [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]
        res[engine] = {"wall_s": round(wall, 2), "episode_wall_s_mean": round(inside / len(rows), 3),
                       "overhead_s_per_episode": round((args.workers * wall - inside) / len(rows), 3),
                       "batch": s["batch"], "success_rate": s["all"]["success_rate"]}
    extra = res["dask"]["overhead_s_per_episode"] - res["pool"]["overhead_s_per_episode"]
    print(json.dumps({"episodes": args.episodes, "workers": args.workers, **res,
                      "same_table": tables["pool"] == tables["dask"],
                      "dask_extra_overhead_s_per_episode": round(extra, 3),
                      "dask_extra_overhead_share": round(extra / res["pool"]["episode_wall_s_mean"], 4),
                      "wall_ratio_dask_over_pool": round(res["dask"]["wall_s"] / res["pool"]["wall_s"], 3)},
                     indent=1))


if __name__ == "__main__":
    main()
