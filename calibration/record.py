"""Exploration motions with the images in the loop: the data ``lvs calibrate`` learns from.

The arm visits waypoints that cover a joint region (default the paper's fitting region,
j0 = 0, 20 <= j1 <= 60 deg, 60 <= j2 <= 100 deg) under joint-velocity control, from
:func:`start_pose` (the arm at the first waypoint, the cameras on the region's centre); every
period of the plant the same eyes as the servo's (:class:`lvs.runtime.perception.StereoPerception`)
track the hand, and the frame is logged: joints, commands, camera angles, raw and
smoothed hand features, and apart from them the simulator's ground truth.

Cameras ``fixed`` look at the region's centre throughout. ``saccade`` re-points them to a
new fixation near the region's centre every ``segment`` waypoints while the arm holds
still (``cameras_moving`` is True in those frames), which the differential calibration
needs no camera angle for.

A motion that stalls (a plant with stiction) or times out ends the recording with
:class:`RecordStopped`, naming the waypoint; the frames recorded before stay in the log.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lvs.calibration.maps import PAPER_REGION
from lvs.model.binocular import angles_from_binocular, binocular_from_point
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.imaging import Imaging
from lvs.model.kinematics import forward
from lvs.model.markers import Markers
from lvs.plant.imaging import imaged
from lvs.plant.interface import GroundTruth, HandEyePlant, capabilities_of, check_interface, stereo_px
from lvs.plant.sim import HandEyeSim
from lvs.runtime.log import RunLogWriter
from lvs.runtime.perception import (
    PointPerception,
    StereoPerception,
    readout_for,
    tracker_for,
)
from lvs.runtime.readout import WINDOW_FACTOR, Windows

__all__ = ["waypoints", "RecordSpec", "RecordStopped", "record", "start_pose", "MOTIONS", "parse_region"]

MOTIONS = ("grid", "random", "sweep")


def parse_region(text: str) -> np.ndarray:
    """``"j0=-20:20,j1=20:60,j2=60:100"`` [deg] -> (3, 2) array [rad]; unnamed joints keep
    the paper's range (j0 held at 0)."""
    region = PAPER_REGION.copy()
    for part in text.split(","):
        name, sep, rng = part.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            i = ("j0", "j1", "j2").index(name.strip())
            a, b = float(lo), float(hi)
        except ValueError:
            raise ValueError(f"--region {text!r}: expected JOINT=LO:HI in degrees, for example "
                             "j0=-20:20,j1=20:60,j2=60:100") from None
        if not (sep and sep2 and math.isfinite(a) and math.isfinite(b) and a <= b):
            raise ValueError(f"--region {part!r}: need LO <= HI, finite, e.g. j1=20:60")
        region[i] = np.radians([a, b])
    return region


def waypoints(motion: str, n: int, region: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Joint waypoints (n, 3) [rad] covering ``region`` (3, 2) [rad].

    ``grid``: raster sweeps from edge to edge along each moving joint in turn, over a
    regular grid of the others, every other sweep backwards (about n points, two per
    sweep: ``m`` sweep lines per joint with ``2 d m^(d-1) ~ n`` for ``d`` moving joints);
    it covers the region uniformly and moves each joint on its own, which is what the
    differential fit's cell-wise forward maps need. ``random``: n uniform samples;
    ``sweep``: n points of a Lissajous curve through the region.
    """
    lo, hi = region[:, 0], region[:, 1]
    used = [int(i) for i in np.flatnonzero(hi > lo)]
    if motion == "grid":
        d = max(len(used), 1)
        per = max(2, int(round((n / (2 * d)) ** (1.0 / max(d - 1, 1)))))
        grid = {i: np.linspace(lo[i], hi[i], per) for i in used}
        out = []
        for a in used:
            others = [i for i in used if i != a]
            combos = (np.stack(np.meshgrid(*[grid[i] for i in others], indexing="ij"), axis=-1)
                      .reshape(-1, len(others)) if others else np.zeros((max(per, 1), 0)))
            for r, combo in enumerate(combos):
                for end in ((lo[a], hi[a]) if r % 2 == 0 else (hi[a], lo[a])):
                    p = lo.copy()
                    p[others] = combo
                    p[a] = end
                    out.append(p)
        return np.array(out) if out else lo[None].copy()
    if motion == "random":
        return lo + (hi - lo) * rng.random((n, 3))
    if motion == "sweep":
        s = np.linspace(0.0, 1.0, n)
        phase = np.array([0.0, 0.0, 0.5])
        freq = np.array([2.0, 3.0, 5.0])
        return lo + (hi - lo) * 0.5 * (1 - np.cos(2 * np.pi * (freq * s[:, None] + phase)))
    raise ValueError(f"--motion {motion}: choose from {', '.join(MOTIONS)}")


@dataclass
class RecordSpec:
    """Everything ``lvs record`` chooses.

    Attributes
    ----------
    geometry : Geometry
    motion : {"grid", "random", "sweep"}
    samples : int
        Number of waypoints.
    region : ndarray, shape (3, 2)
        Joint ranges [rad]; default the paper's fitting region
        (:data:`lvs.calibration.maps.PAPER_REGION`).
    cameras : {"fixed", "saccade"}
    log_camera_angles : bool
        Whether the camera encoders' readings are logged (else NaN).
    segment : int
        Waypoints between two saccades.
    speed : float
        Largest joint speed of the exploration [rad/s].
    readout : FullFrames or Windows
    readout_given : bool
        ``readout`` was asked for (``--render``, ``--supersample``): a plant whose cameras cannot
        read that way refuses it.
    seed : int
    camera : CameraParameters, optional
        The intrinsics the vision believes (``--camera CAM.json``); default the simulated camera's.
    markers : lvs.model.markers.Markers, optional
        What the tracker looks for (``--markers``); default the plant's own, else the simulator's.
    imaging : lvs.model.imaging.Imaging, optional
        The imaging model of every capture (``--imaging``, the imaging keys of ``--set``), as
        :class:`lvs.servo.episode.EpisodeSpec`'s; default ideal. Needs a simulated camera.
    background : str, optional
        A backdrop at infinity behind the scene (``--background``): an image file or ``"texture"``.
    waypoint_timeout_s : float
        Plant time one motion may take before the recording stops [s].
    stall_s : float
        The recording stops when the joints (or, for a saccade, the cameras) have moved less
        than ``stall_deg`` in this much plant time short of their goal [s] (a plant with stiction
        that never reaches a waypoint).
    stall_deg : float
        See ``stall_s`` [deg].
    """

    geometry: Geometry
    motion: str = "grid"
    samples: int = 44
    region: np.ndarray = field(default_factory=lambda: PAPER_REGION.copy())
    cameras: str = "fixed"
    log_camera_angles: bool = True
    segment: int = 8
    speed: float = 0.8
    readout: object = None
    readout_given: bool = False
    seed: int = 0
    camera: CameraParameters | None = None
    markers: Markers | None = None
    imaging: Imaging | None = None
    background: str | None = None
    waypoint_timeout_s: float = 10.0
    stall_s: float = 1.0
    stall_deg: float = 0.05

    def __post_init__(self) -> None:
        if self.region is None:
            self.region = PAPER_REGION.copy()


class RecordStopped(RuntimeError):
    """A motion of the plan did not finish (stalled or timed out); the frames recorded so far
    are in the log. ``frames``: how many."""

    def __init__(self, message: str, frames: int) -> None:
        super().__init__(message)
        self.frames = frames


def _fixation(g: Geometry, P: np.ndarray) -> np.ndarray:
    """Camera angles fixating P, the pans cut at their limits (a saccade's goal beyond them
    would never be reached)."""
    alpha = angles_from_binocular(binocular_from_point(P, g.head, g.E))
    alpha[:2] = np.clip(alpha[:2], -g.pan_limit, g.pan_limit)
    return alpha


def start_pose(spec: RecordSpec) -> tuple[np.ndarray, np.ndarray]:
    """Where a recording starts: ``(joints, camera_angles)`` [rad], (3,) each: the arm at the
    plan's first waypoint and both cameras fixating the hand at the region's centre joints.
    ``lvs record --plant`` builds its plant there; a plant given to :func:`record` must be there."""
    g = spec.geometry
    wps = waypoints(spec.motion, spec.samples, spec.region, np.random.default_rng(spec.seed))
    return wps[0].copy(), _fixation(g, forward(spec.region.mean(axis=1), g.Lu, g.Lf))


def record(spec: RecordSpec, out: str, progress: Callable[[float], None] | None = None,
           plant: HandEyePlant | None = None, observer=None) -> int:
    """Drive the exploration and write the run log ``out``; return the frames written.

    The log is rewritten atomically about once a second, so an interrupted recording
    keeps what it had recorded up to then.

    Parameters
    ----------
    spec : RecordSpec
    out : str
        Run log path.
    progress : callable, optional
        Called with the fraction of the plan done.
    plant : lvs.plant.interface.HandEyePlant, optional
        The hand-eye system at :func:`start_pose` (the arm at the first waypoint, the cameras
        on the region's centre); default a :class:`lvs.plant.sim.HandEyeSim` of
        ``spec.geometry`` put there. Ground truth is logged when it implements
        :class:`lvs.plant.interface.GroundTruth`. Its period is the log's clock.
    observer : object, optional
        ``observe(k, plant, percept, frame, events)`` after each period is logged, as the servo
        loop's (e.g. :class:`lvs.runtime.bag.BagObserver`); its ``start(meta)``, when it has
        one, gets the log's metadata first, and its ``close()`` runs at the end.

    Raises
    ------
    RecordStopped
        A motion stalled or took longer than ``spec.waypoint_timeout_s``: the message names the
        waypoint; the log holds every frame recorded before.
    """
    g = spec.geometry
    rng = np.random.default_rng(spec.seed)
    wps = waypoints(spec.motion, spec.samples, spec.region, rng)
    camera = spec.camera or CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    centre_j = spec.region.mean(axis=1)
    centre = forward(centre_j, g.Lu, g.Lf)
    extra = {"motion": spec.motion, "samples": spec.samples, "cameras": spec.cameras,
             "region_deg": np.degrees(spec.region).round(6).tolist(), "segment": spec.segment,
             "speed_rad_s": spec.speed, "camera_angles_logged": spec.log_camera_angles,
             "imaging": None if spec.imaging is None else spec.imaging.describe(),
             "background": spec.background}

    def head_state():  # the period's camera angles (read below, and logged) refine the ring's centre
        return (alpha, g.head, g.E) if spec.log_camera_angles and alpha is not None else None

    stopped = ""
    with contextlib.ExitStack() as stack:
        if plant is None:
            plant = stack.enter_context(HandEyeSim(g, seed=spec.seed))
            plant.reset(wps[0], camera_angles=_fixation(g, centre), target=None)
        if spec.imaging is not None or spec.background is not None:
            from lvs.vision.synthetic import backdrop
            plant = imaged(plant, spec.imaging, spec.seed,
                           None if spec.background is None else backdrop(spec.background, spec.seed))
        check_interface(plant, g.resolution, option="--set resolution=")
        dt = plant.FRAME_DT
        markers = spec.markers or getattr(plant, "markers", None)
        if capabilities_of(plant).images:
            eyes = StereoPerception(readout_for(plant, spec.readout or Windows(), spec.readout_given),
                                    tracker_for(camera, markers, WINDOW_FACTOR),
                                    markers=("hand",), head_state=head_state, period_s=dt)
        else:
            eyes = PointPerception(markers=("hand",))
        log = stack.enter_context(RunLogWriter(out, kind="record", geometry=g, camera=camera,
                                               seed=spec.seed, extra=extra))
        truth = plant if isinstance(plant, GroundTruth) else None
        if observer is not None:
            stack.callback(observer.close)
            if hasattr(observer, "start"):
                observer.start(log.meta)
        plan = _plan(spec, wps, g, centre, rng)
        k, t0 = 0, plant.time  # the log's clock is the plant's
        n_stall = max(2, int(round(spec.stall_s / dt)))
        for i, (kind, goal) in enumerate(plan):
            starting = True  # the first period of a new motion (from rest)
            k_start, recent = k, []
            while True:
                j = plant.joint_angles()
                alpha = plant.camera_angles()
                if kind == "arm":
                    u = np.clip(10.0 * (goal - j), -spec.speed, spec.speed)
                    w = np.zeros(3)
                    done = np.max(np.abs(goal - j)) < math.radians(0.3)
                    recent.append(j)
                else:
                    u = np.zeros(3)
                    w = np.clip(6.0 * (goal - alpha), -2.0, 2.0)
                    done = np.max(np.abs(goal - alpha)) < math.radians(0.05)
                    recent.append(alpha)
                stopped = "" if done else _stalled(recent, n_stall, spec, (k - k_start) * dt)
                if done or stopped:
                    u, w = np.zeros(3), np.zeros(3)
                p = eyes.step(plant)
                if starting:  # the command jumps from rest now: the next windows must allow for it
                    eyes.expect_motion()
                    starting = False
                plant.set_joint_velocities(u)
                plant.set_camera_velocities(w)
                hand = truth.hand_position() if truth is not None else None
                frame = dict(
                    t=plant.time - t0, joints=j, joint_velocity_cmd=u,
                    camera_angles=alpha if spec.log_camera_angles else None,
                    hand_raw=p.raw[0], hand_smooth=p.smooth[0],
                    hand_valid=bool(np.all(np.isfinite(p.raw[0])) and np.all(np.isfinite(p.smooth[0]))),
                    target_raw=np.full(4, np.nan), target_smooth=np.full(4, np.nan), target_valid=False,
                    cameras_moving=bool(np.any(w != 0)),
                    **({} if truth is None else dict(
                        truth_joints=truth.true_joint_angles(),
                        truth_camera_angles=truth.true_camera_angles(), truth_hand=hand,
                        truth_hand_px=stereo_px(truth, hand))))
                log.append(**frame)
                if observer is not None:
                    observer.observe(k, plant, p, frame, [])
                plant.step_frame()
                k += 1
                if done or stopped:
                    break
            if stopped:
                what = "waypoint" if kind == "arm" else "saccade"
                n_wp = sum(1 for kd, _ in plan[:i + 1] if kd == "arm")
                stopped = (f"{what} {n_wp if kind == 'arm' else i + 1} of {len(wps)} "
                           f"({np.degrees(goal).round(1).tolist()} deg) {stopped}; kept the {k} frames "
                           "recorded before")
                log.update_extra(stopped=stopped)
                break
            if progress is not None:
                progress((i + 1) / len(plan))
    if stopped:
        raise RecordStopped(stopped, k)
    return k


def _stalled(recent: list, n: int, spec: RecordSpec, elapsed_s: float) -> str:
    """Why the motion under way is given up ("" while it goes on): the angles moved less than
    ``spec.stall_deg`` over the last ``n`` periods, or it took ``spec.waypoint_timeout_s``."""
    if elapsed_s >= spec.waypoint_timeout_s:
        return f"not reached within {spec.waypoint_timeout_s:g} s of plant time"
    if len(recent) > n:
        window = np.array(recent[-n - 1:])
        moved = float(np.degrees(np.max(np.abs(window - window[-1]))))
        if moved < spec.stall_deg:
            return (f"stalled: the joints moved {moved:.3f} deg in the last {spec.stall_s:g} s, short "
                    "of it (stiction?)")
    return ""


def _plan(spec: RecordSpec, wps: np.ndarray, g: Geometry, centre: np.ndarray,
          rng: np.random.Generator) -> list[tuple[str, np.ndarray]]:
    """The sequence of ("arm", joints) and ("cameras", angles) goals."""
    plan: list[tuple[str, np.ndarray]] = []
    for i, wp in enumerate(wps):
        if spec.cameras == "saccade" and i > 0 and i % spec.segment == 0:
            offset = rng.uniform(-0.04, 0.04, 3)  # fixation within ~40 mm of the centre
            plan.append(("cameras", _fixation(g, centre + offset)))
        plan.append(("arm", wp))
    return plan


def progress_bar(label: str, stream=sys.stderr) -> Callable[[float], None]:
    """A one-line text progress bar on stderr: ``label [#####.....]  50%``; on a stream that is
    no terminal (a log file), a line at each quarter instead of a bar redrawn by ``\\r``."""
    shown = [-1]

    def show(fraction: float) -> None:
        if not (getattr(stream, "isatty", None) and stream.isatty()):
            quarter = int(4 * min(fraction, 1.0))
            if quarter > shown[0]:
                shown[0] = quarter
                stream.write(f"{label}: {25 * quarter}%\n")
                stream.flush()
            return
        n = int(round(30 * fraction))
        stream.write(f"\r{label} [{'#' * n}{'.' * (30 - n)}] {100 * fraction:3.0f}%")
        if fraction >= 1:
            stream.write("\n")
        stream.flush()
    return show
