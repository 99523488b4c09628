"""Episodes on the kinematic plant: :func:`simulate` closes :class:`lvs.servo.loop.ServoLoop` on a
:class:`lvs.plant.kinematic.KinematicPlant` with :class:`lvs.runtime.perception.PointPerception`.

The same loop, stop rules and image error as the PyBullet runs, fast enough for the joint-path
comparison of Sec 5.2 and the simulated basin of Sec 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.kinematic import AngularCameras, KinematicPlant, PinholeCameras, head_start
from lvs.runtime.log import MemoryLog
from lvs.runtime.perception import PointPerception
from lvs.servo.gaze import CameraTurn, GazeOff
from lvs.servo.loop import LoopConfig, ServoLoop
from lvs.servo.metrics import hand_path_length_mm, joint_path_deviation_deg
from lvs.servo.stop import MeanBelow, image_error_px
from lvs.servo.task import ServoTask

__all__ = ["KinematicRun", "simulate"]


@dataclass
class KinematicRun:
    """Trajectory of :func:`simulate`, one row per frame (t = 0 first).

    Attributes
    ----------
    t : (N,) [s]; joints : (N, 3) [rad]; hand : (N, 3) [m]; camera_angles : (N, 3) [rad];
    neck : (N,) neck angle zeta [rad]
    u : (N, 3) [rad/s], the command applied from t[k] to t[k+1] (last row: the command at
        the stop). image_error_px : (N,), :func:`lvs.servo.stop.image_error_px` [px].
    target : (3,) [m]; converged : bool; stop_reason : one of
    :data:`lvs.servo.stop.STOP_REASONS`
    """

    t: np.ndarray
    joints: np.ndarray
    hand: np.ndarray
    camera_angles: np.ndarray
    neck: np.ndarray
    u: np.ndarray
    image_error_px: np.ndarray
    target: np.ndarray
    converged: bool
    stop_reason: str

    @property
    def final_error_mm(self) -> float:
        return float(np.linalg.norm(self.hand[-1] - self.target) * 1e3)

    @property
    def joint_path_deviation_deg(self) -> float:
        return joint_path_deviation_deg(self.joints)

    @property
    def hand_path_length_mm(self) -> float:
        return hand_path_length_mm(self.hand)


def simulate(task: ServoTask, geometry: Geometry, j_start: np.ndarray, target: np.ndarray,
             camera: CameraParameters | None = None, gaze=None, turn: CameraTurn | None = None,
             alpha_start: np.ndarray | None = None, neck: bool = False, max_time: float = 20.0,
             tol_px: float = 0.01, hold_frames: int = 10, planar: bool = False,
             noise_px: float = 0.0, latency_frames: int = 0, seed: int = 0,
             cameras: PinholeCameras | AngularCameras | None = None
             ) -> KinematicRun | list[KinematicRun]:
    """Close :class:`lvs.servo.loop.ServoLoop` on a :class:`KinematicPlant`, at ``task.dt``.

    A batch of starts ``j_start`` (B, 3) (with ``target`` (3,) or (B, 3), ``seed`` one or B)
    runs the B episodes at once through the same loop and returns one run each: episode i's
    run is, to the last digit, the single run of its start, target and seed.

    Parameters
    ----------
    task : ServoTask
        The law with its gain (reset by the loop).
    geometry : Geometry
        The true system (model cameras and arm).
    j_start : array_like (3,)
        Start joints [rad].
    target : array_like (3,)
        Target point in Sigma_0 [m].
    camera : CameraParameters, optional
        True intrinsics; default ``CameraParameters.from_sensor`` of the geometry.
    gaze : GazeControl or GazeOff, optional
        Default :class:`GazeOff`.
    turn : CameraTurn, optional
        Pan disturbance added to the cameras' rates, unknown to the laws.
    alpha_start : array_like (3,), optional
        Start camera angles; default centring start hand and target within the pan limits
        (:func:`head_start`).
    neck : bool
        The head starts with its neck turned towards hand and target (:func:`head_start`);
        the neck moves only if ``gaze`` turns it (:class:`lvs.servo.gaze.NeckGaze`).
    max_time : float [s]
    tol_px, hold_frames :
        The loop's convergence criterion, :class:`lvs.servo.stop.MeanBelow` (the model's exact
        features have no noise for :class:`lvs.servo.stop.SettledError` to allow for).
    planar : bool
        Error measure of :func:`lvs.servo.stop.image_error_px`: default False, the tilt row
        counts too (the exact features have no vertical disparity noise to ignore).
    noise_px, latency_frames, seed :
        The plant's camera noise [px], latency [periods] and its seed.
    cameras : PinholeCameras or AngularCameras, optional
        What the plant's cameras report (:class:`KinematicPlant`).
    """
    camera = camera or CameraParameters.from_sensor(geometry.focal, geometry.sensor,
                                                    geometry.resolution)
    j = np.asarray(j_start, dtype=float)
    batch = None if j.ndim == 1 else len(j)
    target = np.asarray(target, dtype=float)
    if batch is not None:
        target = np.array(np.broadcast_to(target, (batch, 3)))
    starts = [head_start(geometry, forward(a, geometry.Lu, geometry.Lf), b, neck)
              for a, b in zip(np.reshape(j, (-1, 3)), np.reshape(target, (-1, 3)), strict=True)]
    alpha, zeta = np.array([a for a, _ in starts]), np.array([z for _, z in starts])
    if alpha_start is not None:
        alpha = np.asarray(alpha_start, dtype=float)
    if batch is None:
        alpha, zeta = np.reshape(alpha, 3), float(zeta[0])
    plant = KinematicPlant(geometry, camera, joints=j, camera_angles=alpha, neck=zeta, target=target,
                           noise_px=noise_px, latency_frames=latency_frames, seed=seed, dt=task.dt,
                           cameras=cameras)
    log = MemoryLog()
    config = LoopConfig(max_time_s=max_time, tol_px=tol_px, hold_frames=hold_frames, planar=planar,
                        convergence=MeanBelow(tol_px, hold_frames))
    out = ServoLoop(plant, PointPerception(), task, gaze or GazeOff(), config, log, turn=turn).run()
    if batch is None:
        fields = {name: [log.array(name)] for name in _FIELDS}
        out = [out]
    else:
        fields = {name: log.episodes(name, batch) for name in _FIELDS}
    runs = []
    for i, o in enumerate(out):
        I = np.stack([fields["hand_smooth"][i], fields["target_smooth"][i]], axis=1)
        runs.append(KinematicRun(t=fields["t"][i], joints=fields["truth_joints"][i],
                                 hand=fields["truth_hand"][i],
                                 camera_angles=fields["truth_camera_angles"][i],
                                 neck=fields["neck_angle"][i], u=fields["joint_velocity_cmd"][i],
                                 image_error_px=image_error_px(I, planar),
                                 target=target if batch is None else target[i],
                                 converged=o.stop_reason == "converged", stop_reason=o.stop_reason))
    return runs[0] if batch is None else runs


#: The log's fields a :class:`KinematicRun` is made of.
_FIELDS = ("t", "truth_joints", "truth_hand", "truth_camera_angles", "neck_angle",
           "joint_velocity_cmd", "hand_smooth", "target_smooth")
