"""The Done-when figures of issues 4 and 5 (image-in-the-loop servo runs), one table.

    PYTHONPATH=. python benchmarks/claims.py --learned-abs F.json --learned-diff S.json \
        [--only e,f] [--write docs/claims.md]

Each row is one ``lvs servo --json`` run (a subprocess, so every row is the command a reader
can repeat); the table prints the command and the metrics the issues name. Maps: the
model-based map unless a row names a learned one, by its file name (``lvs record`` +
``lvs calibrate``); ``{tmp}`` in a row stands for ``--tmp``. ``--write`` also writes the table
to a file under one header paragraph: the command, the maps and how they were made, the
machine (docs/claims.md is that file).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

KEYS = ("converged", "final_error_mm", "final_image_error_px", "final_image_error_true_px",
        "joint_path_deviation_deg", "time_to_converge_s", "realtime_factor")


def rows(maps: dict[str, str]) -> list[tuple[str, str]]:
    out = []
    learned = [(k, f"--map {os.path.basename(v)}") for k, v in maps.items() if v]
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
    # C-VS under each miscalibration knob; L-VS designed for a model off by the same amounts
    # (its R is the model's map, so it reads them; lvs servo refuses --miscalibrate with L-VS)
    knobs = ("", "camera_position_mm=10", "baseline_pct=10", "focal_pct=10", "camera_angle_deg=2",
             "link_pct=5")
    models = ("", "--model-set W_mm=-190 --model-set K_mm=-190 --model-set G_mm=10",
              "--model-set baseline_mm=77", "--model-set focal_mm=3.3",
              "--model-set Lu_mm=262.5 --model-set Lf_mm=399")
    for sc in ("paper-1",):
        for m in models:
            out.append(("h", f"--scenario {sc} --law lvs" + (f" {m}" if m else "")))
        for k in knobs:
            out.append(("h", f"--scenario {sc} --law cvs" + (f" --miscalibrate {k}" if k else "")))
    out.append(("i", "--start-joints 0,45,85 --target-joints 12,35,75"))
    out.append(("i", "--start-joints 0,45,85 --target-joints 12,35,75 --resolution 640x480"))
    out.append(("i", "--start-joints 0,45,85 --target-joints 12,35,75 --law cvs"))
    return out


def run(opts: str, tmp: str, maps: dict[str, str]) -> dict:
    """``lvs servo --json`` with a row's options, its map names resolved to their paths."""
    words = [maps.get(w, w) for w in opts.format(tmp=tmp).split()]
    cmd = [sys.executable, "-m", "lvs.cli", "servo", "--json"] + words
    p = subprocess.run(cmd, capture_output=True, text=True)
    if not p.stdout.strip():
        return {"error": p.stderr.strip()[-200:]}
    return json.loads(p.stdout)


def turn_deviations(tmp: str) -> list[str]:
    """Line g: worst distance of the turning runs' hand path (mm) and joint path (deg) from
    the fixed-camera run's, point to nearest point."""
    import numpy as np

    from lvs.runtime.log import load_log

    lines = []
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
                lines.append(f"g {sc} {form} camera-turn {tag}: worst deviation from the fixed-camera "
                             f"path {worst[0]:.2f} mm (hand), {worst[1]:.2f} deg (joints)")
    return lines


def describe_map(path: str) -> str:
    """One sentence on a learned map: what its MAP.json says it is and which log it came from."""
    with open(path) as f:
        m = json.load(f)
    pv = m.get("provenance", {})
    angles = {True: "camera angles logged", False: "no camera angle logged"}.get(
        pv.get("camera_angles_measured"), "camera angles not stated")
    return (f"`{os.path.basename(path)}` is `{path}`: mode {m.get('mode')}, {m.get('form')} form, "
            f"{m.get('dims')}, {m.get('samples')} samples, {100 * m.get('coverage', 0):.0f} % of the region, "
            f"fitted {pv.get('created_utc', '?')} from `{pv.get('log_path', '?')}` "
            f"(a `lvs {pv.get('log_kind', '?')}` log, seed {pv.get('log_seed', '?')}, {angles}, "
            f"sha256 {str(pv.get('log_sha256', '?'))[:12]})")


def machine() -> str:
    """The cores, the processor, the Python and the system the table was run on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{os.cpu_count()} cores ({cpu}), Python {platform.python_version()}, "
            f"{platform.system()} {platform.release()}")


def code_version() -> str:
    """The checkout's commit, marked ``+changes`` when its tracked files differ from it."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "not a git checkout"
    return f"commit {head}" + (" +changes" if dirty else "")


def header(args, n_rows: int, started: str, load: tuple[float, float], wall_s: float) -> str:
    """The one paragraph above the table: the command, the maps and how they were made, the machine."""
    maps = [describe_map(p) for p in (args.learned_abs, args.learned_diff) if p]
    made = ("`--learned-abs` is made by `lvs record --out F.npz` and `lvs calibrate F.npz --out F.json`, "
            "`--learned-diff` by `lvs record --out S.npz --cameras saccade --no-camera-angles` and "
            "`lvs calibrate S.npz --mode differential --out S.json`; the other rows use the model-based map")
    env = f"PYTHONPATH={os.environ['PYTHONPATH']} " if os.environ.get("PYTHONPATH") else ""
    return (f"`{env}python {shlex.join(sys.argv)}`, {started} UTC, {code_version()}: {n_rows} `lvs servo "
            f"--json` runs, {args.jobs} at a time, {wall_s:.0f} s; 320x240 unless a row says "
            f"otherwise, `{{tmp}}` is `{args.tmp}`. Maps: " + "; ".join(maps + [made]) + ". "
            f"Machine: {machine()}, load average {load[0]:.1f} at the start and {load[1]:.1f} at the end; "
            f"`realtime_factor` is measured with {args.jobs} rows running at a time.")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--learned-abs", metavar="F.json",
                    help="absolute map: lvs record + lvs calibrate")
    ap.add_argument("--learned-diff", metavar="S.json",
                    help="differential map: lvs record --cameras saccade --no-camera-angles + "
                         "lvs calibrate --mode differential")
    ap.add_argument("--only", default="e,f,g,h,i")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--tmp", default="/tmp/lvs-claims")
    ap.add_argument("--write", metavar="FILE.md", help="also write the table under its header paragraph")
    args = ap.parse_args()
    os.makedirs(args.tmp, exist_ok=True)
    maps = {"abs": args.learned_abs, "diff": args.learned_diff}
    by_name = {os.path.basename(v): v for v in maps.values() if v}
    if len(by_name) < sum(1 for v in maps.values() if v):
        ap.error("--learned-abs and --learned-diff need different file names: the table names maps by them")
    todo = [r for r in rows(maps) if r[0] in args.only.split(",")]
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M")
    load0, t0 = os.getloadavg()[0], time.monotonic()
    table = ["| line | options | " + " | ".join(KEYS) + " |", "|" + "---|" * (len(KEYS) + 2)]
    print(table[0], flush=True)
    with ThreadPoolExecutor(args.jobs) as ex:
        for (line, opts), m in zip(todo, ex.map(lambda r: run(r[1], args.tmp, by_name), todo), strict=True):
            cells = [str(m.get(k, m.get("error", ""))) for k in KEYS]
            table.append(f"| {line} | {opts} | " + " | ".join(cells) + " |")
            print(table[-1], flush=True)
    deviations = turn_deviations(args.tmp) if "g" in args.only.split(",") else []
    for d in deviations:
        print(d)
    if args.write:
        text = (f"# The servo claims, one `lvs servo` run a row\n\n"
                f"{header(args, len(todo), started, (load0, os.getloadavg()[0]), time.monotonic() - t0)}\n\n"
                + "\n".join(table) + "\n")
        if deviations:
            text += "\nLine g, the turning runs against the fixed-camera run of the same form:\n\n" + "".join(
                f"- {d}\n" for d in deviations)
        with open(args.write, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
