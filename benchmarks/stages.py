"""Where a servo period goes: paper-1's first 3 s at 320x240 (the episode of ``lvs bench``).

    PYTHONPATH=. python benchmarks/stages.py windows 1     # plain windows, k = 1
    PYTHONPATH=. python benchmarks/stages.py windows 4     # the default supersampled windows
    PYTHONPATH=. python benchmarks/stages.py full 1        # TinyRenderer's full frames
    PYTHONPATH=. python benchmarks/stages.py windows 1 profile   # and a cProfile by own time
    PYTHONPATH=. python benchmarks/stages.py windows 1 after-tiny

Prints, for two runs after a warm-up one (which loads or compiles the compiled code): the real-time
factor, the wall time per period of each stage (``time_ms_per_frame``), the period and the
non-render stages' sum (``track`` + ``smooth`` + ``control`` + ``log`` + ``physics``) [ms].
The host's speed drifts: compare two trees by running them alternately in one sitting.

``after-tiny`` draws a TinyRenderer pair of full frames before each period and throws it away
(its time lands in ``render``, and ``readout`` goes negative by as much): the same loop and the
same windows, but every stage runs after TinyRenderer as it does with full frames. It measures
what TinyRenderer's 7 ms leave behind (caches to refill) rather than what the full-frame path
does itself.
"""

from __future__ import annotations

import cProfile
import pstats
import sys
from dataclasses import dataclass

from lvs.model.geometry import Geometry
from lvs.runtime.faults import Fault
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS

NON_RENDER = ("track", "smooth", "control", "log", "physics")


@dataclass
class TinyPairFirst(Fault):
    """Not a fault: a TinyRenderer full-frame pair drawn before each period, unused."""

    def before_frame(self, k: int, sim) -> None:
        sim.render("left")
        sim.render("right")


def main(argv: list[str]) -> None:
    render, k = argv[0], int(argv[1])
    extra = argv[2] if len(argv) > 2 else ""
    g = Geometry(resolution=(320, 240))
    spec = EpisodeSpec(geometry=g, scenario=SCENARIOS["paper-1"](g), render=render, supersample=k,
                       loop=LoopConfig(max_time_s=3.0),
                       faults=[TinyPairFirst(0.0)] if extra == "after-tiny" else [])
    run_episode(spec)
    for _ in range(2):
        m = run_episode(spec).metrics
        stages = {name: round(ms, 3) for name, ms in m["time_ms_per_frame"].items()}
        rest = sum(m["time_ms_per_frame"][name] for name in NON_RENDER)
        print(m["realtime_factor"], stages, round(1e3 * m["wall_time_s"] / m["steps"], 3), round(rest, 3))
    if extra == "profile":
        pr = cProfile.Profile()
        pr.enable()
        run_episode(spec)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(60)


if __name__ == "__main__":
    main(sys.argv[1:] or ["windows", "1"])
