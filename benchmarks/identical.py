"""Does a change leave servo runs identical? Every metric and every run-log array, timings aside.

    PYTHONPATH=. python benchmarks/identical.py save REF.npz     # on the reference code
    PYTHONPATH=. python benchmarks/identical.py check REF.npz    # on the changed code

``check`` prints each difference and IDENTICAL or the number of differences (exit 1). 16
``lvs servo`` episodes (windows k = 4 and 1, full frames, four scenarios, 640x480, a camera
turn, noise, C-VS, the neck, latency, five faults, online learning), about a minute in all:
the test of a change meant to be a pure speed-up.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

import numpy as np

RUNS = [
    [],
    ["--supersample", "1"],
    ["--render", "full"],
    ["--scenario", "paper-2"],
    ["--scenario", "region-back"],
    ["--scenario", "region", "--resolution", "640x480"],
    ["--camera-turn", "5,1"],
    ["--noise-px", "0.3", "--seed", "3"],
    ["--law", "cvs"],
    ["--neck", "on", "--max-time", "6"],
    ["--latency-frames", "2"],
    ["--faults", "occluder:start=1", "--max-time", "6"],
    ["--faults", "outlier:start=1", "--faults", "drop:start=2", "--max-time", "6"],
    ["--faults", "jerk:start=1", "--max-time", "6"],
    ["--faults", "distractor:start=1", "--max-time", "6"],
    ["--learn", "online", "--max-time", "6"],
]
TIMING = {"wall_time_s", "realtime_factor", "time_ms_per_frame", "deadline_misses", "worst_overrun_ms"}
#: Marks that say how a run ended, not what it did (``complete``: metrics.json and the log's header).
MARKS = {"complete"}


def run_all() -> dict[str, np.ndarray]:
    """Every run's metrics (as JSON text, timings dropped) and run-log arrays, by ``i:name``."""
    out = {}
    for i, args in enumerate(RUNS):
        with tempfile.TemporaryDirectory() as d:
            r = subprocess.run([sys.executable, "-m", "lvs.cli", "servo", *args, "--out", d],
                               capture_output=True, text=True)
            if r.returncode not in (0, 1):
                sys.exit(f"lvs servo {' '.join(args)} failed: {r.stderr.strip().splitlines()[-1]}")
            with open(os.path.join(d, "metrics.json")) as f:
                m = {k: v for k, v in json.load(f).items() if k not in TIMING | MARKS}
            out[f"{i}:metrics"] = np.array(json.dumps(m, sort_keys=True))
            with np.load(os.path.join(d, "run.npz"), allow_pickle=False) as z:
                for name in z.files:
                    v = z[name]
                    if name == "meta":  # its creation time differs from run to run
                        meta = json.loads(str(v))
                        meta.pop("created_utc", None)
                        for k in MARKS:
                            meta.pop(k, None)
                        v = np.array(json.dumps(meta, sort_keys=True))
                    out[f"{i}:{name}"] = v
        print(i, " ".join(args) or "(default)", m.get("stop_reason"), m.get("final_error_mm"), flush=True)
    return out


def main(what: str, path: str) -> int:
    got = run_all()
    if what == "save":
        np.savez(path, **got)
        return 0
    ref = dict(np.load(path, allow_pickle=False))
    bad = 0
    for key in sorted(set(ref) | set(got)):
        a, b = ref.get(key), got.get(key)
        if a is None or b is None:
            print("missing:", key)
        elif key.endswith(":metrics") and str(a) != str(b):
            ma, mb = json.loads(str(a)), json.loads(str(b))
            print("differs:", key, {x: (ma.get(x), mb.get(x)) for x in set(ma) | set(mb)
                                    if ma.get(x) != mb.get(x)})
        elif a.dtype.kind in "US" and str(a) != str(b):
            print("differs:", key)
        elif a.dtype.kind not in "US" and not (a.shape == b.shape and np.array_equal(a, b, equal_nan=True)):
            print("differs:", key)
        else:
            continue
        bad += 1
    print("IDENTICAL" if not bad else f"{bad} differences")
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("save", "check"):
        sys.exit("usage: python benchmarks/identical.py save|check REF.npz")
    sys.exit(main(sys.argv[1], sys.argv[2]))
