"""Time the fits of eq (5) at 10^3 .. 10^6 samples, and a run-log write/read at 10^4 frames.

    PYTHONPATH=. python benchmarks/fit.py

Samples are drawn uniformly over the paper's region through the analytic model, with 0.1 px
of image noise (as V) and, for the robust fits, 5 % outliers of 20 px. Prints wall times
(best of 3) measured in this run; compare them as ratios, not across machines.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from lvs.calibration.fit import fit_mean_forward, fit_R, fit_region_mean_forward  # noqa: E402
from lvs.calibration.maps import PAPER_REGION  # noqa: E402
from lvs.model.binocular import binocular_from_point  # noqa: E402
from lvs.model.camera import CameraParameters  # noqa: E402
from lvs.model.geometry import Geometry  # noqa: E402
from lvs.model.kinematics import forward  # noqa: E402
from lvs.runtime.log import RunLogWriter, load_log  # noqa: E402


def best(f, *args, repeat=3, **kwargs):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    g = Geometry()
    rng = np.random.default_rng(0)
    noise = 0.1 / g.px
    cols = ("fit_R s", "robust s", "forward s", "robust s", "cells s", "robust s")
    print(f"{'samples':>8} " + " ".join(f"{c:>9}" for c in cols))
    # forward: pooled dV = M dj; cells: the region mean over 5-degree cells (lvs calibrate's
    # differential mode)
    for n in (10**3, 10**4, 10**5, 10**6):
        j = rng.uniform(PAPER_REGION[:, 0], PAPER_REGION[:, 1], (n, 3))
        V = binocular_from_point(forward(j, g.Lu, g.Lf), g.head, g.E)[:, :2]
        V = V + rng.normal(0, noise, V.shape)
        out = rng.random(n) < 0.05
        V[out, 0] += 20 / g.px
        dj = rng.normal(0, 0.01, (n, 2))
        dV = dj @ np.array([[-0.08, -0.09], [0.9, 0.5]]).T + rng.normal(0, noise, (n, 2))
        repeat = 3 if n < 10**6 else 1
        row = [best(fit_R, V, j[:, 1:], repeat=repeat),
               best(fit_R, V, j[:, 1:], loss="cauchy", repeat=repeat),
               best(fit_mean_forward, dj, dV, repeat=repeat),
               best(fit_mean_forward, dj, dV, loss="cauchy", repeat=repeat),
               best(fit_region_mean_forward, dj, dV, j[:, 1:], repeat=repeat),
               best(fit_region_mean_forward, dj, dV, j[:, 1:], loss="soft_l1", repeat=repeat)]
        print(f"{n:>8} " + " ".join(f"{t:9.4f}" for t in row), flush=True)

    cam = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "run.npz")
        frame = dict(joint_velocity_cmd=np.zeros(3), hand_raw=np.ones(4), hand_smooth=np.ones(4),
                     target_raw=np.ones(4), target_smooth=np.ones(4), hand_valid=True,
                     target_valid=True, cameras_moving=False, truth_hand=np.ones(3))
        n = 10**4
        t0 = time.perf_counter()
        w = RunLogWriter(path, kind="servo", geometry=g, camera=cam)
        for k in range(n):
            w.append(t=k / 30, joints=np.full(3, k * 1e-4), **frame)
        t_append = time.perf_counter() - t0
        t1 = time.perf_counter()
        w.close()
        flush = time.perf_counter() - t1
        t2 = time.perf_counter()
        log = load_log(path)
        t_load = time.perf_counter() - t2
        size = os.path.getsize(path)
        assert len(log) == n
    print(f"run log, {n} frames: append total {t_append:.2f} s ({1e6 * t_append / n:.0f} us/frame, "
          f"periodic rewrites included), final rewrite {1e3 * flush:.0f} ms, load {1e3 * t_load:.0f} ms, "
          f"{size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
