"""How much of each marker the arm (and the other marker) hides, over the paper's workspace.

    PYTHONPATH=. python benchmarks/occlusion.py [--resolution 320x240] [--step-deg 5] [--k 4]

For each pose the cameras fixate the hand (the servo regime). Marker areas are measured in k x k
supersampled windows from colour (lvs.plant.scene.coverage), with and without the arm drawn
(HandEyeSim(draw_arm=False)); hidden fraction = 1 - area_with / area_without.

1. Hand marker over the fitting region of Sec 2.4 (j0 = 0, j1 20..60 deg, j2 60..100 deg) ("fit"),
   and over random poses of the joint range with |j0| < 29 deg and the hand 150 mm or more in
   front of the head ("random").
2. At convergence (target ring centred on the hand) over the same region and at the paper's two
   scenario points (x, z) = (-300, 200) and (100, 300) mm, y = 0: the ring hidden by the arm, the
   ring hidden by the hand sphere and the hand hidden by the ring.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

import lvs.plant.scene
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward, inverse
from lvs.plant.kinematic import fixation_angles
from lvs.plant.scene import coverage
from lvs.plant.sim import HandEyeSim

SCENARIO_POINTS_MM = [(-300.0, 0.0, 200.0), (100.0, 0.0, 300.0)]
FAR_AWAY_JOINTS = np.radians([0.0, 20.0, 5.0])  # hand out of the way (x ~ 0.6 m lateral)


def areas(sim: HandEyeSim, P: np.ndarray, half: int, k: int) -> dict[str, float]:
    """Hand and ring areas [px] in a (2 half + 1)^2 window around the projection of P, per side."""
    out = {}
    for side in ("left", "right"):
        u, v = np.round(sim.project(side, P)).astype(int)
        win = sim.render_window(side, int(u) - half, int(v) - half, 2 * half + 1, 2 * half + 1, k)
        out[f"{side}_hand"] = float(coverage(win, "hand").sum())
        out[f"{side}_ring"] = float(coverage(win, "target").sum())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="320x240")
    ap.add_argument("--step-deg", type=float, default=5.0)
    ap.add_argument("--k", type=int, default=4)
    ap.add_argument("--random", type=int, default=100, help="random poses over the joint range")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gap-mm", type=float, default=None, help="override lvs.plant.scene.FOREARM_GAP")
    args = ap.parse_args()
    if args.gap_mm is not None:
        lvs.plant.scene.FOREARM_GAP = args.gap_mm * 1e-3
    g = Geometry().with_overrides([f"resolution={args.resolution}"])
    half = int(math.ceil(0.06 * g.px / 0.25)) // 2 + 4   # ring (47 mm) at 250 mm, with margin
    with HandEyeSim(g) as sim, HandEyeSim(g, draw_arm=False) as ref:
        hand_hidden, ring_by_arm, ring_by_hand, hand_by_ring = [], [], [], []
        points = []
        for j1 in np.arange(20.0, 60.0 + 1e-9, args.step_deg):
            for j2 in np.arange(60.0, 100.0 + 1e-9, args.step_deg):
                points.append(("fit", np.radians([0.0, j1, j2])))
        rng = np.random.default_rng(args.seed)
        while sum(kind == "random" for kind, _ in points) < args.random:
            j = rng.uniform([-0.5, *g.joint_lower[1:]], [0.5, *g.joint_upper[1:]])
            P = forward(j, g.Lu, g.Lf)
            if P[2] - g.G > 0.15:      # in front of the head, where the servo works
                points.append(("random", j))
        for p_mm in SCENARIO_POINTS_MM:
            points.append(("scenario", inverse(np.array(p_mm) * 1e-3, g.Lu, g.Lf)))
        scen, kinds = [], []
        for kind, j in points:
            sim.reset(j)
            P = sim.hand_position()
            a = fixation_angles(g, P)
            # hand alone, with and without arm
            sim.reset(j, a)
            ref.reset(j, a)
            A, B = areas(sim, P, half, args.k), areas(ref, P, half, args.k)
            # at convergence: ring on the hand, with and without arm; ring alone (hand moved away)
            sim.reset(j, a, target=P)
            ref.reset(j, a, target=P)
            C, D = areas(sim, P, half, args.k), areas(ref, P, half, args.k)
            ref.reset(FAR_AWAY_JOINTS, a, target=P)
            F = areas(ref, P, half, args.k)
            row = {}
            for s in ("left", "right"):
                row[s] = dict(hand_hidden_by_arm=1 - A[f"{s}_hand"] / B[f"{s}_hand"],
                              ring_hidden_by_arm=1 - C[f"{s}_ring"] / D[f"{s}_ring"],
                              ring_hidden_by_hand=1 - D[f"{s}_ring"] / F[f"{s}_ring"],
                              hand_hidden_by_ring=1 - D[f"{s}_hand"] / B[f"{s}_hand"])
            for s in ("left", "right"):
                kinds.append(kind)
                hand_hidden.append(row[s]["hand_hidden_by_arm"])
                ring_by_arm.append(row[s]["ring_hidden_by_arm"])
                ring_by_hand.append(row[s]["ring_hidden_by_hand"])
                hand_by_ring.append(row[s]["hand_hidden_by_ring"])
            if kind == "scenario":
                scen.append({"hand_mm": np.round(P * 1e3, 1).tolist(),
                             **{f"{s}_{key}_pct": round(100 * v, 2)
                                for s in row for key, v in row[s].items()}})

        def stats(x):
            x = 100 * np.array(x)
            out = {}
            for kind in ("fit", "random"):
                y = x[np.array(kinds) == kind]
                out[kind] = {"max_pct": round(float(y.max()), 2), "mean_pct": round(float(y.mean()), 2),
                             "images_over_1pct": int((y > 1).sum()), "images": len(y)}
            return out

        print(json.dumps({
            "resolution": args.resolution, "k": args.k, "forearm_gap_mm": lvs.plant.scene.FOREARM_GAP * 1e3,
            "hand_hidden_by_arm": stats(hand_hidden), "ring_hidden_by_arm": stats(ring_by_arm),
            "ring_hidden_by_hand": stats(ring_by_hand), "hand_hidden_by_ring": stats(hand_by_ring),
            "scenario_points": scen}, indent=1))


if __name__ == "__main__":
    main()
