"""Real-time pacing on a fake clock: the schedule, the misses and the overrun, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.interface import GroundTruth, HandEyePlant
from lvs.plant.kinematic import KinematicPlant
from lvs.plant.pacing import Paced
from lvs.runtime.log import MemoryLog
from lvs.runtime.perception import PointPerception
from lvs.servo.gaze import GazeOff
from lvs.servo.laws import LinearVS
from lvs.servo.loop import LoopConfig, ServoLoop
from lvs.servo.task import ServoTask

G = Geometry()
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
DT = 1 / 30


class FakeClock:
    """Wall time that only moves when slept on or when a period does work."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now

    def sleep(self, s):
        assert s >= 0
        self.now += s


class Stalling(KinematicPlant):
    """The kinematic plant whose cameras take ``work_s`` per period and ``stall_s`` once, at
    period ``stall_at`` (a hiccup of the host)."""

    def __init__(self, clock, work_s, stall_at, stall_s, **kw):
        super().__init__(G, **kw)
        self.clock, self.work_s, self.stall_at, self.stall_s, self.k = clock, work_s, stall_at, stall_s, 0

    def capture(self, side, window=None, k=1):
        if side == "left":
            self.clock.now += self.work_s + (self.stall_s if self.k == self.stall_at else 0.0)
            self.k += 1
        return super().capture(side, window, k)


def _run(stall_s):
    clock = FakeClock()
    j0, target = np.radians([0.0, 30.0, 95.0]), forward(np.radians([0.0, 45.0, 75.0]), G.Lu, G.Lf)
    from lvs.plant.kinematic import gaze_angles
    inner = Stalling(clock, 0.004, 20, stall_s, joints=j0, target=target,
                     camera_angles=gaze_angles(G, forward(j0, G.Lu, G.Lf), target))
    plant = Paced(inner, clock=clock, sleep=clock.sleep)
    assert isinstance(plant, HandEyePlant) and isinstance(plant, GroundTruth)
    plant.start()
    t0 = clock.now
    out = ServoLoop(plant, PointPerception(), ServoTask(LinearVS(np.eye(2) * -1e-3, camera=CAM)),
                    GazeOff(), LoopConfig(max_time_s=2.0, tol_px=1e-9), MemoryLog()).run()
    return plant, np.array(plant.step_times) - t0, out


def test_paced_loop_keeps_the_schedule():
    plant, t, out = _run(0.0)
    assert out.frames == 61 and plant.deadline_misses == 0 and plant.worst_overrun_s == 0.0
    # steps 1/30 s apart, the first one period after the start
    assert np.diff(t) == pytest.approx(np.full(len(t) - 1, DT), abs=1e-9)
    assert t[0] == pytest.approx(DT, abs=1e-9)


def test_a_100ms_stall_is_one_miss_and_the_period_is_kept_after_it():
    plant, t, out = _run(0.100)
    assert out.frames == 61
    assert plant.deadline_misses == 1
    # period 20's work: 4 ms + 100 ms stall, after its deadline by 104 - 33.3 ms
    assert plant.worst_overrun_s == pytest.approx(0.104 - DT, abs=1e-9)
    d = np.diff(t)
    assert d[:19] == pytest.approx(np.full(19, DT), abs=1e-9)   # before the stall
    assert d[19] == pytest.approx(0.104, abs=1e-9)              # the late period
    assert d[20:] == pytest.approx(np.full(len(d) - 20, DT), abs=1e-9)  # the period kept


def test_the_schedule_starts_with_a_frozen_collector():
    """Objects alive when the schedule starts are out of the collector's later full passes
    (a 50-65 ms generation-2 pass was a deadline miss in every 10 s paced run)."""
    import gc

    gc.unfreeze()
    clock = FakeClock()
    paced = Paced(KinematicPlant(G, CAM, joints=np.radians([0.0, 40.0, 80.0])), clock=clock,
                  sleep=clock.sleep)
    assert gc.get_freeze_count() == 0
    paced.step_frame()
    frozen = gc.get_freeze_count()
    assert frozen > 1000  # this process's modules and plant, at least
    paced.step_frame()
    assert gc.get_freeze_count() == frozen  # once, when the schedule starts
    gc.unfreeze()
