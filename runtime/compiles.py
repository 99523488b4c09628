"""A first run's compiles in the background: the tracker's numba kernels into numba's cache.

On a fresh install nothing is in numba's cache, and building the tracker
(:func:`lvs.vision._compiled.warm_up`) compiles every kernel one after the other, after the
simulator has loaded and its window renderer compiled. :func:`start` instead hands the kernels,
in :data:`GROUPS`, to child processes that compile them into the cache while this process loads
PyBullet and compiles the renderer; :meth:`Background.wait` then waits for them, and the
tracker's ``warm_up`` loads what they wrote. Nothing starts when every kernel is cached (every
run but the first). The tracker is still built, and every kernel loaded, before the loop's first
period: a paced run compiles nothing inside its loop.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["GROUPS", "Background", "start"]

#: The kernels of :data:`lvs.vision._compiled.SIGNATURES` each child compiles: the blob pass
#: (with the kernels it calls) and the ring's pole with the rest, about half the work each.
GROUPS = (("track_blob", "edge_median", "sphere_center", "cone_axis"),
          ("ring_pole", "ring_conics", "ray_profiles", "ring_edges", "robust_conic"))

_CHILD = "import sys; from lvs.vision import _compiled; _compiled.warm_up(sys.argv[1:])"


class Background:
    """The child processes compiling; :meth:`wait` for them (their failure is only a slower
    ``warm_up``, which then compiles itself)."""

    def __init__(self, procs: list) -> None:
        self.procs = procs

    def wait(self) -> None:
        for p in self.procs:
            p.wait()
        self.procs = []


def start(groups=GROUPS) -> Background:
    """Start compiling ``groups`` in child processes unless every kernel is cached already."""
    from lvs.vision import _compiled  # numba imported only by whoever runs the tracker

    if _compiled.cached():
        return Background([])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    return Background([subprocess.Popen([sys.executable, "-c", _CHILD, *group], env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                       for group in groups])
