"""Which convergence test agrees with the truth under feature noise? Measured on full runs.

    PYTHONPATH=. python benchmarks/convergence.py [--episodes 40] [--seed 0] [--vary pair,law,noise]
                                                  [--out /tmp/lvs-convergence] [--workers 2]

Runs the episodes of an ``lvs sweep`` (same parameters, episode i from ``(seed, i)``) with
convergence switched off, so that each runs to its timeout and logs every period, then
replays each candidate test over the logged features, frame by frame, as the loop would
have: the frame where it first fires is where the loop would have stopped, and the logged
ground truth there is the true 3-D error it would have stopped at (the loop is causal and
zeroes the command in the stopping period). Prints, per test: episodes converged, among
episodes whose true error at the stop (or at the timeout) is <= 1 mm the share converged,
among those > 5 mm the number converged, and the median time to converge. The logs are kept
in ``--out`` (``ep<i>/run.npz``), so a rerun with ``--replay`` only replays.
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np


def _record(i: int, seed: int, vary: list[str], max_time_s: float, out: str) -> str:
    """Episode i of the sweep with convergence off; its log is written to out/ep<i>/run.npz."""
    from lvs.model.geometry import Geometry
    from lvs.servo.episode import EpisodeSpec, run_episode
    from lvs.servo.gaze import CameraTurn
    from lvs.servo.laws import parse_miscalibration
    from lvs.servo.loop import LoopConfig
    from lvs.studies.sweep import episode_params

    g = Geometry()
    p = episode_params(i, seed, vary, g)
    spec = EpisodeSpec(geometry=g, scenario=p["scenario"], law=p["law"],
                       miscalibration=parse_miscalibration(p["miscalibrate"]),
                       camera_turn=CameraTurn.parse(p["camera_turn"]) if p["camera_turn"] else None,
                       loop=LoopConfig(max_time_s=max_time_s, noise_px=p["noise_px"], seed=p["seed"],
                                       convergence=Never()))  # the whole run is logged
    d = Path(out) / f"ep{i}"
    m = run_episode(spec, d).metrics
    (d / "info.json").write_text(json.dumps({"noise_px": p["noise_px"], "law": p["law"],
                                             "planar": p["scenario"].planar,
                                             "stop_reason": m["stop_reason"]}))
    return str(d)


class Never:
    """A convergence criterion that never holds."""

    def reset(self) -> None:
        pass

    def update(self, err_px, percept=None) -> bool:
        return False


class OldTest:
    """The rule before: smoothed error < tol now and on average over the last 10 frames."""

    def __init__(self, planar: bool, tol_px: float = 0.02, frames: int = 10) -> None:
        from collections import deque
        self.planar, self.tol, self.recent = planar, tol_px, deque(maxlen=frames)

    def update(self, err_px, percept) -> bool:
        from lvs.servo.stop import image_error_px
        err = image_error_px(percept.smooth, self.planar)
        self.recent.append(err)
        return len(self.recent) == self.recent.maxlen and np.mean(self.recent) < self.tol and err < self.tol


class _Percept:
    def __init__(self, raw, smooth) -> None:
        self.raw, self.smooth = raw, smooth


def replay(run_dir: Path, make_test) -> tuple[int | None, float, float]:
    """(stop frame or None, true error there or at the end [mm], its time [s])."""
    from lvs.runtime.log import load_log

    log = load_log(str(run_dir / "run.npz"))
    info = json.loads((run_dir / "info.json").read_text())
    test = make_test(info["planar"])
    raw = np.stack([log.hand_raw, log.target_raw], axis=1)
    smooth = np.stack([log.hand_smooth, log.target_smooth], axis=1)
    truth = np.linalg.norm(log.truth_hand - log.truth_target, axis=1) * 1e3
    for k in range(len(log.t)):
        if not (np.isfinite(raw[k]).all() and np.isfinite(smooth[k]).all()):
            continue  # the loop does not feed coasted frames to the test
        if test.update(None, _Percept(raw[k], smooth[k])):
            return k, float(truth[k]), float(log.t[k])
    return None, float(truth[-1]), float(log.t[-1])


def main() -> None:
    from lvs.servo.stop import SettledError

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vary", default="pair,law,noise")
    ap.add_argument("--max-time", type=float, default=20.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="/tmp/lvs-convergence")
    ap.add_argument("--replay", action="store_true", help="only replay the logs already in --out")
    args = ap.parse_args()
    out = Path(args.out)
    vary = args.vary.split(",")
    if not args.replay:
        out.mkdir(parents=True, exist_ok=True)
        todo = [i for i in range(args.episodes) if not (out / f"ep{i}" / "info.json").exists()]
        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
            for f in [pool.submit(_record, i, args.seed, vary, args.max_time, str(out)) for i in todo]:
                f.result()
    runs = [out / f"ep{i}" for i in range(args.episodes)]
    tests = {"old 0.02 px, 10 frames": lambda planar: OldTest(planar)}
    for n in (10, 30, 60):
        for z in (2.0, 3.0):
            tests[f"settled {n} frames, z={z:g}"] = \
                lambda planar, n=n, z=z: SettledError(0.02, frames=n, z=z, planar=planar)
    report = {}
    for name, make in tests.items():
        res = [replay(r, make) for r in runs]
        conv = [k is not None for k, _, _ in res]
        err = np.array([e for _, e, _ in res])
        le1, gt5 = err <= 1.0, err > 5.0
        t = [tt for (k, _, tt) in res if k is not None]
        report[name] = {
            "converged": f"{sum(conv)}/{len(res)}",
            "converged_if_true_le_1mm": f"{int(np.sum(np.array(conv) & le1))}/{int(le1.sum())}",
            "converged_if_true_gt_5mm": f"{int(np.sum(np.array(conv) & gt5))}/{int(gt5.sum())}",
            "true_error_mm_median": round(float(np.median(err)), 4),
            "true_error_mm_max_converged": round(float(max((e for c, e in zip(conv, err, strict=True) if c),
                                                           default=math.nan)), 4),
            "time_to_converge_s_median": round(float(np.median(t)), 3) if t else None}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
