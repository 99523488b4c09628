"""The batched loop's speed against one by one, side by side in one run.

``python benchmarks/batched_speed.py attraction`` runs ``lvs analyze attraction --json`` with
``--batch on`` and ``--batch off`` in this process, checks that every number but the wall time
is the same, and prints both times and their ratio. ``python benchmarks/batched_speed.py sweep
--episodes N`` times ``lvs sweep --plant kinematic`` against ``--one-by-one`` on the first
``--single`` episodes of the same sweep, on the same ``--workers`` (their rows must be equal but
for the timing columns), and prints episodes per second of both by the sweeps' own wall time
(``summary.json``) and by this process's clock around each.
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
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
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
    from lvs.studies.sweep import TIMING_COLUMNS, load_table
    with tempfile.TemporaryDirectory() as tmp:
        big, small = os.path.join(tmp, "batched"), os.path.join(tmp, "single")
        _, wall = _run(["sweep", "--plant", "kinematic", "--episodes", str(episodes), "--workers",
                        str(workers), "--out", big])
        _, wall1 = _run(["sweep", "--plant", "kinematic", "--episodes", str(single), "--workers",
                         str(workers), "--one-by-one", "--out", small])
        own, own1 = (json.load(open(os.path.join(d, "summary.json")))["wall_time_s"] for d in (big, small))
        a = {r["episode"]: r for r in load_table(os.path.join(big, "episodes.csv"))}
        b = load_table(os.path.join(small, "episodes.csv"))
        same = all({k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                   == {k: v for k, v in a[r["episode"]].items() if k not in TIMING_COLUMNS} for r in b)
    for label, t, t1 in (("sweeps' own wall time", own, own1), ("process clock", wall, wall1)):
        fast, slow = episodes / t, single / t1
        print(f"{label}: batched {episodes} in {t:.2f} s, {fast:.0f} episodes/s; one by one {single} "
              f"in {t1:.2f} s, {slow:.1f} episodes/s; ratio {fast / slow:.1f}x")
    print(f"both on {workers} workers; the {single} rows equal: {same} "
          f"(load average {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("attraction", "sweep"))
    p.add_argument("--episodes", type=int, default=10000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--single", type=int, default=400, help="episodes of the one-by-one run")
    a = p.parse_args()
    attraction() if a.what == "attraction" else sweep(a.episodes, a.workers, a.single)
