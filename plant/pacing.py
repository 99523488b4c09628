"""Real-time pacing: any plant, stepped at wall-clock rate, with its deadline misses counted.

A real robot's period is the wall clock's: the loop must capture, decide and command
within ``FRAME_DT`` and then wait for the next period. :class:`Paced` wraps any
:class:`lvs.plant.interface.HandEyePlant` so that :meth:`Paced.step_frame` returns at the next
deadline of a fixed schedule ``t_k = t_0 + k FRAME_DT`` (wall time; ``t_0`` is the first
call): it sleeps for what is left of the period, then steps the plant.

A period whose work ends after its deadline is a *miss*: it is counted, its overrun (how
late it is) goes into :attr:`Paced.worst_overrun_s`, the plant steps at once, and the
schedule restarts from that moment (``t_0`` moves by the overrun): one late period costs one
miss and the loop keeps its period afterwards, instead of rushing through the periods the
stall swallowed. Everything else is passed through to the wrapped plant.

Python's cyclic garbage collector is the other stall: a full (generation 2) pass scans every
object the process holds, and can take longer than a period (docs/decisions.md, Plant). When
the schedule starts, :class:`Paced` collects once and freezes what exists then
(:func:`gc.freeze`: the modules, the simulator, the compiled code), so that later passes scan
only what the loop itself allocates.

The clock and the sleep are injectable (default :func:`time.perf_counter` and
:func:`time.sleep`), so that a test can stall the loop on a fake clock and check the
schedule exactly.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable

__all__ = ["Paced"]


class Paced:
    """``plant`` stepped at wall-clock rate (module docstring).

    Parameters
    ----------
    plant : lvs.plant.interface.HandEyePlant
    clock : callable
        ``() -> float`` wall time [s], monotonic.
    sleep : callable
        ``(seconds) -> None``.

    Attributes
    ----------
    deadline_misses : int
        Periods that ended after their deadline.
    worst_overrun_s : float
        Largest lateness of a period past its deadline [s] (0 without misses).
    step_times : list of float
        Wall time at which each step of the plant began (the schedule, for inspection).
    """

    def __init__(self, plant, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.plant, self._clock, self._sleep = plant, clock, sleep
        self.deadline_misses = 0
        self.worst_overrun_s = 0.0
        self.step_times: list[float] = []
        self._deadline: float | None = None

    def __getattr__(self, name: str):
        return getattr(self.plant, name)

    @property
    def FRAME_DT(self) -> float:  # noqa: N802 (the protocol's name)
        return self.plant.FRAME_DT

    @property
    def time(self) -> float:
        return self.plant.time

    @property
    def image_size(self) -> tuple[int, int]:
        return self.plant.image_size

    def start(self) -> None:
        """Start the schedule now (otherwise the first :meth:`step_frame` starts it, so
        the first period's work is not timed)."""
        _quiet_collector()
        self._deadline = self._clock() + self.plant.FRAME_DT

    def step_frame(self) -> None:
        """Wait for this period's deadline (or count a miss), then step the plant."""
        if self._deadline is None:
            _quiet_collector()
        now = self._clock()
        if self._deadline is None:
            self._deadline = now
        elif now > self._deadline:
            self.deadline_misses += 1
            self.worst_overrun_s = max(self.worst_overrun_s, now - self._deadline)
            self._deadline = now  # restart the schedule: keep the period from here on
        else:
            self._sleep(self._deadline - now)
        self.step_times.append(self._clock())
        self._deadline += self.plant.FRAME_DT
        self.plant.step_frame()


def _quiet_collector() -> None:
    """Collect once, then freeze every object alive now out of the collector's later passes
    (module docstring)."""
    gc.collect()
    gc.freeze()
