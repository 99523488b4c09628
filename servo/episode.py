"""One servo episode end to end: build the blocks from a spec, run the loop, measure.

:class:`EpisodeSpec` is every choice of ``lvs servo`` as typed fields (SI inside); the
strategy names of the command line become objects here, once, never inside the loop.
:func:`run_episode` builds the plant (the PyBullet simulator unless one is given: any
:class:`lvs.plant.interface.HandEyePlant`), readout, tracker, smoother, task and gaze, runs
:class:`lvs.servo.loop.ServoLoop` with a run log, and returns an :class:`Episode`: ``metrics``
(the keys of :data:`METRIC_KEYS`), the logged signals, ``.plot()`` and ``.save()``;
:meth:`Episode.load` reads a saved one back.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lvs.calibration.design import model_map
from lvs.calibration.maps import CalibrationMap
from lvs.calibration.online import OnlineForwardMap
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.imaging import Imaging
from lvs.model.kinematics import forward
from lvs.model.markers import DEFAULT_MARKERS, Markers
from lvs.plant import DEFAULT_RENDERER
from lvs.plant.factory import PlantSpec
from lvs.plant.imaging import imaged
from lvs.plant.interface import HandEyePlant, capabilities_of, check_interface
from lvs.plant.kinematic import head_start
from lvs.plant.pacing import Paced
from lvs.plant.sim import HandEyeSim
from lvs.runtime.faults import FeatureCorruption, check_faults
from lvs.runtime.log import RunLogWriter, load_log
from lvs.runtime.perception import (
    TUNED_DT,
    PointPerception,
    StereoPerception,
    readout_for,
    tracker_for,
)
from lvs.runtime.readout import READOUTS, SUPERSAMPLE, WINDOW_FACTOR
from lvs.servo.gaze import CameraTurn, GazeControl, GazeOff, NeckGaze
from lvs.servo.laws import ConventionalVS, LinearVS, Miscalibration, OnlineLVS
from lvs.servo.loop import LoopConfig, ServoLoop
from lvs.servo.metrics import hand_path_length_mm, joint_path_deviation_deg, joints_or_truth
from lvs.servo.scenarios import Scenario
from lvs.servo.stop import image_error_px
from lvs.servo.task import LAMBDA, ServoTask

__all__ = ["EpisodeSpec", "Episode", "run_episode", "METRIC_KEYS", "parse_model", "ModelError",
           "EpisodeError", "check_plant"]


class EpisodeError(ValueError):
    """A spec that contradicts its plant (one line: what the plant says, what the spec says)."""

#: Keys every metrics.json has.
METRIC_KEYS = ("converged", "stop_reason", "final_error_mm", "final_image_error_px",
               "final_image_error_true_px", "time_to_converge_s", "sim_time_s", "wall_time_s",
               "realtime_factor", "steps", "law", "scenario", "joint_path_deviation_deg",
               "hand_path_length_mm")


@dataclass
class EpisodeSpec:
    """Every choice of one episode (what ``lvs servo`` parses its options into).

    Attributes
    ----------
    geometry : Geometry
        The true hand-eye system (what the plant is built from).
    model : Geometry, optional
        The system the controller was designed for: the default L-VS map is the model map
        of this geometry, and the laws and the gaze convert pixels with its intrinsics
        (C-VS also believes its arm and head). Default ``geometry`` (a controller designed
        for the true plant); a nominal geometry here and a perturbed ``geometry`` is the
        paper's claim that L-VS needs no calibration.
    scenario : Scenario
        Start joints and target point.
    law : {"lvs", "cvs"}
    form : {"atan", "linear"}
        Eq (4)'s form for L-VS.
    map : CalibrationMap, optional
        L-VS's map; default the model-based map of the paper's region.
    miscalibration : Miscalibration
        What C-VS believes wrongly (L-VS ignores it).
    gaze : bool
        Cameras fixate the hand-target midpoint from image features.
    neck : bool
        The neck turns with the gaze (:class:`lvs.servo.gaze.NeckGaze`) and the head starts with
        it turned towards hand and target (:func:`lvs.plant.kinematic.head_start`); default off,
        as in the paper's experiments (the neck held at 0).
    camera_turn : CameraTurn, optional
    render : {"windows", "full"}
    supersample : int
        k of the window readout.
    window_factor : float
        Side of a marker window in units of the marker's size.
    lambda_ : float
        The gain lambda [1/s] (``metrics.json``'s ``spec`` calls it ``gain``).
    vmax : float
        Joint speed limit [rad/s] (saturation keeps the direction).
    loop : LoopConfig
    faults : list
        Fault objects of :mod:`lvs.runtime.faults`.
    renderer : {"compiled", "tiny", "egl"}
        Of :class:`lvs.plant.sim.HandEyeSim`; default :data:`lvs.plant.DEFAULT_RENDERER`.
    realtime : bool
        Pace the plant at wall-clock rate (:class:`lvs.plant.pacing.Paced`); metrics then report
        ``deadline_misses`` and ``worst_overrun_ms``.
    learner : lvs.calibration.online.OnlineForwardMap, optional
        L-VS learns its R online while it servoes (:class:`lvs.servo.laws.OnlineLVS`),
        starting from the learner's R (``map`` is then only where that came from).
    camera : CameraParameters, optional
        The intrinsics the vision believes (``--camera CAM.json``); default the simulated
        camera's own.
    markers : lvs.model.markers.Markers, optional
        What the trackers look for (``--markers FILE.json``); default the plant's own
        ``markers`` when it offers them, else :data:`lvs.model.markers.DEFAULT_MARKERS`.
    plant : lvs.plant.factory.PlantSpec, optional
        Which plant :func:`run_episode` builds when it is given none (``--plant``); default
        the PyBullet simulator.
    imaging : lvs.model.imaging.Imaging, optional
        The imaging model of every capture (:mod:`lvs.plant.imaging`; ``--imaging``, ``--set``);
        default None, the ideal camera (no wrapper).
    background : str, optional
        A backdrop at infinity behind the scene: an image file, or ``"texture"``
        (:func:`lvs.vision.synthetic.backdrop`).
    model_camera : CameraParameters, optional
        The intrinsics of the model (what both laws and the gaze normalise pixels with;
        the tracker keeps ``camera``): a model whose principal point is off
        (:func:`parse_model`'s ``principal_px``). Default ``camera``, else the model
        geometry's own.

    Notes
    -----
    One framing for both laws: the controller is designed for ``model`` and runs on the plant
    ``geometry``. C-VS's Jacobians come from the model, L-VS's R is the model's map, and both
    normalise pixels with the model's intrinsics. ``miscalibration`` (``--miscalibrate``) is
    C-VS's own model off that one (C-VS alone: the gaze and L-VS keep ``model``), and its
    readout errors (an offset of the camera angle readings, frozen readings), which only C-VS
    reads.
    """

    geometry: Geometry
    scenario: Scenario
    model: Geometry | None = None
    law: str = "lvs"
    form: str = "atan"
    map: CalibrationMap | None = None
    miscalibration: Miscalibration = field(default_factory=Miscalibration)
    gaze: bool = True
    neck: bool = False
    camera_turn: CameraTurn | None = None
    render: str = "windows"
    supersample: int = SUPERSAMPLE
    window_factor: float = WINDOW_FACTOR
    lambda_: float = LAMBDA
    vmax: float = 1.0
    loop: LoopConfig = field(default_factory=LoopConfig)
    faults: list = field(default_factory=list)
    renderer: str = DEFAULT_RENDERER
    realtime: bool = False
    learner: OnlineForwardMap | None = None
    camera: CameraParameters | None = None
    markers: Markers | None = None
    plant: PlantSpec | None = None
    imaging: Imaging | None = None
    background: str | None = None
    model_camera: CameraParameters | None = None
    #: ``render`` and ``supersample`` were asked for (not defaults): a plant whose cameras
    #: cannot read that way refuses them (not part of :meth:`describe`)
    readout_given: bool = False

    def describe(self) -> dict:
        """JSON-ready description (mm, deg) for the log and metrics."""
        d = self._describe()
        if self.markers is not None:
            d["markers"] = self.markers.to_dict()
        if self.plant is not None and not self.plant.builtin_sim:
            d["plant"] = self.plant.describe()
        return d

    def _describe(self) -> dict:
        return {
            "scenario": self.scenario.name,
            "start_joints_deg": np.round(np.degrees(self.scenario.start_joints), 6).tolist(),
            "target_mm": np.round(self.scenario.target * 1e3, 6).tolist(),
            "law": self.law, "form": self.form, "gaze": self.gaze, "neck": self.neck,
            "camera_turn": None if self.camera_turn is None else self.camera_turn.describe(),
            "render": self.render, "supersample": self.supersample, "gain": self.lambda_,
            "vmax_rad_s": self.vmax, "miscalibration": self.miscalibration.to_cli_dict(),
            "map": None if self.map is None else self.map.mode,
            "max_time_s": self.loop.max_time_s, "tol_px": self.loop.tol_px,
            "latency_frames": self.loop.latency_frames, "noise_px": self.loop.noise_px,
            "seed": self.loop.seed, "faults": [f.describe() for f in self.faults],
            "resume_on_reappear": self.loop.resume_on_reappear,
            "renderer": self.renderer, "realtime": self.realtime,
            "model_geometry": None if self.model is None else self.model.to_cli_dict(),
            "learn": "online" if self.learner is not None else "off",
            "camera": None if self.camera is None else dataclasses.asdict(self.camera),
            # only when set: the descriptions of today's runs stay as they were
            **({} if self.model_camera is None else
               {"model_camera": dataclasses.asdict(self.model_camera)}),
            **_imaging_key(self),
        }


def _imaging_key(spec: EpisodeSpec) -> dict:
    """``{"imaging": ...}`` when the cameras are not ideal (the model's parameters, the
    backdrop, and whether the believed camera knows the lens's ``kud``); else nothing."""
    if (spec.imaging is None or spec.imaging.is_ideal) and spec.background is None:
        return {}
    im = spec.imaging or Imaging()
    cam = spec.camera
    return {"imaging": {**im.describe(), "background": spec.background,
                        "camera_kud": 0.0 if cam is None else cam.kud,
                        "camera_kdu": 0.0 if cam is None else cam.kdu,
                        "camera_knows_kud": bool(im.kud) and cam is not None and cam.kud == im.kud}}


def build_law(spec: EpisodeSpec, camera: CameraParameters):
    """The control law object the spec names (L-VS from its map, or C-VS), designed for
    ``spec.model`` (default the true geometry) with the intrinsics ``camera``."""
    planar = spec.scenario.planar
    design = spec.model or spec.geometry
    if spec.law == "cvs":
        return ConventionalVS(design, camera, planar=planar, miscalibration=spec.miscalibration)
    form = spec.map.form if spec.map is not None else spec.form
    if spec.learner is not None:
        return OnlineLVS(spec.learner, camera, form)
    m = spec.map or model_map(design, form=spec.form, dims="planar" if planar else "3d")
    R = np.asarray(m.R)
    if planar:
        R = R[1:, :2]
    # a learned map holds R for the form of eq (4) it was fitted in; servo in that form
    return LinearVS(R=R, form=form, camera=camera)


class ModelError(ValueError):
    """A ``--model-set KEY=VALUE`` that cannot be applied."""


def parse_model(geometry: Geometry, items: list[str]) -> tuple[Geometry | None, CameraParameters | None]:
    """The model a controller is designed for, as edits of the true ``geometry``.

    Parameters
    ----------
    geometry : Geometry
        The true plant.
    items : list of str
        ``KEY=VALUE``: the keys of :meth:`lvs.model.geometry.Geometry.with_overrides`
        (``focal_mm``, ``Lu_mm``, ``W_mm``, ...), and ``principal_px=DU,DV`` (or ``=D`` for
        both): the model's principal point offset from the true one [px].

    Returns
    -------
    (model, model_camera)
        ``EpisodeSpec.model`` and ``EpisodeSpec.model_camera``: None where nothing was edited
        (the controller calibrated for the plant).

    Raises
    ------
    ModelError
        One line naming the bad item.
    """
    shift, rest = None, []
    for item in items:
        key, _, value = item.partition("=")
        if key.strip() != "principal_px":
            rest.append(item)
            continue
        try:
            d = [float(v) for v in value.split(",")]
        except ValueError:
            d = []
        if len(d) not in (1, 2) or not all(math.isfinite(v) for v in d):
            raise ModelError(f"--model-set {item}: expected principal_px=DU,DV [px], for "
                             "example principal_px=20,0")
        shift = (d[0], d[-1])
    try:
        model = geometry.with_overrides(rest) if rest else None
    except ValueError as exc:
        raise ModelError(str(exc).replace("--set", "--model-set", 1)) from None
    cam = None
    if shift is not None:
        g = model or geometry
        base = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
        cam = dataclasses.replace(base, u0=base.u0 + shift[0], v0=base.v0 + shift[1])
    return model, cam


@dataclass
class Episode:
    """A finished episode: metrics and the logged signals (python-control style result).

    Attributes
    ----------
    metrics : dict
        The keys of :data:`METRIC_KEYS` and a few more (units in the names).
    log : lvs.runtime.log.RunLog
        Every period's signals (see :mod:`lvs.runtime.log`).
    """

    metrics: dict
    log: object

    def plot(self, out_dir: str | Path) -> list[Path]:
        """Write analogues of the paper's Figs 12-15; return the paths."""
        from lvs.servo.episode_plots import plot_episode
        return plot_episode(self, Path(out_dir))

    def save(self, out_dir: str | Path) -> Path:
        """Write ``metrics.json`` atomically into ``out_dir`` (the log is already there)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / "metrics.json.tmp"
        tmp.write_text(json.dumps(self.metrics, indent=2, allow_nan=False))
        os.replace(tmp, out / "metrics.json")
        return out / "metrics.json"

    @classmethod
    def load(cls, out_dir: str | Path) -> Episode:
        """Read ``metrics.json`` and ``run.npz`` written by :func:`run_episode`."""
        out = Path(out_dir)
        return cls(json.loads((out / "metrics.json").read_text()), load_log(str(out / "run.npz")))


def _finite_or_none(x: float, ndigits: int = 6):
    return round(float(x), ndigits) if x is not None and math.isfinite(x) else None


def _within_limits(joints: np.ndarray, g: Geometry, tol_rad: float = 1e-3) -> bool:
    """Every logged true joint angle within the joint limits (``tol_rad`` for the plant's
    one-physics-step stop)."""
    lo, hi = np.array(g.joint_lower) - tol_rad, np.array(g.joint_upper) + tol_rad
    return bool(np.all((joints >= lo) & (joints <= hi)))


def episode_metrics(log, outcome, spec: EpisodeSpec, convergence=None) -> dict:
    """The metrics of :data:`METRIC_KEYS` from the logged signals and the loop's outcome.

    ``convergence`` is the loop's criterion after the run: a
    :class:`lvs.servo.stop.SettledError` gives the tolerances it ended with
    (``converge_tolerance_px`` of the window's mean, ``settled_image_error_px`` that mean),
    and ``time_to_converge_s`` is then the first period after which the smoothed error
    stays within its one-frame tolerance (``tol_px`` otherwise).
    """
    planar = spec.scenario.planar
    err = image_error_px(np.stack([log.hand_smooth, log.target_smooth], axis=1), planar)
    # of the raw and the true features only the last period's (the numbers of the whole column's last)
    err_raw = image_error_px(np.stack([log.hand_raw[-1], log.target_raw[-1]]), planar)
    err_true = image_error_px(np.stack([log.truth_hand_px[-1], log.truth_target_px[-1]]), planar)
    frame_tol = getattr(convergence, "frame_tolerance_px", spec.loop.tol_px)
    above = np.flatnonzero(~(err < (frame_tol if np.isfinite(frame_tol) else spec.loop.tol_px)))
    converged = outcome.stop_reason == "converged"
    if converged:
        k = above[-1] + 1 if len(above) else 0
        t_conv = float(log.t[k])
    else:
        t_conv = None
    final = float(np.linalg.norm(log.truth_hand[-1] - log.truth_target[-1]) * 1e3)
    return {
        "converged": converged,
        "stop_reason": outcome.stop_reason,
        "stop_detail": outcome.reason_text,
        "final_error_mm": _finite_or_none(final),
        "final_image_error_px": _finite_or_none(err[-1]),
        "final_image_error_true_px": _finite_or_none(err_true),
        "final_image_error_raw_px": _finite_or_none(err_raw),
        "settled_image_error_px": _finite_or_none(getattr(convergence, "settled_px", None)),
        "converge_tolerance_px": _finite_or_none(getattr(convergence, "tolerance_px", None)),
        "time_to_converge_s": _finite_or_none(t_conv),
        "sim_time_s": round(outcome.sim_time_s, 6),
        "wall_time_s": round(outcome.wall_time_s, 3),
        "realtime_factor": round(outcome.sim_time_s / outcome.wall_time_s, 3)
        if outcome.wall_time_s > 0 else None,
        "steps": outcome.frames,
        "time_ms_per_frame": {k: round(1e3 * v / outcome.frames, 4) for k, v in outcome.time_s.items()},
        "law": spec.law,
        "scenario": spec.scenario.name,
        "joint_path_deviation_deg": _finite_or_none(joint_path_deviation_deg(joints_or_truth(log))),
        "hand_path_length_mm": _finite_or_none(hand_path_length_mm(log.truth_hand)),
        "max_abs_joint_velocity_rad_s": round(float(np.max(np.abs(log.joint_velocity_cmd))), 6),
        "command_finite": bool(np.all(np.isfinite(log.joint_velocity_cmd))),
        "command_within_limit": bool(np.max(np.abs(log.joint_velocity_cmd)) <= spec.vmax * (1 + 1e-9)),
        "joints_within_limits": _within_limits(joints_or_truth(log), spec.geometry),
        "joint_speed_after_stop_rad_s": round(outcome.joint_speed_after_stop_rad_s, 6),
        "fault_events": [[t_s, what] for t_s, what in outcome.events],
        "spec": spec.describe(),
    }


def in_periods(frames: int, period: float) -> int:
    """A window of ``frames`` frames of the paper's 30 Hz cameras (:data:`TUNED_DT`) in periods of
    ``period`` [s]: the same time, ``max(3, round(frames TUNED_DT / period))`` (``frames`` at 30 Hz)."""
    return frames if period == TUNED_DT else max(3, round(frames * TUNED_DT / period))


def check_plant(spec: EpisodeSpec, plant) -> Markers:
    """What the plant says about itself against the spec; the markers the run uses.

    The plant's ``image_size`` must be the spec geometry's resolution, its ``geometry`` (when it
    offers one) the spec's, its ``markers`` (when it offers them) those of ``spec.markers``
    (when given), and every fault must find what it needs (:func:`lvs.runtime.faults.check_faults`).

    Raises
    ------
    EpisodeError
        One line naming the contradiction, before the first period.
    """
    g = spec.geometry
    try:
        check_interface(plant, g.resolution)
    except ValueError as exc:
        raise EpisodeError(str(exc)) from None
    pg = getattr(plant, "geometry", None)
    if isinstance(pg, Geometry) and pg != g:
        diff = [k for k in pg.to_cli_dict() if pg.to_cli_dict()[k] != g.to_cli_dict().get(k)]
        raise EpisodeError(f"the plant's geometry differs from the options' in "
                           f"{', '.join(diff) or 'its fields'}: give them with --set (or leave them out)")
    if not (math.isfinite(plant.FRAME_DT) and 1e-3 <= plant.FRAME_DT <= 1.0):
        raise EpisodeError(f"the plant's period FRAME_DT = {plant.FRAME_DT} s: expected 0.001 to 1 s")
    own = getattr(plant, "markers", None)
    if own is not None and spec.markers is not None and own != spec.markers:
        raise EpisodeError(f"--markers: {spec.markers.to_dict()} contradicts the plant's own markers "
                           f"{own.to_dict()}; leave --markers out to use the plant's")
    markers = spec.markers or own or DEFAULT_MARKERS
    caps = capabilities_of(plant)
    if caps.images and markers.gray != (caps.channels == 1):
        raise EpisodeError("grey-level markers need a one-channel camera and coloured markers an RGB "
                           f"one: the plant's cameras have {caps.channels} channel(s), the markers are "
                           + ("grey levels" if markers.gray else "coloured"))
    check_faults(plant, spec.faults)
    return markers


def run_episode(spec: EpisodeSpec, out_dir: str | Path | None = None,
                plant: HandEyePlant | None = None, observer=None) -> Episode:
    """Run one image-in-the-loop episode.

    Parameters
    ----------
    spec : EpisodeSpec
    out_dir : path, optional
        Where ``run.npz`` (the run log, kept through a kill) goes; default a temporary
        folder that is removed afterwards. :meth:`Episode.save` and :meth:`Episode.plot`
        write the rest.
    plant : lvs.plant.interface.HandEyePlant, optional
        The hand-eye system, already at the scenario's start (arm, cameras centring hand
        and target); default the PyBullet plant :class:`lvs.plant.sim.HandEyeSim` of
        ``spec.geometry``, put there. Metrics that need ground truth (final error in mm,
        true image error, paths) are None without :class:`lvs.plant.interface.GroundTruth`.
    observer : object, optional
        Called every period (:class:`lvs.servo.loop.ServoLoop`'s ``observer``, e.g.
        :class:`lvs.studies.video.VideoObserver`); closed here when the run ends.
    """
    g, design = spec.geometry, spec.model or spec.geometry
    # --camera CAM.json: what the vision (tracker, law, gaze, log) believes, instead of both
    camera = spec.camera or CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    believed = spec.model_camera or spec.camera or CameraParameters.from_sensor(
        design.focal, design.sensor, design.resolution)
    law = build_law(spec, believed)
    gaze = GazeControl(believed) if spec.gaze else GazeOff()
    if spec.neck:
        gaze = NeckGaze(gaze)
    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="lvs-")
        out_dir = tmp.name
    try:
        with contextlib.ExitStack() as stack:
            if plant is None:
                start_hand = forward(spec.scenario.start_joints, g.Lu, g.Lf)
                alpha0, zeta0 = head_start(g, start_hand, spec.scenario.target, spec.neck)
                if spec.plant is None or spec.plant.builtin_sim:
                    from lvs.vision._compiled import compile_ahead  # import cost: numba (0.2 s)

                    compile_ahead()  # a first run: half the tracker's kernels compiled beside the simulator
                    plant = stack.enter_context(HandEyeSim(g, renderer=spec.renderer, seed=spec.loop.seed))
                    plant.reset(spec.scenario.start_joints, camera_angles=alpha0, target=spec.scenario.target,
                                neck=zeta0)
                else:
                    plant = spec.plant.build(g, joints=spec.scenario.start_joints, camera_angles=alpha0,
                                             target=spec.scenario.target)
                    if hasattr(plant, "close"):
                        stack.callback(plant.close)
            markers = check_plant(spec, plant)
            if spec.imaging is not None or spec.background is not None:
                from lvs.vision.synthetic import backdrop
                plant = imaged(plant, spec.imaging, spec.loop.seed,
                               None if spec.background is None else backdrop(spec.background, spec.loop.seed))
            paced = Paced(plant) if spec.realtime else None
            plant = paced or plant
            task = ServoTask(law, lambda_=spec.lambda_, vmax=spec.vmax, joint_lower=g.joint_lower,
                             joint_upper=g.joint_upper, dt=plant.FRAME_DT)
            for fault in spec.faults:
                fault.use_period(plant.FRAME_DT)
            caps = capabilities_of(plant)
            asked = READOUTS[spec.render](spec.supersample)
            readout = readout_for(plant, asked, spec.readout_given) if caps.images else None
            if readout is not None and readout != asked:  # the plant's cameras cannot: record what runs
                spec = dataclasses.replace(spec, render=readout.name, supersample=getattr(readout, "k", 1))
            Path(out_dir).mkdir(parents=True, exist_ok=True)  # after the checks: nothing half-written
            with RunLogWriter(str(Path(out_dir) / "run.npz"), kind="servo", geometry=g, camera=camera,
                              seed=spec.loop.seed, extra=spec.describe()) as log:
                head, E = g.head, g.E  # of a frozen geometry: not rebuilt every period
                head.flags.writeable = False

                def head_state():
                    alpha = plant.camera_angles()
                    return None if alpha is None else (alpha, head, E)

                corrupt = FeatureCorruption(spec.loop.noise_px, spec.faults, spec.loop.seed)
                if not caps.images:  # a smart camera: the centres it reports
                    eyes = PointPerception(corrupt)
                else:
                    eyes = StereoPerception(readout, tracker_for(camera, markers, spec.window_factor),
                                            corrupt=corrupt, head_state=head_state,
                                            period_s=plant.FRAME_DT)
                config = dataclasses.replace(spec.loop, planar=spec.scenario.planar,
                                             hold_frames=in_periods(spec.loop.hold_frames, plant.FRAME_DT))
                loop = ServoLoop(plant, eyes, task, gaze, config, log, turn=spec.camera_turn,
                                 faults=spec.faults, observer=observer)
                # a paced run's schedule starts at its first step_frame: the first period (the
                # search of the whole images, loading the compiled renderer) is not timed
                try:
                    outcome = loop.run()
                finally:
                    if observer is not None:
                        observer.close()
            run_log = load_log(str(Path(out_dir) / "run.npz"))
    finally:
        if tmp is not None:
            tmp.cleanup()
    metrics = episode_metrics(run_log, outcome, spec, loop.rules.convergence)
    metrics["deadline_misses"] = None if paced is None else paced.deadline_misses
    metrics["worst_overrun_ms"] = None if paced is None else round(1e3 * paced.worst_overrun_s, 3)
    return Episode(metrics, run_log)
