"""The kinematic plant: ideal joint-velocity tracking, model cameras, no images.

The paper's Sec 4 assumption ("the robot perfectly tracks joint velocity commands"):
:class:`KinematicPlant` implements :class:`lvs.plant.interface.HandEyePlant` and
:class:`lvs.plant.interface.GroundTruth` without rendering. Its joints and camera angles
integrate the held velocity commands exactly over each period (``j += u dt``, clipped at
the joint limits); its cameras are the model head (:func:`lvs.model.camera.stereo_poses`,
:func:`lvs.model.camera.project`, true intrinsics) and report the exact marker centres of
eq (1)-(4) (:attr:`lvs.plant.interface.Frame.points`), optionally with seeded Gaussian noise
and a latency of whole periods. What the cameras report is a block of its own:
:class:`PinholeCameras` (default) project through the model's pinhole cameras and lose a
point outside the image; :class:`AngularCameras` are ideal angle sensors whose features give
eq (4)'s binocular coordinates exactly, so that L-VS through the loop is eq (7) in joint
space (the Sec 4 basin). :func:`lvs.servo.simulate.simulate` closes the servo loop on it.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from lvs.model.binocular import angles_from_binocular, binocular_from_point
from lvs.model.camera import CameraParameters, project, stereo_poses, to_camera
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.model.neck import binocular_from_point_neck, neck_rotation
from lvs.plant.interface import CameraCapabilities, Frame, rate_within_limits

__all__ = ["model_features_px", "fixation_angles", "gaze_angles", "head_start", "neck_poses",
           "PinholeCameras", "AngularCameras", "KinematicPlant"]


def model_features_px(geometry: Geometry, camera: CameraParameters, alpha: np.ndarray,
                      P: np.ndarray) -> np.ndarray:
    """Exact pixel features ``(u^L, u^R, v^L, v^R)`` of point P [m] seen by the model head at
    camera angles ``alpha`` (3,) [rad]; NaN if P is behind a camera or outside an image."""
    return _features_px(camera, stereo_poses(alpha, geometry.head, geometry.E), P)


def _features_px(camera: CameraParameters, poses, P: np.ndarray) -> np.ndarray:
    """:func:`model_features_px` for given camera poses ``(o_M_l, o_M_r)``."""
    I = np.empty(4)
    for k, o_M_c in enumerate(poses):
        u, v = camera.meter_to_pixel(project(o_M_c, P))
        inside = (to_camera(o_M_c, P)[2] > 0 and -0.5 <= u <= camera.width - 0.5
                  and -0.5 <= v <= camera.height - 0.5)
        I[k], I[2 + k] = (u, v) if inside else (np.nan, np.nan)
    return I


def fixation_angles(geometry: Geometry, P: np.ndarray) -> np.ndarray:
    """Camera angles (alpha_L, alpha_R, alpha_D) [rad] with both cameras fixating P."""
    return angles_from_binocular(binocular_from_point(P, geometry.head, geometry.E))


def gaze_angles(geometry: Geometry, P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """Camera angles that centre two points in each image: every camera angle the mean of
    the angles fixating either point, so that in each image the two lie symmetrically about
    the centre (the state :class:`lvs.servo.gaze.GazeControl` drives towards) [rad], (3,)."""
    return 0.5 * (fixation_angles(geometry, P1) + fixation_angles(geometry, P2))


def neck_poses(poses, head: np.ndarray, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera poses ``(o_M_l, o_M_r)`` of a head whose base the neck turns by ``zeta`` [rad]
    about the vertical (Sigma_0's y) through the baseline's centre ``head``: each pose
    premultiplied by ``Ry(zeta)`` about ``head`` (:func:`lvs.model.neck.neck_rotation`)."""
    M = np.eye(4)
    M[:3, :3] = neck_rotation(zeta)
    M[:3, 3] = head - M[:3, :3] @ head
    return tuple(M @ o_M_c for o_M_c in poses)


def head_start(geometry: Geometry, P1: np.ndarray, P2: np.ndarray, neck: bool = False
               ) -> tuple[np.ndarray, float]:
    """Start pose ``(alpha, zeta)`` of a head that looks at two points as well as its limits
    allow: without the neck, :func:`gaze_angles` with the pans cut at ``pan_limit``
    (zeta = 0); with it, the neck turned by the mean pan of :func:`gaze_angles` (cut at
    ``neck_limit``), and the pans centring the points as seen from the turned base, cut at
    ``pan_limit`` [rad]."""
    zeta = 0.0
    if neck:
        a = gaze_angles(geometry, P1, P2)
        zeta = float(np.clip(0.5 * (a[0] + a[1]), -geometry.neck_limit, geometry.neck_limit))
    Ry = neck_rotation(zeta)
    h = geometry.head
    alpha = gaze_angles(geometry, h + (np.asarray(P1) - h) @ Ry, h + (np.asarray(P2) - h) @ Ry)
    alpha[:2] = np.clip(alpha[:2], -geometry.pan_limit, geometry.pan_limit)
    return alpha, zeta


class PinholeCameras:
    """The model head's pinhole cameras: :func:`model_features_px` at the plant's camera poses
    (neck included); NaN outside an image or behind a camera."""

    def features_px(self, plant: KinematicPlant, P: np.ndarray) -> np.ndarray:
        """Pixel features ``(u^L, u^R, v^L, v^R)`` of point P [m], (4,)."""
        return _features_px(plant.camera, plant._camera_poses(), P)

    def project(self, plant: KinematicPlant, side: str, P: np.ndarray) -> np.ndarray:
        """Pixel (u, v) of P in the ``side`` image, outside the image too."""
        o_M_c = plant._camera_poses()[("left", "right").index(side)]
        return plant.camera.meter_to_pixel(project(o_M_c, np.asarray(P, dtype=float)))


class AngularCameras:
    """Ideal angle sensors, the inverse of eq (4)'s arctan form: for a point whose fixating
    angles (:func:`fixation_angles`, seen from the neck-turned base) are
    ``(a_L, a_R, a_D)``, camera e reports ``x^e = tan(a_e - alpha_e)``,
    ``y^e = tan(a_D - alpha_D)`` (normalised, then pixels through the intrinsics).

    Then :func:`lvs.model.binocular.binocular_error` of two points is exactly
    ``V(P_1) - V(P_2)`` of eq (2), where real cameras are exact only in the epipolar plane;
    a point 90 degrees or more off a camera's axis is not reported (NaN). No field-of-view
    limit otherwise.
    """

    def features_px(self, plant: KinematicPlant, P: np.ndarray) -> np.ndarray:
        """Pixel features ``(u^L, u^R, v^L, v^R)`` of point P [m], (4,)."""
        g, cam = plant.geometry, plant.camera
        a = angles_from_binocular(binocular_from_point_neck(P, g.head, g.E, plant.neck_angle()))
        d = a - plant.camera_angles()
        x = np.where(np.abs(d) < np.pi / 2, np.tan(d), np.nan)
        (uL, vL), (uR, vR) = cam.meter_to_pixel([[x[0], x[2]], [x[1], x[2]]])
        return np.array([uL, uR, vL, vR])

    def project(self, plant: KinematicPlant, side: str, P: np.ndarray) -> np.ndarray:
        """Pixel (u, v) of Sigma_0 points P (..., 3) in the ``side`` image, (..., 2)."""
        P, e = np.asarray(P, dtype=float), ("left", "right").index(side)
        uv = [(I[e], I[2 + e]) for I in map(plant.features_px, P.reshape(-1, 3))]
        return np.array(uv).reshape(P.shape[:-1] + (2,))


class KinematicPlant:
    """Ideal velocity tracking and exact model cameras (module docstring).

    Parameters
    ----------
    geometry : Geometry
        The true system (arm, head, joint limits).
    camera : CameraParameters, optional
        True intrinsics; default ``CameraParameters.from_sensor`` of the geometry.
    joints, camera_angles : array_like (3,)
        Start state [rad].
    neck : float
        Start neck angle zeta [rad] (:class:`lvs.plant.interface.NeckPlant`).
    target : array_like (3,), optional
        Target point in Sigma_0 [m] (None: no target is seen).
    noise_px : float
        Standard deviation of Gaussian noise on every reported centre [px] (0: exact).
    latency_frames : int
        The cameras report the centres of this many periods ago.
    seed : int
        Seeds the noise.
    dt : float
        Control period [s].
    cameras : PinholeCameras or AngularCameras
        What the cameras report (default :class:`PinholeCameras`).
    """

    #: Its cameras report marker centres, no images.
    camera_capabilities = CameraCapabilities(windows=False, supersample=False, images=False)

    def __init__(self, geometry: Geometry, camera: CameraParameters | None = None, *,
                 joints=(0.0, 0.0, 0.0), camera_angles=(0.0, 0.0, 0.0), neck: float = 0.0, target=None,
                 noise_px: float = 0.0, latency_frames: int = 0, seed: int = 0,
                 dt: float = 1.0 / 30.0, cameras: PinholeCameras | AngularCameras | None = None
                 ) -> None:
        self.geometry = geometry
        self.cameras = cameras or PinholeCameras()
        self.camera = camera or CameraParameters.from_sensor(geometry.focal, geometry.sensor,
                                                             geometry.resolution)
        self.FRAME_DT = float(dt)
        self.noise_px, self.latency_frames = float(noise_px), int(latency_frames)
        self._rng = np.random.default_rng(seed)
        self._lo, self._hi = np.array(geometry.joint_lower), np.array(geometry.joint_upper)
        self._j = np.asarray(joints, dtype=float).copy()
        self._alpha = np.asarray(camera_angles, dtype=float).copy()
        self._zeta, self._w_neck = float(neck), 0.0
        self._target = None if target is None else np.asarray(target, dtype=float).copy()
        self._u, self._w, self._v = np.zeros(3), np.zeros(3), np.zeros(3)
        self.time, self._steps = 0.0, 0
        self._poses = None  # camera poses of the current camera angles, computed once
        self._features: dict = {}  # this period's features of a point (centres and truth alike)
        self._seen: deque = deque(maxlen=self.latency_frames + 1)  # the last periods' centres
        self._seen.append(self._centres())

    # ----- HandEyePlant ------------------------------------------------------------------
    @property
    def image_size(self) -> tuple[int, int]:
        return (self.camera.width, self.camera.height)

    def step_frame(self) -> None:
        """Integrate the held commands over one period (joints, pans and neck stopped at
        their limits)."""
        dt, g = self.FRAME_DT, self.geometry
        j = np.clip(self._j + self._u * dt, self._lo, self._hi)
        self._v = (j - self._j) / dt
        self._j = j
        w = self._w.copy()
        w[:2] = rate_within_limits(w[:2], self._alpha[:2], g.pan_limit, dt)
        self._alpha = self._alpha + w * dt
        self._zeta += float(rate_within_limits(self._w_neck, self._zeta, g.neck_limit, dt)) * dt
        self._steps += 1
        self.time = self._steps * self.FRAME_DT  # the clock of period k is k FRAME_DT exactly
        self._poses, self._features = None, {}
        self._seen.append(self._centres())

    def joint_angles(self) -> np.ndarray:
        return self._j.copy()

    def joint_velocities(self) -> np.ndarray:
        """Mean joint velocity over the last period [rad/s] (the command, unless clipped)."""
        return self._v.copy()

    def camera_angles(self) -> np.ndarray:
        return self._alpha.copy()

    def set_joint_velocities(self, u) -> None:
        self._u = np.asarray(u, dtype=float).reshape(3).copy()

    def set_camera_velocities(self, w) -> None:
        self._w = np.asarray(w, dtype=float).reshape(3).copy()

    # ----- NeckPlant ---------------------------------------------------------------------
    def neck_angle(self) -> float:
        return self._zeta

    def set_neck_velocity(self, w: float) -> None:
        self._w_neck = float(w)

    def capture(self, side: str, window=None, k: int = 1) -> Frame:
        """The marker centres the ``side`` camera reports (``latency_frames`` old, noisy as
        configured); no image. A window changes nothing: the whole view is reported."""
        e = ("left", "right").index(side)
        I = self._seen[0]
        return Frame(self.time, None, (0, 0),
                     {name: (I[m, e], I[m, 2 + e]) for m, name in enumerate(("hand", "target"))})

    def features_px(self, P: np.ndarray) -> np.ndarray:
        """The cameras' exact features of point P this period, (4,) [px] (computed once)."""
        key = np.asarray(P, dtype=float).tobytes()
        if key not in self._features:
            self._features[key] = self.cameras.features_px(self, P)
        return self._features[key]

    def _centres(self) -> np.ndarray:
        """Centres seen now, (2, 4) [px] (hand, target), with this period's noise."""
        I = np.stack([self.features_px(self.hand_position()),
                      self.features_px(self._target)
                      if self._target is not None else np.full(4, np.nan)])
        if self.noise_px > 0:
            I = I + self._rng.normal(0.0, self.noise_px, I.shape)
        return I

    # ----- GroundTruth -------------------------------------------------------------------
    def hand_position(self) -> np.ndarray:
        """Hand point of eq (1) [m], (3,)."""
        return forward(self._j, self.geometry.Lu, self.geometry.Lf)

    def target_position(self) -> np.ndarray | None:
        return None if self._target is None else self._target.copy()

    def _camera_poses(self) -> tuple[np.ndarray, np.ndarray]:
        if self._poses is None:
            g = self.geometry
            self._poses = neck_poses(stereo_poses(self._alpha, g.head, g.E), g.head, self._zeta)
        return self._poses

    def project(self, side: str, P) -> np.ndarray:
        return self.cameras.project(self, side, P)

    def true_joint_angles(self) -> np.ndarray:
        return self._j.copy()

    def true_camera_angles(self) -> np.ndarray:
        return self._alpha.copy()
