"""Behaviour under each fault type: a few image-in-the-loop episodes, one table.

Each row is one ``region-back`` episode at 320x240 (L-VS, model map, supersampled windows)
with one fault at t = 1 s, against the clean run: how it stopped, the final 3-D error, the
largest joint command, the arm's speed one frame after the stop, and how far the hand path
bends away from the clean run's (:func:`lvs.servo.metrics.path_deviation_mm`). Run::

    PYTHONPATH=. python benchmarks/faults.py [--max-time 8] [--resolution 320x240]
"""

from __future__ import annotations

import argparse

from lvs.model.geometry import Geometry
from lvs.runtime.faults import parse_faults
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.metrics import path_deviation_mm
from lvs.servo.scenarios import SCENARIOS

FAULTS = [
    [], ["occlusion:marker=hand,start=1,frames=1"], ["occlusion:marker=hand,start=1,frames=5"],
    ["occlusion:marker=target,start=1,frames=5"], ["drop:start=1,frames=1"], ["drop:start=1,frames=5"],
    ["outlier:start=1,px=10"], ["outlier:start=1,px=50"], ["outlier:start=1,px=50,marker=target"],
    ["jerk:start=1,deg=2"], ["jerk:start=1,deg=-10"], ["jerk:start=1,deg=5,eye=left"],
    ["distractor:start=0.5"],
    ["occlusion:marker=hand,start=1,frames=15"], ["occlusion:marker=hand,start=1,frames=30"],
    ["drop:start=1,frames=15"], ["occluder:start=1"], ["occluder:start=1,marker=target"],
    ["distractor:start=0.5,offset_mm=0"],
    ["occlusion:marker=hand,start=1,frames=20", "resume"], ["occluder:start=1,frames=20", "resume"],
]


def run(specs: list[str], g: Geometry, max_time: float):
    resume = "resume" in specs
    faults = parse_faults([s for s in specs if s != "resume"])
    spec = EpisodeSpec(geometry=g, scenario=SCENARIOS["region-back"](g), faults=faults,
                       loop=LoopConfig(max_time_s=max_time, resume_on_reappear=resume))
    return run_episode(spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-time", type=float, default=8.0)
    ap.add_argument("--resolution", default="320x240")
    a = ap.parse_args()
    g = Geometry().with_overrides([f"resolution={a.resolution}"])
    clean = None
    print("| faults | stop_reason | t_stop s | final_error_mm | max abs u rad/s "
          "| speed 1 frame after stop rad/s | path deviation from clean mm | NaN command |")
    print("|---|---|---|---|---|---|---|---|")
    for specs in FAULTS:
        ep = run(specs, g, a.max_time)
        m = ep.metrics
        if clean is None:
            clean = ep
        dev = path_deviation_mm(ep.log.truth_hand, clean.log.truth_hand)
        print(f"| {' + '.join(specs) or 'none'} | {m['stop_reason']} | {m['sim_time_s']:.2f} | "
              f"{m['final_error_mm']:.2f} | {m['max_abs_joint_velocity_rad_s']:.3f} | "
              f"{m['joint_speed_after_stop_rad_s']:.1e} | {dev:.2f} | {not m['command_finite']} |",
              flush=True)


if __name__ == "__main__":
    main()
