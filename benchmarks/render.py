"""Milliseconds per rendered stereo pair: full frames and k x k supersampled windows.

    PYTHONPATH=. python benchmarks/render.py [--renderer tiny|compiled|egl] [--repeats 30] [--k 8]
        [--window 40]

Pose: the servo regime of the paper's first scenario (hand at (-300, 0, 200) mm, the target ring
30 mm beyond it, both cameras fixating the hand), lean scene. For each resolution it times
``render(left) + render(right)`` and ``render_window`` of a window x window pixel window around the
hand in each camera, and one ``step_frame`` (8 physics steps). Median over the repeats, in ms.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from lvs.model.geometry import Geometry
from lvs.model.kinematics import inverse
from lvs.plant.kinematic import fixation_angles
from lvs.plant.sim import HandEyeSim


def median_ms(fn, repeats: int) -> float:
    fn()                                                   # warm up
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(t))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--renderer", default="tiny", choices=["tiny", "compiled", "egl"])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--k", type=int, default=8)
    ap.add_argument("--window", type=int, default=40)
    args = ap.parse_args()
    rows = []
    for res in ((160, 120), (320, 240), (640, 480)):
        g = Geometry(resolution=res)
        with HandEyeSim(g, renderer=args.renderer) as sim:
            j = inverse(np.array([-0.300, 0.0, 0.200]), g.Lu, g.Lf)
            sim.reset(j)
            P = sim.hand_position()
            sim.reset(j, fixation_angles(g, P), target=P + (g.head - P) * -0.03 / np.linalg.norm(g.head - P))
            corners = {s: (np.round(sim.project(s, P)).astype(int) - args.window // 2).tolist()
                       for s in ("left", "right")}
            full = median_ms(lambda sim=sim: (sim.render("left"), sim.render("right")), args.repeats)
            win = median_ms(lambda sim=sim, c=corners: [
                sim.render_window(s, c[s][0], c[s][1], args.window, args.window, args.k)
                for s in ("left", "right")], args.repeats)
            win1 = median_ms(lambda sim=sim, c=corners: [
                sim.render_window(s, c[s][0], c[s][1], args.window, args.window, 1)
                for s in ("left", "right")], args.repeats)
            step = median_ms(sim.step_frame, args.repeats)
            rows.append({"resolution": f"{res[0]}x{res[1]}", "full_pair_ms": round(full, 2),
                         f"window_pair_k{args.k}_ms": round(win, 2), "window_pair_k1_ms": round(win1, 2),
                         "step_frame_ms": round(step, 3)})
    print(json.dumps({"renderer": args.renderer, "window_px": args.window, "k": args.k,
                      "repeats": args.repeats, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
