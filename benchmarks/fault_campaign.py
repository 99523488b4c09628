"""The fault campaign of issue 8: lvs sweep per fault type and severity, one table.

Every case runs the same random start/target pairs (``--vary pair``, sweep seed 0) with one
fault; an episode either converged, stopped safely (a stop other than converged/timeout with
the arm at rest one frame later, every command finite and within the speed limit, every joint
within its limits), or did anything else (must be 0). Writes ``docs/fault-campaign.md``.

    PYTHONPATH=. python benchmarks/fault_campaign.py [--episodes 10] [--out out/campaign]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from lvs.studies.sweep import load_table, run_sweep

# (name, promise, sweep options); faults start at 1 s, while the arm is still moving.
# promise: "converge" (a fault the smoother bridges), "stop" (it cannot: a safe stop), or
# "either" (converged or a safe stop are both fine; nothing else is).
CASES = [
    ("occlusion hand 1 frame", "converge", {"faults": ["occlusion:marker=hand,start=1.0,frames=1"]}),
    ("occlusion hand 5 frames", "converge", {"faults": ["occlusion:marker=hand,start=1.0,frames=5"]}),
    ("occlusion hand 3 frames", "converge", {"faults": ["occlusion:marker=hand,start=1.0,frames=3"]}),
    ("occlusion target 5 frames", "converge", {"faults": ["occlusion:marker=target,start=1.0,frames=5"]}),
    ("dropped frames 1", "converge", {"faults": ["drop:start=1.0,frames=1"]}),
    ("dropped frames 5", "converge", {"faults": ["drop:start=1.0,frames=5"]}),
    ("outlier 10 px", "converge", {"faults": ["outlier:start=1.0,px=10"]}),
    ("outlier 30 px", "converge", {"faults": ["outlier:start=1.0,px=30"]}),
    ("outlier 50 px", "converge", {"faults": ["outlier:start=1.0,px=50"]}),
    ("camera jerk 2 deg", "converge", {"faults": ["jerk:start=1.0,deg=2"]}),
    ("camera jerk 10 deg", "either", {"faults": ["jerk:start=1.0,deg=10"]}),
    ("latency 1 frame", "converge", {"latency_frames": 1}),
    ("latency 3 frames", "converge", {"latency_frames": 3}),
    ("distractor 40 mm from the target", "either", {"faults": ["distractor:start=0.5,offset_mm=40"]}),
    ("occlusion 20 frames, resume on reappear", "either",
     {"faults": ["occlusion:marker=hand,start=1.0,frames=20"], "resume_on_reappear": True}),
    ("occlusion hand 30 frames", "stop", {"faults": ["occlusion:marker=hand,start=1.0,frames=30"]}),
    ("dropped frames 15", "stop", {"faults": ["drop:start=1.0,frames=15"]}),
    ("occluder in front of the hand", "stop", {"faults": ["occluder:start=1.0"]}),
    ("occluder in front of the target", "stop", {"faults": ["occluder:start=1.0,marker=target"]}),
    ("distractor parked on the target", "either", {"faults": ["distractor:start=0.5,offset_mm=0"]}),
]


def _true(text: str) -> bool:
    return text in ("1", "True", "true")


def classify(row: dict) -> str:
    safe = all(_true(row[k]) for k in ("command_finite", "command_within_limit", "joints_within_limits"))
    if row["stop_reason"] == "converged" and safe:
        return "converged"
    if row["stop_reason"] not in ("converged", "timeout", "error") and safe and \
            float(row["joint_speed_after_stop_rad_s"] or "nan") == 0.0:
        return "stopped safely"
    return "other"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--max-time", type=float, default=15.0)
    ap.add_argument("--out", default="out/campaign")
    ap.add_argument("--doc", default="docs/fault-campaign.md")
    a = ap.parse_args()
    t0 = time.perf_counter()
    lines = ["| fault | promise | episodes | converged | stopped safely | anything else | "
             "median final error [mm] |", "|---|---|---|---|---|---|---|"]
    total = {"n": 0, "converged": 0, "stopped safely": 0, "other": 0}
    episode_wall = 0.0
    for name, promise, opts in CASES:
        out = Path(a.out) / name.replace(" ", "_").replace(",", "")
        run_sweep(out, episodes=a.episodes, workers=a.workers, seed=0, vary=("pair",),
                  max_time_s=a.max_time, **opts)
        rows = load_table(out / "episodes.csv")
        episode_wall += sum(float(r["wall_time_s"] or 0) for r in rows)
        kinds = [classify(r) for r in rows]
        errs = sorted(float(r["final_error_mm"]) for r, k in zip(rows, kinds, strict=True)
                      if k == "converged" and r["final_error_mm"])
        med = f"{errs[len(errs) // 2]:.3f}" if errs else "-"
        n = len(rows)
        c = {k: kinds.count(k) for k in ("converged", "stopped safely", "other")}
        for k in c:
            total[k] += c[k]
        total["n"] += n
        lines.append(f"| {name} | {promise} | {n} | {100 * c['converged'] / n:.0f} % | "
                     f"{100 * c['stopped safely'] / n:.0f} % | {c['other']} | {med} |")
        print(lines[-1], flush=True)
    wall = time.perf_counter() - t0
    head = (f"# Fault campaign\n\n`PYTHONPATH=. python benchmarks/fault_campaign.py --episodes {a.episodes}`"
            f" ({total['n']} episodes of `lvs sweep --vary pair`, L-VS, 320x240 windows, faults at 1 s,"
            f" max {a.max_time:g} s each; {episode_wall / 60:.1f} min of episode wall time in all,"
            f" this invocation {wall / 60:.1f} min on {a.workers} workers). Converged: {total['converged']};"
            f" stopped safely: {total['stopped safely']}; anything else: {total['other']}.\n\n")
    Path(a.doc).parent.mkdir(parents=True, exist_ok=True)
    Path(a.doc).write_text(head + "\n".join(lines) + "\n")
    print(head)


if __name__ == "__main__":
    main()
