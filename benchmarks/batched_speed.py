"""The batched loop's speed against one by one, side by side in one run.

``python benchmarks/batched_speed.py attraction`` runs ``lvs analyze attraction --json`` with
``--batch on`` and ``--batch off`` in this process, checks that every number but the wall time
is the same, and prints both times and their ratio. ``python benchmarks/batched_speed.py sweep
--episodes N`` times ``lvs sweep --plant kinematic`` against the one-by-one loop on the first
episodes of the same sweep (their rows must be equal but for the timing columns), and prints
episodes per second of both.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
import time

from lvs import cli


def _run(argv: list[str]) -> tuple[str, float]:
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        code = cli.main(argv)
    if code not in (0, None):
        raise SystemExit(f"lvs {' '.join(argv)} exited {code}")
    return buf.getvalue(), time.perf_counter() - t0


def attraction() -> None:
    out = {}
    for mode in ("on", "off"):
        text, wall = _run(["analyze", "attraction", "--json", "--batch", mode])
        result = json.loads(text)
        result.pop("wall_time_s")
        out[mode] = (result, wall)
        print(f"attraction --batch {mode}: {wall:.2f} s")
    same = out["on"][0] == out["off"][0]
    print(f"every --json number the same: {same}; batched / one by one = "
          f"{out['on'][1] / out['off'][1]:.4f} (load average {os.getloadavg()[0]:.2f})")


def sweep(episodes: int, workers: int, single: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        big, small = os.path.join(tmp, "batched"), os.path.join(tmp, "single")
        _, wall = _run(["sweep", "--plant", "kinematic", "--episodes", str(episodes), "--workers",
                        str(workers), "--out", big])
        _, wall1 = _run(["sweep", "--plant", "kinematic", "--episodes", str(single), "--workers", "1",
                         "--one-by-one", "--out", small])
        from lvs.studies.sweep import TIMING_COLUMNS, load_table
        a = {r["episode"]: r for r in load_table(os.path.join(big, "episodes.csv"))}
        b = load_table(os.path.join(small, "episodes.csv"))
        same = all({k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                   == {k: v for k, v in a[r["episode"]].items() if k not in TIMING_COLUMNS} for r in b)
    fast, slow = episodes / wall, single / wall1
    print(f"sweep --plant kinematic --episodes {episodes} --workers {workers}: {wall:.1f} s, "
          f"{fast:.0f} episodes/s; one by one (--one-by-one, 1 worker, {single} episodes): {wall1:.1f} s, "
          f"{slow:.1f} episodes/s; ratio {fast / slow:.0f}x; the {single} rows equal: {same} "
          f"(load average {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("attraction", "sweep"))
    p.add_argument("--episodes", type=int, default=10000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--single", type=int, default=100, help="episodes of the one-by-one run")
    a = p.parse_args()
    attraction() if a.what == "attraction" else sweep(a.episodes, a.workers, a.single)
