"""The image-in-the-loop servo: the one loop that owns the clock.

One control period (the plant's ``FRAME_DT``, 1/30 s: the paper's frame rate), each stage
a small block with named ports::

    perception.step(plant)          -> capture (full frames or windows), tracker, noise and
                                       faults (seeded, given to perception at construction),
                                       smoother: raw and smoothed features
                                       (2, 4) = hand, target x (u^L, u^R, v^L, v^R) [px]
    latency line                    -> the features of ``latency_frames`` periods ago
    task.compute_control_law(m)     -> joint velocities u (3,)   (eq 7/8 or eq 14)
    gaze.control(m) + turn.rates(t) -> camera velocities (3,)
    gaze.neck_rate(m)               -> neck velocity (a plant with a neck and a gaze with one)
    rules.judge(...)                -> Verdict: go on, hold, coast, or stop (lvs.servo.stop)
    plant.set_*_velocities; log.append; plant.step_frame()

The plant is anything that implements :class:`lvs.plant.interface.HandEyePlant` (the PyBullet
simulator, the kinematic plant of :mod:`lvs.plant.kinematic`, either paced at wall-clock rate by
:class:`lvs.plant.pacing.Paced`, or a real robot). The loop reads its encoders and cameras;
ground truth (:class:`lvs.plant.interface.GroundTruth`) only to log it for evaluation, when the
plant has it. The stop rules are :class:`lvs.servo.stop.StopRules`; on every stop the joint
velocities are set to zero in the same period, before the plant steps again, and the plant
is stepped one more frame at zero command to measure the arm's speed after the stop.

While a marker is unmeasured and its smoother coasts (a short occlusion, a dropped frame,
a rejected outlier), the arm and cameras keep the last command that measured features gave
(through the joint-limit guard) instead of servoing on extrapolated features: the law on a
prediction that ignores the arm's response is an open loop whose command drifts (measured:
20 mm off the path in 10 frames), while the held command keeps the path's direction and
matches the smoother's constant-velocity prediction. While one marker's track has
restarted on a jump and the other is still coasting (:attr:`lvs.runtime.perception.Percept.hold`,
e.g. after a camera jerk), the arm and cameras hold still and perception is told so
(:meth:`~lvs.runtime.perception.StereoPerception.hold`): the hand-target difference is not
a servo error then.

With ``resume_on_reappear`` a lost marker does not stop the run: the arm and cameras hold
still (zero commands) until the marker is measured again, then the servo resumes; if it
never reappears the run ends at the timeout with ``feature_lost``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lvs.plant.interface import RENDER_CLOCK, GroundTruth, HandEyePlant, NeckPlant, stereo_px
from lvs.servo.stop import (
    SETTLE_FRAMES,
    STOP_REASONS,
    TOL_PX,
    Convergence,
    SettledError,
    StopRules,
    image_error_px,
)
from lvs.servo.task import Measurement, all_finite, joint_limit_guard

if TYPE_CHECKING:  # the perception block (filterpy) is imported by whoever builds the loop
    from lvs.runtime.perception import Perception

__all__ = ["LoopConfig", "LoopOutcome", "ServoLoop", "image_error_px", "STOP_REASONS"]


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
                         self.diverge_px, self.latency_frames, self.resume_on_reappear)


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
    time_s: dict[str, float] = field(default_factory=dict)
    """Wall time of the loop's stages over the run [s]: ``render`` (the plant's drawing),
    ``readout`` (the rest of reading the cameras), ``track``, ``smooth``, ``control`` (law,
    gaze and the stop rules), ``log``, ``physics`` (the plant's step, pacing included);
    ``wall_time_s`` less their sum is the loop's own bookkeeping."""


class ServoLoop:
    """Close the loop on a plant with its cameras; one instance per episode.

    Parameters
    ----------
    plant : lvs.plant.interface.HandEyePlant
        Already at the start (joints, camera angles, target). Ground truth is logged when it
        also implements :class:`lvs.plant.interface.GroundTruth`.
    perception : lvs.runtime.perception.Perception
        Capture, tracker and smoothers, with the episode's noise and faults as its
        corruption (:class:`lvs.runtime.faults.FeatureCorruption`).
    task : lvs.servo.task.ServoTask
    gaze : lvs.servo.gaze.GazeControl, GazeOff or NeckGaze
        A gaze with a ``neck_rate`` (:class:`lvs.servo.gaze.NeckGaze`) needs a plant with a neck
        (:class:`lvs.plant.interface.NeckPlant`); the neck angle is logged whenever the plant has one.
    config : LoopConfig
    log : lvs.runtime.log.RunLogWriter or MemoryLog
    turn : lvs.servo.gaze.CameraTurn, optional
        Pan disturbance no law is told about.
    faults : sequence of fault objects, optional
        Their plant-side ``before_frame(k, plant)`` is called before each period is perceived
        (scene faults need the simulator's scene methods, :mod:`lvs.runtime.faults`); their events
        are collected at the end.
    head_state : callable, optional
        ``() -> (alpha, head, E)`` for the tracker's ring normal; default none (line of sight).
    observer : object, optional
        ``observe(k, plant, percept, frame, events)`` after each period is logged (``frame``:
        the log's fields of the period; ``events``: every event so far, ``[[t_s, text], ...]``),
        e.g. :class:`lvs.studies.video.VideoObserver`; its owner closes it. Nothing is called
        without one.
    """

    def __init__(self, plant: HandEyePlant, perception: Perception, task, gaze, config: LoopConfig,
                 log, turn=None, faults=(), head_state=None, observer=None) -> None:
        self.plant, self.perception, self.task, self.gaze = plant, perception, task, gaze
        self.config, self.log = config, log
        self.turn, self.faults, self.head_state = turn, list(faults), head_state
        self.observer = observer
        self.rules = config.stop_rules()
        self.truth = plant if isinstance(plant, GroundTruth) else None
        self.neck = plant if isinstance(plant, NeckPlant) else None
        self.neck_rate = getattr(gaze, "neck_rate", None)
        if self.neck_rate is not None and self.neck is None:
            raise TypeError(f"{type(gaze).__name__} turns the neck, but the plant "
                            f"{type(plant).__name__} has none (lvs.plant.interface.NeckPlant)")

    def _guard(self, u: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """The task's joint-limit guard on a held command (measured joints)."""
        lo, hi = getattr(self.task, "joint_lower", None), getattr(self.task, "joint_upper", None)
        if lo is None or not np.all(np.isfinite(joints)):
            return u if lo is None else np.zeros(3)
        return joint_limit_guard(u, joints, lo, hi, self.task.dt)[0]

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

    def run(self) -> LoopOutcome:
        """Run until a stop condition; return the outcome (the log holds every period)."""
        plant, cfg, rules = self.plant, self.config, self.rules
        dt = plant.FRAME_DT
        n_max = int(round(cfg.max_time_s / dt))
        delay: deque = deque(maxlen=cfg.latency_frames + 1)
        verdict = None
        u_last = w_last = np.zeros(3)    # the last command computed from measured features
        z_last = 0.0
        n_logged = 0                     # events written to the log so far
        unclocked = 0.0                  # render time of the observer, not of the loop
        clock = time.perf_counter
        spent = dict.fromkeys(("control", "log", "physics"), 0.0)
        seen0, render0 = dict(self.perception.time_s), RENDER_CLOCK["wall_s"]
        wall0 = clock()
        self.task.reset()
        self.gaze.reset()
        rules.reset()
        for fault in self.faults:
            if hasattr(fault, "reset"):
                fault.reset()
        nan3 = np.full(3, np.nan)
        for k in range(n_max + 1):
            t = k * dt
            for fault in self.faults:
                fault.before_frame(k, plant)
            p = self.perception.step(plant, self.head_state() if self.head_state else None)
            t_control = clock()
            raw, smooth = p.raw, p.smooth
            if rules.wait_for(k, t, p.lost):
                self.perception.restart_lost()
                delay.clear()
            delay.append(smooth)
            seen = delay[0]
            alpha = plant.camera_angles()
            m = Measurement(seen[0], seen[1], nan3 if alpha is None else alpha, plant.joint_angles())
            u = self.task.compute_control_law(m)
            w = self.gaze.control(m) + (self.turn.rates(t) if self.turn is not None else 0.0)
            z = self.neck_rate(m) if self.neck_rate is not None else 0.0
            err = image_error_px(smooth, cfg.planar)
            verdict = rules.judge(k, k == n_max, t, p, self.task, err)
            if verdict.hold_perception:
                self.perception.hold()  # nothing moves until the next command
            halt = bool(verdict.stop) or k == n_max
            if verdict.coast and not halt:  # hold the last command measured features gave
                u, w, z = self._guard(u_last, m.joints), w_last, z_last
            if halt or verdict.hold or not (all_finite(u) and all_finite(w)):
                u = np.zeros(3)
                w = np.zeros(3) if halt or verdict.hold else np.where(np.isfinite(w), w, 0.0)
            if halt or verdict.hold or not math.isfinite(z):
                z = 0.0
            if not verdict.coast:
                u_last, w_last, z_last = u, w, z
            plant.set_joint_velocities(u)
            plant.set_camera_velocities(w)
            if self.neck is not None:
                self.neck.set_neck_velocity(z)
            t_log = clock()
            spent["control"] += t_log - t_control
            frame = dict(
                t=t, joints=m.joints, joint_velocity_cmd=u, camera_angles=alpha,
                neck_angle=self.neck.neck_angle() if self.neck is not None else np.nan,
                hand_raw=raw[0], hand_smooth=smooth[0], target_raw=raw[1], target_smooth=smooth[1],
                hand_valid=all_finite(raw[0]) and all_finite(smooth[0]),
                target_valid=all_finite(raw[1]) and all_finite(smooth[1]),
                cameras_moving=bool(any(w.tolist()) or z != 0), marker_state=p.marker_state,
                blob_state=p.blob_state, window_px=p.window_px, predicted_px=p.predicted,
                **self._truth_row())
            n_events = len(rules.events)
            for fault in self.faults:
                n_events += len(fault.events)
                if getattr(fault, "position", None) is not None:  # a sphere in the scene
                    frame[f"{fault.kind}_position"] = fault.position
            self.log.append(**frame)
            if n_events != n_logged:  # events reach the log as they happen (a kill keeps them)
                n_logged = n_events
                self.log.update_extra(events=self._events())
            t_physics = clock()
            spent["log"] += t_physics - t_log
            if self.observer is not None:
                render_before = RENDER_CLOCK["wall_s"]
                self.observer.observe(k, plant, p, frame, self._events())
                observed = clock() - t_physics
                spent["observe"] = spent.get("observe", 0.0) + observed
                unclocked += RENDER_CLOCK["wall_s"] - render_before  # not the loop's render
                t_physics += observed
            if halt:
                break
            plant.step_frame()
            spent["physics"] += clock() - t_physics
        stop, text = verdict.stop or "timeout", verdict.text
        wall = clock() - wall0
        render = RENDER_CLOCK["wall_s"] - render0 - unclocked
        seen = {key: v - seen0[key] for key, v in self.perception.time_s.items()}
        spent = {"render": render, "readout": seen["readout"] - render, "track": seen["track"],
                 "smooth": seen["smooth"], **spent}
        plant.step_frame()  # one frame at zero command: how fast is the arm still moving?
        after = float(np.max(np.abs(plant.joint_velocities())))
        every = self._events()
        events = [tuple(e) for e in every]
        self.log.update_extra(events=every, stop_reason=stop, stop_frame=k, stop_time_s=round(k * dt, 6))
        self.log.flush()
        return LoopOutcome(stop_reason=stop, frames=k + 1, sim_time_s=k * dt, wall_time_s=wall,
                           reason_text=text, events=events, joint_speed_after_stop_rad_s=after,
                           time_s=spent)
