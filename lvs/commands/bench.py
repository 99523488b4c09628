"""Time the loop's stages side by side at several resolutions (see studies/bench.py).

Render floor, full-frame loop period and their ratio; real-time factors with full frames,
plain windows and the default supersampled windows (each also in CPU time, which a loaded
machine does not inflate; the windows also by TinyRenderer); the compiled renderer's compile
time and install size; the tracker against
cv2.SimpleBlobDetector on the same frames; smoother, law, physics; and the eq (5) fit at
10^3 .. 10^6 samples. Timings are this machine's, in one run: compare them as ratios.

Examples:
  lvs bench
  lvs bench --json --resolution 320x240
"""

from __future__ import annotations

import json
import sys

HELP = "time rendering, tracking, the loop and the fit at several resolutions"

_ROWS = (("render_pair_ms", "render stereo pair [ms]"), ("loop_step_ms", "full-frame loop period [ms]"),
         ("loop_over_render", "loop / render"), ("realtime_factor", "real time x, full frames"),
         ("realtime_factor_windows", "real time x, windows k=1"),
         ("realtime_factor_default", "real time x, default windows"),
         ("realtime_factor_windows_tiny", "real time x, windows k=1, tiny"),
         ("realtime_factor_default_tiny", "real time x, default, tiny"),
         ("tracker_full_ms", "tracker, full frames [ms]"), ("tracker_window_ms", "tracker, windows [ms]"),
         ("simpleblob_ms", "SimpleBlobDetector [ms]"), ("tracker_rms_px", "tracker rms, windows [px]"),
         ("tracker_full_rms_px", "tracker rms, full [px]"), ("simpleblob_rms_px", "SimpleBlob rms [px]"),
         ("simpleblob_found", "SimpleBlob found"), ("smoother_update_ms", "smoother update [ms]"),
         ("law_ms", "control law [ms]"), ("step_frame_ms", "physics step_frame [ms]"),
         ("render_pair_cpu_ms", "CPU: render pair [ms]"), ("loop_step_cpu_ms", "CPU: loop period [ms]"),
         ("loop_over_render_cpu", "CPU: loop / render"), ("realtime_factor_cpu", "CPU: real time x, full"),
         ("realtime_factor_windows_cpu", "CPU: real time x, windows k=1"),
         ("realtime_factor_default_cpu", "CPU: real time x, default"),
         ("tracker_window_cpu_ms", "CPU: tracker, windows [ms]"),
         ("simpleblob_cpu_ms", "CPU: SimpleBlobDetector [ms]"))


def add_arguments(p) -> None:
    p.add_argument("--resolution", action="append", metavar="WxH",
                   help="resolution (repeatable; default 160x120, 320x240, 640x480)")
    p.add_argument("--episode-time", type=float, default=3.0, metavar="S",
                   help="simulated seconds of the standard episode (default 3)")
    p.add_argument("--repeats", type=int, default=20, help="repeats of each micro-timing (default 20)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution {text}: expected WxH, for example 320x240") from None
    if not (32 <= w <= 1280 and 24 <= h <= 960):
        raise ValueError(f"--resolution {text}: must be between 32x24 and 1280x960")
    return w, h


def run(args) -> int:
    from lvs.studies.bench import RESOLUTIONS, bench  # import cost: see lvs.commands

    res = [_resolution(r) for r in args.resolution] if args.resolution else list(RESOLUTIONS)
    if not 0.2 <= args.episode_time <= 60:
        raise ValueError(f"--episode-time {args.episode_time}: must be between 0.2 and 60 s")
    if not 1 <= args.repeats <= 1000:
        raise ValueError(f"--repeats {args.repeats}: must be between 1 and 1000")
    out = bench(res, episode_time_s=args.episode_time, repeats=args.repeats)
    if args.json:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    keys = [k for k in out if k not in ("fit_ms", "raster")]
    print(f"{'':32s}" + "".join(f"{k:>12s}" for k in keys))
    for key, label in _ROWS:
        if key in out[keys[0]]:
            print(f"{label:32s}" + "".join(f"{out[k][key]:12.4g}" for k in keys))
    for stage in out[keys[0]]["loop_breakdown_ms"]:
        print(f"{'full-frame loop: ' + stage + ' [ms]':32s}"
              + "".join(f"{out[k]['loop_breakdown_ms'][stage]:12.4g}" for k in keys))
    if "raster" in out:
        r = out["raster"]
        print(f"compiled code, first call with an empty numba cache / with it: windows {r['compile_s']:g} "
              f"/ {r['cached_load_s']:g} s, tracker {r['tracker_compile_s']:g} / "
              f"{r['tracker_cached_load_s']:g} s; numba + llvmlite {r['numba_installed_mb']:g} MB on disk")
    print("fit_R (eq 5) [ms]: " + ", ".join(f"{n} samples {ms:g}" for n, ms in out["fit_ms"].items()))
    return 0
