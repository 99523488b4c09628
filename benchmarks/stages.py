"""Where a servo period goes: paper-1's first 3 s at 320x240 (the episode of ``lvs bench``).

    PYTHONPATH=. python benchmarks/stages.py windows 1     # plain windows, k = 1
    PYTHONPATH=. python benchmarks/stages.py windows 4     # the default supersampled windows
    PYTHONPATH=. python benchmarks/stages.py full 1        # TinyRenderer's full frames
    PYTHONPATH=. python benchmarks/stages.py windows 1 profile   # and a cProfile by own time

Prints, for two runs after a warm-up one (which loads or compiles the compiled code): the real-time
factor, the wall time per period of each stage (``time_ms_per_frame``) and the period [ms].
The host's speed drifts: compare two trees by running them alternately in one sitting.
"""

from __future__ import annotations

import cProfile
import pstats
import sys

from plant.geometry import Geometry
from servo.episode import EpisodeSpec, run_episode
from servo.loop import LoopConfig
from servo.scenarios import SCENARIOS


def main(argv: list[str]) -> None:
    render, k = argv[0], int(argv[1])
    g = Geometry(resolution=(320, 240))
    spec = EpisodeSpec(geometry=g, scenario=SCENARIOS["paper-1"](g), render=render, supersample=k,
                       loop=LoopConfig(max_time_s=3.0))
    run_episode(spec)
    for _ in range(2):
        m = run_episode(spec).metrics
        stages = {name: round(ms, 3) for name, ms in m["time_ms_per_frame"].items()}
        print(m["realtime_factor"], stages, round(1e3 * m["wall_time_s"] / m["steps"], 3))
    if len(argv) > 2:
        pr = cProfile.Profile()
        pr.enable()
        run_episode(spec)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(60)


if __name__ == "__main__":
    main(sys.argv[1:] or ["windows", "1"])
