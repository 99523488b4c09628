"""The Done-when figures of issues 4 and 5 (image-in-the-loop servo runs), one table.

    PYTHONPATH=. python benchmarks/claims.py --learned-abs A.json --learned-diff D.json [--only e,f]

Each row is one ``lvs servo --json`` run (a subprocess, so every row is the command a reader
can repeat); the table prints the command and the metrics the issues name. Maps: the
model-based map unless a row names a learned one (``lvs record`` + ``lvs calibrate``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

KEYS = ("converged", "final_error_mm", "final_image_error_px", "final_image_error_true_px",
        "joint_path_deviation_deg", "time_to_converge_s", "realtime_factor")


def rows(maps: dict[str, str]) -> list[tuple[str, str]]:
    out = []
    learned = [(k, f"--map {v}") for k, v in maps.items() if v]
    for sc in ("paper-1", "paper-2"):
        for _name, m in [("model", "")] + learned:
            out.append(("e", f"--scenario {sc} {m}"))
            out.append(("e", f"--scenario {sc} {m} --resolution 640x480"))
        out.append(("e", f"--scenario {sc} --render full"))
        out.append(("e", f"--scenario {sc} --supersample 1"))
        out.append(("e", f"--scenario {sc} --render full --resolution 640x480"))
    for sc in ("region", "region-back"):
        for form in ("atan", "linear"):
            out.append(("f", f"--scenario {sc} --form {form}"))
            out.append(("f", f"--scenario {sc} --form {form} --law cvs"))
    for sc in ("paper-1", "paper-2"):
        for form in ("atan", "linear"):
            out.append(("g", f"--scenario {sc} --form {form} --out {{tmp}}/g-{sc}-{form}-fixed"))
            for turn in ("5,1", "5,1,opposite"):
                tag = turn.replace(",", "_")
                out.append(("g", f"--scenario {sc} --form {form} --camera-turn {turn} "
                                 f"--out {{tmp}}/g-{sc}-{form}-{tag}"))
        out.append(("g", f"--scenario {sc} --camera-turn 5,1 --supersample 4"))
        out.append(("g", f"--scenario {sc} --law cvs --miscalibrate camera_angles=frozen"))
        out.append(("g", f"--scenario {sc} --law cvs --camera-turn 5,1 --miscalibrate camera_angles=frozen"))
    knobs = ("", "camera_position_mm=10", "baseline_pct=10", "focal_pct=10", "camera_angle_deg=2",
             "link_pct=5")
    for sc in ("paper-1",):
        for law in ("lvs", "cvs"):
            for k in knobs:
                out.append(("h", f"--scenario {sc} --law {law}" + (f" --miscalibrate {k}" if k else "")))
    out.append(("i", "--start-joints 0,45,85 --target-joints 12,35,75"))
    out.append(("i", "--start-joints 0,45,85 --target-joints 12,35,75 --resolution 640x480"))
    out.append(("i", "--start-joints 0,45,85 --target-joints 12,35,75 --law cvs"))
    return out


def run(opts: str, tmp: str) -> dict:
    cmd = [sys.executable, "-m", "lvs.cli", "servo", "--json"] + opts.format(tmp=tmp).split()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if not p.stdout.strip():
        return {"error": p.stderr.strip()[-200:]}
    return json.loads(p.stdout)


def turn_deviations(tmp: str) -> None:
    """Line g: worst distance of the turning runs' hand path (mm) and joint path (deg) from
    the fixed-camera run's, point to nearest point."""
    import numpy as np

    from lvs.runtime.log import load_log

    for sc in ("paper-1", "paper-2"):
        for form in ("atan", "linear"):
            ref = load_log(f"{tmp}/g-{sc}-{form}-fixed/run.npz")
            for tag in ("5_1", "5_1_opposite"):
                run = load_log(f"{tmp}/g-{sc}-{form}-{tag}/run.npz")
                worst = []
                for key, scale in (("truth_hand", 1e3), ("truth_joints", 180 / np.pi)):
                    a, b = getattr(run, key), getattr(ref, key)
                    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2).min(axis=1)
                    worst.append(scale * float(d.max()))
                print(f"g {sc} {form} camera-turn {tag}: worst deviation from the fixed-camera path "
                      f"{worst[0]:.2f} mm (hand), {worst[1]:.2f} deg (joints)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--learned-abs")
    ap.add_argument("--learned-diff")
    ap.add_argument("--only", default="e,f,g,h,i")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--tmp", default="/tmp/lvs-claims")
    args = ap.parse_args()
    os.makedirs(args.tmp, exist_ok=True)
    todo = [r for r in rows({"abs": args.learned_abs, "diff": args.learned_diff})
            if r[0] in args.only.split(",")]
    print("| line | options | " + " | ".join(KEYS) + " |", flush=True)
    with ThreadPoolExecutor(args.jobs) as ex:
        for (line, opts), m in zip(todo, ex.map(lambda r: run(r[1], args.tmp), todo), strict=True):
            cells = [str(m.get(k, m.get("error", ""))) for k in KEYS]
            print(f"| {line} | {opts.format(tmp=args.tmp)} | " + " | ".join(cells) + " |", flush=True)
    if "g" in args.only.split(","):
        turn_deviations(args.tmp)


if __name__ == "__main__":
    main()
