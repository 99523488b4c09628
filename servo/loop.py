"""The image-in-the-loop servo: the one loop that owns the clock.

One control period (30 Hz, the paper's frame rate), each stage a small block::

    perception.step(sim)            -> readout (full frames or windows), tracker, noise and
                                       faults (seeded), smoother: raw and smoothed features
                                       (2, 4) = hand, target x (u^L, u^R, v^L, v^R) [px]
    latency line                    -> the features of ``latency_frames`` periods ago
    task.compute_control_law(m)     -> joint velocities u (3,)   (eq 7/8 or eq 14)
    gaze.control(m) + turn.rates(t) -> camera velocities (3,)
    sim.set_*_velocities; log.append; sim.step_frame()  (8 physics steps at 240 Hz)

The loop reads the simulator's ground truth only to log it for evaluation. It stops on
the first of: ``converged`` (measured image error, :func:`image_error_px`, below
``tol_px`` in this frame and on average over the last ``hold_frames`` frames: with the
cameras turning, the tracker's error swings by ~+-0.015 px as the markers cross the
pixel grid, so that every one of 10 frames below 0.02 px is a coin flip),
``feature_lost`` (a marker lost beyond what the
smoother coasts), ``diverged``, ``joint_limit``, ``timeout``; on every stop the joint
velocities are set to zero in the same period, before the simulator steps again, and the
plant is stepped one more frame at zero command to measure the arm's speed after the stop.

While a marker is unmeasured and its smoother coasts (a short occlusion, a dropped frame,
a rejected outlier), the arm and cameras keep the last command that measured features gave
(through the joint-limit guard) instead of servoing on extrapolated features: the law on a
prediction that ignores the arm's response is an open loop whose command drifts (measured:
20 mm off the path in 10 frames), while the held command keeps the path's direction and
matches the smoother's constant-velocity prediction. While one marker's track has
restarted on a jump and the other is still coasting (:attr:`calibration.perception.Percept.hold`,
e.g. after a camera jerk), the arm and cameras hold still and the smoothers predict no
motion (:meth:`StereoPerception.freeze`): the hand-target difference is not a servo error then.

With ``resume_on_reappear`` a lost marker does not stop the run: the arm and cameras hold
still (zero commands) until the marker is measured again, then the servo resumes; if it
never reappears the run ends at the timeout with ``feature_lost``.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from calibration.log import RunLogWriter
from plant.sim import RENDER_CLOCK

if TYPE_CHECKING:  # the perception block (filterpy) is imported by whoever builds the loop
    from calibration.perception import StereoPerception

__all__ = ["LoopConfig", "ServoLoop", "image_error_px", "STOP_REASONS"]

STOP_REASONS = ("converged", "timeout", "feature_lost", "diverged", "joint_limit")


def image_error_px(I_px: np.ndarray, planar: bool = False) -> float:
    """Hand-target image error in the coordinates the servo drives to zero [px].

    ``max(|du^L|, |du^R|)`` and, unless planar, ``|(dv^L + dv^R)/2|``, with ``d = I_hand -
    I_target``: the pixel counterparts of gamma, theta and delta of eq (8). The vertical
    disparity ``dv^L - dv^R`` is not servoed by any 3-DOF law, and in the planar case (arm
    in its level plane, the paper's experiments) neither is the tilt row.

    Parameters
    ----------
    I_px : ndarray, shape (..., 2, 4)
        Rows hand and target, columns (u^L, u^R, v^L, v^R). NaN in, NaN out.
    planar : bool
    """
    d = np.asarray(I_px[..., 0, :] - I_px[..., 1, :], dtype=float)
    e = np.abs(d[..., :2])
    if not planar:
        e = np.concatenate([e, np.abs(0.5 * (d[..., 2:3] + d[..., 3:4]))], axis=-1)
    return np.max(e, axis=-1) if e.ndim > 1 else float(np.max(e))


@dataclass
class LoopConfig:
    """Clock and stop rules of :class:`ServoLoop`.

    Attributes
    ----------
    max_time_s : float
        Timeout [s] of simulated time.
    tol_px : float
        Convergence threshold on :func:`image_error_px` of the smoothed features [px].
    hold_frames : int
        Periods over which the mean error must be below ``tol_px`` (the current one too).
    latency_frames : int
        The law sees the features of this many periods ago.
    noise_px : float
        Standard deviation of Gaussian noise added to every raw feature [px].
    diverge_px : float
        ``diverged`` when the measured error exceeds both this and 3x its first value.
    seed : int
        Seed of the loop's random source (noise, faults).
    planar : bool
        The arm stays in its level plane (see :func:`image_error_px`); set from the
        scenario by :func:`servo.episode.run_episode`.
    resume_on_reappear : bool
        A marker lost beyond coasting holds the arm still instead of stopping the run, and
        the servo resumes when it is measured again (default False: stop).
    """

    max_time_s: float = 20.0
    tol_px: float = 0.02
    hold_frames: int = 10
    latency_frames: int = 0
    noise_px: float = 0.0
    diverge_px: float = 60.0
    seed: int = 0
    planar: bool = True
    resume_on_reappear: bool = False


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
    gaze and the stop rules), ``log``, ``physics``; ``wall_time_s`` less their sum is the
    loop's own bookkeeping."""


class ServoLoop:
    """Close the loop on the simulator with images; one instance per episode.

    Parameters
    ----------
    sim : plant.sim.HandEyeSim
        Already reset to the start (joints, camera angles, target).
    perception : calibration.perception.StereoPerception
        Readout, tracker and smoothers; the loop installs its noise and faults as the
        perception's corruption hook.
    task : servo.task.ServoTask
    gaze : servo.gaze.GazeControl or GazeOff
    config : LoopConfig
    log : calibration.log.RunLogWriter
    turn : servo.gaze.CameraTurn, optional
        Pan disturbance no law is told about.
    faults : sequence of fault objects, optional
        Each has ``before_frame(k, sim)`` and ``corrupt(k, raw, rng) -> raw`` (see
        :mod:`servo.faults`).
    head_state : callable, optional
        ``() -> (alpha, head, E)`` for the tracker's ring normal; default none (line of sight).
    observer : object, optional
        ``observe(k, sim, percept, frame, events)`` after each period is logged (``frame``: the
        log's fields of the period; ``events``: every event so far, ``[[t_s, text], ...]``),
        e.g. :class:`servo.video.VideoObserver`; its owner closes it. Nothing is called
        without one.
    """

    def __init__(self, sim, perception: StereoPerception, task, gaze, config: LoopConfig,
                 log: RunLogWriter, turn=None, faults=(), head_state=None, observer=None) -> None:
        self.sim, self.perception, self.task, self.gaze = sim, perception, task, gaze
        self.config, self.log = config, log
        self.turn, self.faults, self.head_state = turn, list(faults), head_state
        self.observer = observer
        self.rng = np.random.default_rng(config.seed)
        perception.corrupt = self._corrupt

    def _corrupt(self, k: int, raw: np.ndarray) -> np.ndarray:
        """Feature noise and feature faults, seeded by the loop's random source."""
        if self.config.noise_px > 0:
            raw = raw + self.rng.normal(0.0, self.config.noise_px, raw.shape)
        for fault in self.faults:
            raw = fault.corrupt(k, raw, self.rng)
        return raw

    def _guard(self, u: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """The task's joint-limit guard on a held command (measured joints)."""
        from servo.task import joint_limit_guard

        lo, hi = getattr(self.task, "joint_lower", None), getattr(self.task, "joint_upper", None)
        if lo is None or not np.all(np.isfinite(joints)):
            return u if lo is None else np.zeros(3)
        return joint_limit_guard(u, joints, lo, hi, self.task.dt)[0]

    def _events(self, loop_events: list) -> list[list]:
        """The loop's and the faults' events so far, ``[[t_s, text], ...]`` in time order."""
        every = list(loop_events)
        for fault in self.faults:
            every.extend(fault.events)
        return [[t_s, what] for t_s, what in sorted(every, key=lambda e: e[0])]

    def _truth_px(self, P: np.ndarray) -> np.ndarray:
        (uL, vL), (uR, vR) = self.sim.project("left", P), self.sim.project("right", P)
        return np.array([uL, uR, vL, vR])

    def run(self) -> LoopOutcome:
        """Run until a stop condition; return the outcome (the log holds every period)."""
        from servo.task import Measurement

        sim, cfg = self.sim, self.config
        dt = sim.FRAME_DT
        n_max = int(round(cfg.max_time_s / dt))
        delay: deque = deque(maxlen=cfg.latency_frames + 1)
        recent: deque = deque(maxlen=cfg.hold_frames)  # measured errors of the last frames
        first_err = None
        stop, text = "timeout", ""
        fill_until = cfg.latency_frames  # the delay line holds real features from this frame on
        waiting = ""                     # loss message while holding for the marker to reappear
        holding = False                  # holding on inconsistent estimates (Percept.hold)
        events: list[tuple[float, str]] = []
        u_last = w_last = np.zeros(3)    # the last command computed from measured features
        n_logged = 0                     # events written to the log so far
        unclocked = 0.0                  # render time of the observer, not of the loop
        clock = time.perf_counter
        spent = dict.fromkeys(("control", "log", "physics"), 0.0)
        seen0, render0 = dict(self.perception.time_s), RENDER_CLOCK["wall_s"]
        wall0 = clock()
        self.task.reset()
        self.gaze.reset()
        for fault in self.faults:
            if hasattr(fault, "reset"):
                fault.reset()
        for k in range(n_max + 1):
            t = k * dt
            for fault in self.faults:
                fault.before_frame(k, sim)
            p = self.perception.step(sim, self.head_state() if self.head_state else None)
            t_control = clock()
            raw, smooth, lost = p.raw, p.smooth, p.lost
            if lost and cfg.resume_on_reappear:
                if not waiting:
                    events.append((round(t, 6), f"loop: {lost}; holding still until it reappears"))
                waiting = lost
                self.perception.restart_lost()
                delay.clear()
            elif waiting:
                events.append((round(t, 6), "loop: marker measured again; resuming"))
                waiting, fill_until = "", k + cfg.latency_frames
                recent.clear()  # convergence is judged on frames after the resumption
            delay.append(smooth)
            seen = delay[0]
            m = Measurement(seen[0], seen[1], sim.camera_angles(), sim.joint_angles())
            u = self.task.compute_control_law(m)
            w = self.gaze.control(m) + (self.turn.rates(t) if self.turn is not None else 0.0)
            err = image_error_px(smooth, cfg.planar)
            if first_err is None and np.isfinite(err):
                first_err = err
            hold = coast = False
            if lost and not cfg.resume_on_reappear:
                stop, text = "feature_lost", lost
            elif waiting:
                hold = True
                stop, text = ("feature_lost", f"{waiting} (never measured again)") if k == n_max \
                    else ("timeout", "")
            elif p.hold:
                hold = True
                if not holding:
                    events.append((round(t, 6), f"loop: {p.hold}"))
            elif p.coasting:
                coast = True
            elif not self.task.valid and k >= fill_until:
                stop, text = "feature_lost", self.task.reason
            elif not self.task.valid:
                hold = True  # the latency line is still filling after a (re)start
            elif "joint_limit" in self.task.flags:
                stop, text = "joint_limit", "a joint reached its limit"
            elif first_err is not None and err > max(cfg.diverge_px, 3 * first_err):
                stop, text = "diverged", f"image error grew to {err:.1f} px"
            else:
                recent.append(err)
                held = len(recent) == cfg.hold_frames and float(np.mean(recent)) < cfg.tol_px
                stop = "converged" if held and err < cfg.tol_px else "timeout"
            holding = hold and bool(p.hold)
            if holding:
                self.perception.freeze()  # nothing moves until the next command
            halt = stop != "timeout" or k == n_max
            if coast and not halt:  # hold the last command measured features gave
                u, w = self._guard(u_last, m.joints), w_last
            if halt or hold or not (np.isfinite(u).all() and np.isfinite(w).all()):
                u = np.zeros(3)
                w = np.zeros(3) if halt or hold else np.where(np.isfinite(w), w, 0.0)
            if not coast:
                u_last, w_last = u, w
            sim.set_joint_velocities(u)
            sim.set_camera_velocities(w)
            t_log = clock()
            spent["control"] += t_log - t_control
            valid = np.isfinite(raw).all(axis=1) & np.isfinite(smooth).all(axis=1)  # hand, target
            hand, target = sim.hand_position(), sim.target_position()
            frame = dict(
                t=t, joints=m.joints, joint_velocity_cmd=u, camera_angles=m.camera_angles,
                hand_raw=raw[0], hand_smooth=smooth[0], target_raw=raw[1], target_smooth=smooth[1],
                hand_valid=bool(valid[0]), target_valid=bool(valid[1]),
                cameras_moving=bool(np.any(w != 0)),
                truth_joints=sim.joint_angles(), truth_camera_angles=sim.camera_angles(),
                truth_hand=hand, truth_target=target,
                truth_hand_px=self._truth_px(hand), truth_target_px=self._truth_px(target),
                marker_state=p.marker_state, blob_state=p.blob_state, window_px=p.window_px,
                predicted_px=p.predicted)
            n_events = len(events)
            for fault in self.faults:
                n_events += len(fault.events)
                if getattr(fault, "position", None) is not None:  # a sphere in the scene
                    frame[f"{fault.kind}_position"] = fault.position
            self.log.append(**frame)
            if n_events != n_logged:  # events reach the log as they happen (a kill keeps them)
                n_logged = n_events
                self.log.update_extra(events=self._events(events))
            t_physics = clock()
            spent["log"] += t_physics - t_log
            if self.observer is not None:
                render_before = RENDER_CLOCK["wall_s"]
                self.observer.observe(k, sim, p, frame, self._events(events))
                observed = clock() - t_physics
                spent["observe"] = spent.get("observe", 0.0) + observed
                unclocked += RENDER_CLOCK["wall_s"] - render_before  # not the loop's render
                t_physics += observed
            if halt:
                break
            sim.step_frame()
            spent["physics"] += clock() - t_physics
        wall = clock() - wall0
        render = RENDER_CLOCK["wall_s"] - render0 - unclocked
        seen = {key: v - seen0[key] for key, v in self.perception.time_s.items()}
        spent = {"render": render, "readout": seen["readout"] - render, "track": seen["track"],
                 "smooth": seen["smooth"], **spent}
        sim.step_frame()  # one frame at zero command: how fast is the arm still moving?
        after = float(np.max(np.abs(sim.joint_velocities())))
        every = self._events(events)
        events = [tuple(e) for e in every]
        self.log.update_extra(events=every, stop_reason=stop,
                              stop_frame=k, stop_time_s=round(k * dt, 6))
        self.log.flush()
        return LoopOutcome(stop_reason=stop, frames=k + 1, sim_time_s=k * dt, wall_time_s=wall,
                           reason_text=text, events=events, joint_speed_after_stop_rad_s=after,
                           time_s=spent)
