"""A kinematic closed-loop model: ideal joint-velocity tracking, model cameras, no images.

The paper's Sec 4 assumption ("the robot perfectly tracks joint velocity commands"): per
frame, the model cameras (:func:`vision.camera.stereo_poses`, :func:`vision.camera.project`
with the true intrinsics) give the exact pixel features of hand and target, a
:class:`servo.task.ServoTask` turns them into joint velocities, which are integrated
exactly over the frame (``j += u dt``); the gaze controller's rates and an optional
:class:`servo.gaze.CameraTurn` move the cameras. It is the fast stand-in for the PyBullet
loop, used for the joint-path comparison of Sec 5.2 and the simulated basin of Sec 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant.geometry import Geometry
from plant.kinematics import forward
from servo.gaze import CameraTurn, GazeOff
from servo.metrics import hand_path_length_mm, joint_path_deviation_deg
from servo.task import Measurement, ServoTask
from vision.binocular import angles_from_binocular, binocular_from_point
from vision.camera import CameraParameters, project, stereo_poses

__all__ = ["model_features_px", "fixation_angles", "gaze_angles", "KinematicRun", "simulate"]


def model_features_px(geometry: Geometry, camera: CameraParameters, alpha: np.ndarray,
                      P: np.ndarray) -> np.ndarray:
    """Exact pixel features ``(u^L, u^R, v^L, v^R)`` of point P [m] seen by the model head at
    camera angles ``alpha`` (3,) [rad]; NaN if P is behind a camera or outside an image."""
    I = np.empty(4)
    for k, o_M_c in enumerate(stereo_poses(alpha, geometry.head, geometry.E)):
        depth = (np.asarray(P) - o_M_c[:3, 3]) @ o_M_c[:3, 2]
        u, v = camera.meter_to_pixel(project(o_M_c, P))
        inside = depth > 0 and -0.5 <= u <= camera.width - 0.5 and -0.5 <= v <= camera.height - 0.5
        I[k], I[2 + k] = (u, v) if inside else (np.nan, np.nan)
    return I


def fixation_angles(geometry: Geometry, P: np.ndarray) -> np.ndarray:
    """Camera angles (alpha_L, alpha_R, alpha_D) [rad] with both cameras fixating P."""
    return angles_from_binocular(binocular_from_point(P, geometry.head, geometry.E))


def gaze_angles(geometry: Geometry, P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """Camera angles that centre two points in each image: every camera angle the mean of
    the angles fixating either point, so that in each image the two lie symmetrically about
    the centre (the state :class:`servo.gaze.GazeControl` drives towards) [rad], (3,)."""
    return 0.5 * (fixation_angles(geometry, P1) + fixation_angles(geometry, P2))


@dataclass
class KinematicRun:
    """Trajectory of :func:`simulate`, one row per frame (t = 0 first).

    Attributes
    ----------
    t : (N,) [s]; joints : (N, 3) [rad]; hand : (N, 3) [m]; camera_angles : (N, 3) [rad]
    u : (N, 3) [rad/s], the command applied from t[k] to t[k+1] (last row: the command at
        the stop). image_error_px : (N,), max |I_hand - I_target| [px].
    target : (3,) [m]; converged : bool; stop_reason : "converged" | "timeout" |
    "feature_lost"
    """

    t: np.ndarray
    joints: np.ndarray
    hand: np.ndarray
    camera_angles: np.ndarray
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
             alpha_start: np.ndarray | None = None, max_time: float = 20.0,
             tol_px: float = 0.01, hold_frames: int = 10) -> KinematicRun:
    """Close the loop on the kinematic model with one task, at the task's period ``task.dt``.

    Parameters
    ----------
    task : ServoTask
        The law with its gain (reset here).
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
        Pan disturbance added to the cameras' angles, unknown to the laws.
    alpha_start : array_like (3,), optional
        Start camera angles; default fixating the midpoint of start hand and target.
    max_time : float [s]
    tol_px, hold_frames :
        Converged when ``max |I_hand - I_target| < tol_px`` for ``hold_frames`` frames.
    """
    camera = camera or CameraParameters.from_sensor(geometry.focal, geometry.sensor,
                                                    geometry.resolution)
    gaze = gaze or GazeOff()
    target = np.asarray(target, dtype=float)
    j = np.asarray(j_start, dtype=float).copy()
    base = (np.asarray(alpha_start, dtype=float).copy() if alpha_start is not None else
            gaze_angles(geometry, forward(j, geometry.Lu, geometry.Lf), target))
    task.reset()
    gaze.reset()
    dt = task.dt
    rows: list[tuple] = []
    below, stop = 0, "timeout"
    n_frames = int(round(max_time / dt))
    for k in range(n_frames + 1):
        t = k * dt
        alpha = base + (turn.angles(t) if turn is not None else 0.0)
        hand = forward(j, geometry.Lu, geometry.Lf)
        m = Measurement(model_features_px(geometry, camera, alpha, hand),
                        model_features_px(geometry, camera, alpha, target), alpha, j)
        u = task.compute_control_law(m)
        err = float(np.max(np.abs(m.I_hand_px - m.I_target_px)))
        rows.append((t, j.copy(), hand, alpha, u, err))
        if not task.valid:
            stop = "feature_lost"
            rows[-1] = (t, j.copy(), hand, alpha, np.zeros(3), err)
            break
        below = below + 1 if err < tol_px else 0
        if below >= hold_frames:
            stop = "converged"
            break
        if k == n_frames:
            break
        j = j + u * dt
        base = base + gaze.control(m) * dt
    cols = list(zip(*rows, strict=True))
    return KinematicRun(t=np.array(cols[0]), joints=np.array(cols[1]), hand=np.array(cols[2]),
                        camera_angles=np.array(cols[3]), u=np.array(cols[4]),
                        image_error_px=np.array(cols[5]), target=target,
                        converged=stop == "converged", stop_reason=stop)
