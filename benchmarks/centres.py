"""How well rendered marker centres match the ground-truth projection, per resolution.

    PYTHONPATH=. python benchmarks/centres.py [--poses 50] [--seed 0]

Poses: j0 in +-20 deg, j1 20..60, j2 60..100 deg; cameras at the fixation angles of the hand plus a
uniform +-20 deg offset, so the hand lands anywhere in the image (poses leaving it out are redrawn).

- ``full``: mask centroid of the hand sphere in plain full frames minus ``project(hand)`` [px]
  (TinyRenderer's all-or-nothing pixels: quantisation error).
- ``window_k8``: coverage-weighted centre in a k = 8 window, against the projection and against
  the exact centre of the sphere's image (an ellipse; perspective moves it off the projected
  centre, growing with the distance from the principal point), binned by that distance.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from lvs.model.binocular import angles_from_binocular, binocular_from_point
from lvs.model.geometry import Geometry
from lvs.plant.scene import HAND_RADIUS, HAND_RGB, coverage
from lvs.plant.sim import HandEyeSim


def sphere_image_centre(sim: HandEyeSim, side: str, P: np.ndarray, r: float) -> np.ndarray:
    """Centre of the ellipse X^T Q X = 0, Q = C C^T - (|C|^2 - r^2) I (camera frame), in pixels."""
    M = sim.camera_pose(side)
    C = (P - M[:3, 3]) @ M[:3, :3]
    Q = np.outer(C, C) - (C @ C - r * r) * np.eye(3)
    x, y = np.linalg.solve(Q[:2, :2], -Q[:2, 2])
    return np.array([sim.camera.px * x + sim.camera.u0, sim.camera.py * y + sim.camera.v0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = []
    for res in ((160, 120), (320, 240), (640, 480)):
        g = Geometry(resolution=res)
        rng = np.random.default_rng(args.seed)
        full, rows = [], []
        half = 12 * res[0] // 320 + 2
        with HandEyeSim(g) as sim:
            while len(full) < 2 * args.poses:
                j = np.radians([rng.uniform(-20, 20), rng.uniform(20, 60), rng.uniform(60, 100)])
                sim.reset(j)
                P = sim.hand_position()
                a = angles_from_binocular(binocular_from_point(P, g.head, g.E))
                sim.reset(j, a + np.radians(rng.uniform(-20, 20, 3)))
                uv = {s: sim.project(s, P) for s in ("left", "right")}
                if not all(half < x[0] < res[0] - half and half < x[1] < res[1] - half for x in uv.values()):
                    continue
                for s in ("left", "right"):
                    img = sim.render(s)
                    v, u = np.nonzero(np.all(img == np.array(HAND_RGB, np.uint8), axis=-1))
                    full.append(np.hypot(u.mean() - uv[s][0], v.mean() - uv[s][1]) if len(u) else np.nan)
                    u0, v0 = (np.round(uv[s]).astype(int) - half).tolist()
                    c = coverage(sim.render_window(s, u0, v0, 2 * half + 1, 2 * half + 1, 8), "hand")
                    V, U = np.mgrid[v0:v0 + c.shape[0], u0:u0 + c.shape[1]]
                    m = np.array([(c * U).sum(), (c * V).sum()]) / c.sum()
                    e = sphere_image_centre(sim, s, P, HAND_RADIUS)
                    r = np.hypot(uv[s][0] - sim.camera.u0, uv[s][1] - sim.camera.v0)
                    rows.append((r / (res[0] / 2), np.linalg.norm(m - uv[s]), np.linalg.norm(e - uv[s]),
                                 np.linalg.norm(m - e)))
        full = np.array(full)
        rows = np.array(rows)
        bins = []
        for lo, hi in ((0, 0.1), (0.1, 0.3), (0.3, 0.6), (0.6, 1.3)):
            sel = (rows[:, 0] >= lo) & (rows[:, 0] < hi)
            if sel.any():
                bins.append({"off_axis_frac_of_half_width": f"{lo}-{hi}", "n": int(sel.sum()),
                             "max_err_vs_projection_px": round(float(rows[sel, 1].max()), 4),
                             "max_perspective_bias_px": round(float(rows[sel, 2].max()), 4),
                             "max_err_vs_exact_ellipse_px": round(float(rows[sel, 3].max()), 4)})
        out.append({"resolution": f"{res[0]}x{res[1]}", "images": len(full),
                    "missing": int(np.isnan(full).sum()),
                    "full_max_px": round(float(np.nanmax(full)), 3),
                    "full_rms_px": round(float(np.sqrt(np.nanmean(full ** 2))), 3),
                    "window_k8_max_vs_exact_ellipse_px": round(float(rows[:, 3].max()), 4),
                    "window_k8_by_off_axis": bins})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
