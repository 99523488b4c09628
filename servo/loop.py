"""The servo loop: the one loop that runs the periods, one control period as a diagram.

One period (the plant's ``FRAME_DT``; the loop's time ``t`` is the plant's clock ``plant.time``
since the run began), each stage a small block with named ports::

    perception.step(plant)         -> Percept: raw and smoothed features, shape (2, 4) =
                                      (hand, target) x (u^L, u^R, v^L, v^R) [px], and its state
                                      (lost, coasting, hold); noise, faults and the head state
                                      are perception's own inputs
    latency line                   -> the smoothed features of ``latency_frames`` periods ago,
                                      with the encoders: a Measurement
    task.compute_control_law(m)    -> TaskResult: joint velocities u (3,) [rad/s] (eq 7/8 or 14)
    gaze.control(m) + turn.rates(t) -> camera velocities w (3,) [rad/s]; gaze.neck_rate(m) the
                                      neck's [rad/s] (a plant with a neck and a gaze with one)
    supervisor.decide(...)         -> Command: the stop rules' verdict (servo.stop) turned into
                                      what is sent, and whether the run halts
    plant.set_*_velocities(cmd); log.append(...); plant.step_frame()

The plant is anything that implements :class:`lvs.plant.interface.HandEyePlant` (the PyBullet
simulator, the kinematic plant, either paced at wall-clock rate by
:class:`lvs.plant.pacing.Paced`, or a real robot). The loop reads its encoders and cameras;
ground truth (:class:`lvs.plant.interface.GroundTruth`) only to log it for evaluation, when the
plant has it. On every stop the commands are zero in the same period, before the plant steps
again, and the plant is stepped one more frame at zero command to measure the arm's speed
after the stop.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lvs.plant.interface import RENDER_CLOCK, GroundTruth, HandEyePlant, NeckPlant, stereo_px
from lvs.servo.stop import (
    SETTLE_FRAMES,
    TOL_PX,
    Convergence,
    SettledError,
    StopRules,
    Verdict,
)
from lvs.servo.task import Measurement, ServoTask, TaskResult, all_finite

if TYPE_CHECKING:  # the perception block (filterpy) is imported by whoever builds the loop
    from lvs.runtime.perception import Percept, Perception

__all__ = ["LoopConfig", "LoopOutcome", "ServoLoop", "Supervisor", "Command"]

#: The camera angles of a plant without camera encoders, in the law's Measurement.
_NAN3 = np.full(3, np.nan)
_NAN3.flags.writeable = False


@dataclass
class LoopConfig:
    """Clock and stop rules of :class:`ServoLoop`.

    Attributes
    ----------
    max_time_s : float
        Timeout [s] of plant time.
    tol_px : float
        Convergence threshold on the settled image error without noise [px] (of the default
        criterion :class:`lvs.servo.stop.SettledError`, which widens it by the features' noise).
    hold_frames : int
        Periods of the window over which the error must have settled (60 = 2 s).
    latency_frames : int
        The law sees the features of this many periods ago.
    noise_px : float
        Standard deviation of Gaussian noise added to every raw feature [px] (applied by the
        perception's corruption, :class:`lvs.runtime.faults.FeatureCorruption`).
    diverge_px : float
        ``diverged`` when the measured error exceeds both this and 3x its first value.
    seed : int
        Seed of the episode's random source (noise, faults).
    planar : bool
        The arm stays in its level plane (see :func:`image_error_px`); set from the
        scenario by :func:`lvs.servo.episode.run_episode`.
    resume_on_reappear : bool
        A marker lost beyond coasting holds the arm still instead of stopping the run, and
        the servo resumes when it is measured again (default False: stop).
    convergence : Convergence, optional
        The convergence criterion; default ``SettledError(tol_px, hold_frames, planar=planar)``.
    """

    max_time_s: float = 20.0
    tol_px: float = TOL_PX
    hold_frames: int = SETTLE_FRAMES
    latency_frames: int = 0
    noise_px: float = 0.0
    diverge_px: float = 60.0
    seed: int = 0
    planar: bool = True
    resume_on_reappear: bool = False
    convergence: Convergence | None = None

    def stop_rules(self) -> StopRules:
        """The :class:`lvs.servo.stop.StopRules` of this configuration."""
        return StopRules(self.convergence or SettledError(self.tol_px, self.hold_frames, planar=self.planar),
                         self.diverge_px, self.latency_frames, self.resume_on_reappear, self.planar)


#: The attributes of a batch's convergence criterion kept in each episode's outcome.
_CONVERGENCE_STATE = ("settled_px", "tolerance_px", "frame_tolerance_px")


@dataclass
class LoopOutcome:
    """What :meth:`ServoLoop.run` returns besides the log: how and when it stopped."""

    stop_reason: str
    frames: int
    sim_time_s: float
    wall_time_s: float
    reason_text: str = ""
    events: list[tuple[float, str]] = field(default_factory=list)
    joint_speed_after_stop_rad_s: float = 0.0
    convergence: dict[str, float] = field(default_factory=dict)
    """A batch's episode: the convergence criterion's attributes at its stop (e.g.
    :class:`lvs.servo.stop.SettledError`'s ``settled_px``, ``tolerance_px``)."""
    time_s: dict[str, float] = field(default_factory=dict)
    """Wall time of the loop's stages over the run [s]: ``render`` (inside ``plant.capture``),
    ``readout`` (the rest of reading the cameras), ``track``, ``smooth``, ``control`` (latency
    line, law, gaze and supervisor), ``log``, ``physics`` (the plant's step, pacing included),
    and ``observe`` with an observer; ``wall_time_s`` less their sum is the loop's own
    bookkeeping."""


@dataclass(frozen=True)
class Command:
    """What one period sends to the plant, and why.

    Attributes
    ----------
    u : ndarray, shape (3,)
        Joint velocities [rad/s].
    w : ndarray, shape (3,)
        Camera velocities (pan left, pan right, tilt) [rad/s].
    z : float
        Neck velocity [rad/s].
    verdict : Verdict
        The stop rules' decision for the period.
    halt : bool
        The run ends after this period (a stop, or the clock's last period).
    """

    u: np.ndarray
    w: np.ndarray
    z: float
    verdict: Verdict
    halt: bool


class Supervisor:
    """The stop rules' verdict and the period's commands in, what is sent out.

    - a stop (or the clock's last period) or a hold: zero commands;
    - a coasting marker: the last command that measured features gave, through the task's
      joint-limit guard at the measured joints (the law on a prediction that ignores the
      arm's response is an open loop whose command drifts, while the held command keeps the
      path's direction and matches the smoother's constant-velocity prediction);
    - otherwise the commands as computed, any non-finite one zeroed.

    Parameters
    ----------
    rules : lvs.servo.stop.StopRules
    guard : callable
        ``guard(u, joints) -> u`` for a held command (:meth:`lvs.servo.task.ServoTask.guard`).
    """

    def __init__(self, rules: StopRules, guard) -> None:
        self.rules, self.guard = rules, guard
        self.reset()

    def reset(self, batch: int | None = None) -> None:
        """Start of a run (``batch``: of B episodes): the rules' state, and no command measured
        yet."""
        self.rules.reset() if batch is None else self.rules.reset(batch)
        self.batch = batch
        self._held = ((np.zeros(3), np.zeros(3), 0.0) if batch is None
                      else (np.zeros((batch, 3)), np.zeros((batch, 3)), np.zeros(batch)))

    def keep(self, rows) -> None:
        """Keep only the episodes ``rows`` of a batch."""
        self.rules.keep(rows)
        self._held = tuple(h[rows] for h in self._held)

    def decide(self, k: int, last: bool, t: float, p: Percept, result: TaskResult, m: Measurement,
               w: np.ndarray, z: float) -> Command:
        """The command of period ``k`` (``last``: the clock's final period); of a batch, every
        field with the leading axis (:meth:`_decide_batch`)."""
        if self.batch is not None:
            return self._decide_batch(k, last, t, p, result, m, w, z)
        v = self.rules.judge(k, last, t, p, result)
        halt, u = bool(v.stop) or last, result.u
        if v.coast and not halt:  # hold the last command measured features gave
            u, w, z = self.guard(self._held[0], m.joints), self._held[1], self._held[2]
        if halt or v.hold or not (all_finite(u) and all_finite(w)):
            u = np.zeros(3)
            w = np.zeros(3) if halt or v.hold else np.where(np.isfinite(w), w, 0.0)
        if halt or v.hold or not math.isfinite(z):
            z = 0.0
        if not v.coast:
            self._held = (u, w, z)
        return Command(u, w, z, v, halt)

    def _decide_batch(self, k, last, t, p, result, m, w, z) -> Command:
        """:meth:`decide` row by row, the same rules: ``halt`` (B,) bool, u and w (B, 3), z (B,)."""
        v = self.rules.judge(k, last, t, p, result)
        halt, u = (v.stop != "") | last, result.u
        w, z = np.broadcast_to(w, u.shape), np.broadcast_to(np.asarray(z, dtype=float), halt.shape)
        coast = v.coast & ~halt
        if coast.any():
            c = coast[:, None]
            u = np.where(c, self.guard(self._held[0], m.joints), u)
            w, z = np.where(c, self._held[1], w), np.where(coast, self._held[2], z)
        still = halt | v.hold
        bad = still | ~(np.isfinite(u).all(-1) & np.isfinite(w).all(-1))
        u = np.where(bad[:, None], 0.0, u)
        w = np.where(still[:, None], 0.0, np.where(bad[:, None] & ~np.isfinite(w), 0.0, w))
        z = np.where(still | ~np.isfinite(z), 0.0, z)
        keep = ~v.coast
        self._held = tuple(np.where(keep.reshape((-1,) + (1,) * (h.ndim - 1)), x, h)
                           for x, h in zip((u, w, z), self._held, strict=True))
        return Command(u, w, z, v, halt)


class Stopwatch:
    """Wall time per named stage [s], accumulated over a run: ``with watch("log"): ...``."""

    def __init__(self) -> None:
        self.s: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, stage: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.s[stage] = self.s.get(stage, 0.0) + time.perf_counter() - t0


class ServoLoop:
    """Close the loop on a plant with its cameras; one instance per episode.

    Parameters
    ----------
    plant : lvs.plant.interface.HandEyePlant
        Already at the start (joints, camera angles, target). Ground truth is logged when it
        also implements :class:`lvs.plant.interface.GroundTruth`.
    perception : lvs.runtime.perception.Perception
        Capture, tracker and smoothers, with the episode's noise, faults and head state.
    task : lvs.servo.task.ServoTask
    gaze : lvs.servo.gaze.GazeControl, GazeOff or NeckGaze
        A gaze with a ``neck_rate`` (:class:`lvs.servo.gaze.NeckGaze`) needs a plant with a
        neck (:class:`lvs.plant.interface.NeckPlant`); the neck angle is logged whenever the
        plant has one.
    config : LoopConfig
    log : lvs.runtime.log.RunLogWriter or lvs.runtime.log.MemoryLog
    turn : lvs.servo.gaze.CameraTurn, optional
        Pan disturbance no law is told about.
    faults : sequence of fault objects, optional
        Their plant-side ``before_frame(k, plant)`` is called before each period is perceived
        (scene faults need the simulator's scene, :mod:`lvs.runtime.faults`); their events
        are collected with the stop rules'.
    observer : object, optional
        ``observe(k, plant, percept, frame, events)`` after each period is logged (``frame``:
        the log's fields of the period; ``events``: every event so far, ``[[t_s, text], ...]``),
        e.g. :class:`lvs.studies.video.VideoObserver`; its owner closes it.
    """

    def __init__(self, plant: HandEyePlant, perception: Perception, task: ServoTask, gaze,
                 config: LoopConfig, log, turn=None, faults=(), observer=None) -> None:
        self.plant, self.perception, self.task, self.gaze = plant, perception, task, gaze
        self.config, self.log, self.turn, self.faults = config, log, turn, list(faults)
        self.observer = observer
        self.rules = config.stop_rules()
        self.supervisor = Supervisor(self.rules, task.guard)
        self.truth = plant if isinstance(plant, GroundTruth) else None
        self.neck = plant if isinstance(plant, NeckPlant) else None
        self.neck_rate = getattr(gaze, "neck_rate", None)
        if self.neck_rate is not None and self.neck is None:
            raise TypeError(f"{type(gaze).__name__} turns the neck, but the plant "
                            f"{type(plant).__name__} has none (lvs.plant.interface.NeckPlant)")

    def run(self) -> LoopOutcome | list[LoopOutcome]:
        """Run until a stop condition; return the outcome (the log holds every period).

        A batched plant (``plant.batch`` = B, :class:`lvs.plant.kinematic.KinematicPlant`) runs
        B episodes through the same periods, every signal with a leading axis: each episode
        stops on its own rules, is then dropped from the batch (frozen: its rows are no longer
        computed, its log ends there) and the run returns one outcome per episode.
        """
        plant, watch, dt = self.plant, Stopwatch(), self.plant.FRAME_DT
        n_max = int(round(self.config.max_time_s / dt))
        delay: deque = deque(maxlen=self.config.latency_frames + 1)
        self._reset()
        seen0, render0, wall0 = dict(self.perception.time_s), RENDER_CLOCK["wall_s"], time.perf_counter()
        t0 = plant.time  # the loop's clock is the plant's (its periods' timestamps)
        for k in range(n_max + 1):
            t = plant.time - t0
            for fault in self.faults:
                fault.before_frame(k, plant)
            p = self.perception.step(plant)
            with watch("control"):
                if self.rules.wait_for(k, t, p.lost):
                    self.perception.restart_lost()
                    delay.clear()
                delay.append(p.smooth)
                m = self._measurement(delay[0])
                result = self.task.compute_control_law(m)
                w = self.gaze.control(m) + (self.turn.rates(t) if self.turn is not None else 0.0)
                z = self.neck_rate(m) if self.neck_rate is not None else 0.0
                cmd = self.supervisor.decide(k, k == n_max, t, p, result, m, w, z)
                self._send(cmd)
            with watch("log"):
                frame = self._log(t, m, p, cmd)
            if self.observer is not None:
                self._observe(k, p, frame, watch)
            if np.all(cmd.halt):
                break
            with watch("physics"):
                plant.step_frame()
            if self.batch is not None and cmd.halt.any():  # these rows stepped at zero command
                self._retire(k, cmd.verdict, cmd.halt, delay)
        if self.batch is not None:
            return self._finish_batch(k, cmd.verdict, watch, wall0)
        return self._finish(k, cmd.verdict, watch, seen0, render0, wall0)

    def _retire(self, k: int, verdict: Verdict, halt: np.ndarray, delay: deque) -> None:
        """Drop the batch's episodes that stopped in period ``k`` (stepped once more at zero
        command: their speed after the stop); the others go on."""
        speed = np.abs(self.plant.joint_velocities()[halt]).max(axis=-1).tolist()
        ids = self._ids[halt].tolist()
        stops, texts = verdict.stop[halt].tolist(), verdict.text[halt].tolist()
        dt = self.plant.FRAME_DT
        crit = self.rules.convergence
        state = {name: getattr(crit, name)[halt].tolist() for name in _CONVERGENCE_STATE
                 if isinstance(getattr(crit, name, None), np.ndarray)}
        for r, (i, stop, text, after) in enumerate(zip(ids, stops, texts, speed, strict=True)):
            stop = stop or "timeout"
            events = [tuple(e) for e in sorted(self.rules.events[i], key=lambda e: e[0])]
            self._outcomes[i] = LoopOutcome(stop_reason=stop, frames=k + 1, sim_time_s=k * dt,
                                            wall_time_s=0.0, reason_text=text, events=events,
                                            joint_speed_after_stop_rad_s=after,
                                            convergence={n: v[r] for n, v in state.items()})
            self.log.update_extra(row=i, events=[list(e) for e in events], stop_reason=stop,
                                  stop_frame=k, stop_time_s=round(k * dt, 6))
        rows = ~halt
        self._ids = self._ids[rows]
        for block in (self.plant, self.supervisor, self.task.law, self.perception, self.turn):
            if hasattr(block, "keep"):
                block.keep(rows)
        for i, d in enumerate(delay):
            delay[i] = d[rows]

    def _finish_batch(self, k: int, verdict: Verdict, watch: Stopwatch, wall0: float) -> list[LoopOutcome]:
        """Close a batch: the episodes still running stopped in period ``k``; every outcome
        carries the batch's wall time and stage times."""
        self.plant.step_frame()
        self._retire(k, verdict, np.ones(len(self._ids), dtype=bool), deque())
        wall = time.perf_counter() - wall0
        for out in self._outcomes:
            out.wall_time_s, out.time_s = wall, dict(watch.s)
        self.log.flush()
        return self._outcomes

    def _reset(self) -> None:
        self.batch = getattr(self.plant, "batch", None)
        if self.batch is not None:
            if self.faults or self.observer is not None:
                raise ValueError("ServoLoop: faults and observers are for one episode, not a batch")
            self._ids = np.arange(self.batch)  # the episodes the batch's rows are
            self._outcomes: list = [None] * self.batch
        self.task.reset()
        self.gaze.reset()
        self.supervisor.reset(self.batch)
        for fault in self.faults:
            if hasattr(fault, "reset"):
                fault.reset()
        self._n_logged = 0       # events written to the log so far
        self._unclocked = 0.0    # render time of the observer, not of the loop

    def _measurement(self, seen: np.ndarray) -> Measurement:
        """The law's input: features (2, 4) [px] from the latency line, and the encoders."""
        alpha = self.plant.camera_angles()
        if self.batch is not None:
            return Measurement(seen[:, 0], seen[:, 1], np.full((len(seen), 3), np.nan) if alpha is None
                               else alpha, self.plant.joint_angles())
        return Measurement(seen[0], seen[1], _NAN3 if alpha is None else alpha, self.plant.joint_angles())

    def _send(self, cmd: Command) -> None:
        self.plant.set_joint_velocities(cmd.u)
        self.plant.set_camera_velocities(cmd.w)
        if self.neck is not None:
            self.neck.set_neck_velocity(cmd.z)

    def _events(self) -> list[list]:
        """The stop rules' and the faults' events so far, ``[[t_s, text], ...]`` in time order."""
        every = list(self.rules.events)
        for fault in self.faults:
            every.extend(fault.events)
        return [[t_s, what] for t_s, what in sorted(every, key=lambda e: e[0])]

    def _truth_row(self) -> dict:
        """The ground-truth fields of the log (none without ground truth: NaN in the log)."""
        g = self.truth
        if g is None:
            return {}
        hand, target = g.hand_position(), g.target_position()
        return dict(truth_joints=g.true_joint_angles(), truth_camera_angles=g.true_camera_angles(),
                    truth_hand=hand, truth_target=target, truth_hand_px=stereo_px(g, hand),
                    truth_target_px=stereo_px(g, target))

    def _log_batch(self, t: float, m: Measurement, p: Percept, cmd: Command) -> dict:
        """Append the period of a batch to the log, one row per running episode (``row``)."""
        raw, smooth = p.raw, p.smooth
        hand_ok, target_ok = (np.isfinite(raw[:, i]).all(-1) & np.isfinite(smooth[:, i]).all(-1)
                              for i in (0, 1))
        frame = dict(t=t, joints=m.joints, joint_velocity_cmd=cmd.u, camera_angles=m.camera_angles,
                     neck_angle=self.neck.neck_angle() if self.neck is not None else np.nan,
                     hand_raw=raw[:, 0], hand_smooth=smooth[:, 0], target_raw=raw[:, 1],
                     target_smooth=smooth[:, 1], hand_valid=hand_ok, target_valid=target_ok,
                     cameras_moving=(cmd.w != 0).any(-1) | (cmd.z != 0), **self._truth_row())
        self.log.append(row=self._ids, **frame)
        return frame

    def _log(self, t: float, m: Measurement, p: Percept, cmd: Command) -> dict:
        """Append the period to the log; events reach it as they happen (a kill keeps them)."""
        if self.batch is not None:
            return self._log_batch(t, m, p, cmd)
        raw, smooth = p.raw, p.smooth
        frame = dict(
            t=t, joints=m.joints, joint_velocity_cmd=cmd.u,
            camera_angles=None if m.camera_angles is _NAN3 else m.camera_angles,  # no encoders: none
            neck_angle=self.neck.neck_angle() if self.neck is not None else np.nan,
            hand_raw=raw[0], hand_smooth=smooth[0], target_raw=raw[1], target_smooth=smooth[1],
            hand_valid=all_finite(raw[0]) and all_finite(smooth[0]),
            target_valid=all_finite(raw[1]) and all_finite(smooth[1]),
            cameras_moving=bool(any(cmd.w.tolist()) or cmd.z != 0), marker_state=p.marker_state,
            blob_state=p.blob_state, window_px=p.window_px, predicted_px=p.predicted, **self._truth_row())
        n_events = len(self.rules.events)
        for fault in self.faults:
            n_events += len(fault.events)
            if getattr(fault, "position", None) is not None:  # a sphere in the scene
                frame[f"{fault.kind}_position"] = fault.position
        self.log.append(**frame)
        if n_events != self._n_logged:
            self._n_logged = n_events
            self.log.update_extra(events=self._events())
        return frame

    def _observe(self, k: int, p: Percept, frame: dict, watch: Stopwatch) -> None:
        render_before = RENDER_CLOCK["wall_s"]
        with watch("observe"):
            self.observer.observe(k, self.plant, p, frame, self._events())
        self._unclocked += RENDER_CLOCK["wall_s"] - render_before  # the observer's, not the loop's

    def _finish(self, k: int, verdict: Verdict, watch: Stopwatch, seen0: dict, render0: float,
                wall0: float) -> LoopOutcome:
        """Close the run: the stage times, one frame at zero command (how fast is the arm still
        moving?), the stop in the log."""
        dt, wall = self.plant.FRAME_DT, time.perf_counter() - wall0
        render = RENDER_CLOCK["wall_s"] - render0 - self._unclocked
        seen = {key: v - seen0[key] for key, v in self.perception.time_s.items()}
        render = seen.get("capture", render)  # the time inside plant.capture, for any plant
        spent = {"render": render, "readout": seen["readout"] - render, "track": seen["track"],
                 "smooth": seen["smooth"], "control": 0.0, "log": 0.0, "physics": 0.0, **watch.s}
        self.plant.step_frame()
        after = float(np.max(np.abs(self.plant.joint_velocities())))
        stop, every = verdict.stop or "timeout", self._events()
        self.log.update_extra(events=every, stop_reason=stop, stop_frame=k, stop_time_s=round(k * dt, 6))
        self.log.flush()
        return LoopOutcome(stop_reason=stop, frames=k + 1, sim_time_s=k * dt, wall_time_s=wall,
                           reason_text=verdict.text, events=[tuple(e) for e in every],
                           joint_speed_after_stop_rad_s=after, time_s=spent)
