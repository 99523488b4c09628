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
from lvs.plant.interface import CameraCapabilities, Frame, rate_within_array

__all__ = ["model_features_px", "fixation_angles", "gaze_angles", "head_start", "neck_poses",
           "PinholeCameras", "AngularCameras", "KinematicPlant"]


def model_features_px(geometry: Geometry, camera: CameraParameters, alpha: np.ndarray,
                      P: np.ndarray) -> np.ndarray:
    """Exact pixel features ``(u^L, u^R, v^L, v^R)`` of point P [m] seen by the model head at
    camera angles ``alpha`` (3,) [rad]; NaN if P is behind a camera or outside an image."""
    return _features_px(camera, stereo_poses(alpha, geometry.head, geometry.E), P)


def _features_px(camera: CameraParameters, poses, P: np.ndarray) -> np.ndarray:
    """:func:`model_features_px` for given camera poses ``(o_M_l, o_M_r)``; a batch of poses
    (..., 4, 4) with a batch of points (..., 3) gives (..., 4)."""
    P = np.asarray(P, dtype=float)
    I = np.empty(P.shape[:-1] + (4,))
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, o_M_c in enumerate(poses):
            Pc = to_camera(o_M_c, P)
            u, v = np.moveaxis(camera.meter_to_pixel(Pc[..., :2] / Pc[..., 2:3]), -1, 0)
            inside = ((Pc[..., 2] > 0) & (-0.5 <= u) & (u <= camera.width - 0.5)
                      & (-0.5 <= v) & (v <= camera.height - 0.5))
            I[..., k], I[..., 2 + k] = np.where(inside, u, np.nan), np.where(inside, v, np.nan)
    return I


def fixation_angles(geometry: Geometry, P: np.ndarray) -> np.ndarray:
    """Camera angles (alpha_L, alpha_R, alpha_D) [rad] with both cameras fixating P."""
    return angles_from_binocular(binocular_from_point(P, geometry.head, geometry.E))


def gaze_angles(geometry: Geometry, P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """Camera angles that centre two points in each image: every camera angle the mean of
    the angles fixating either point, so that in each image the two lie symmetrically about
    the centre (the state :class:`lvs.servo.gaze.GazeControl` drives towards) [rad], (3,)."""
    a = fixation_angles(geometry, np.stack([np.asarray(P1, dtype=float), np.asarray(P2, dtype=float)]))
    return 0.5 * (a[0] + a[1])  # both points in one call: the same elementwise numbers


def neck_poses(poses, head: np.ndarray, zeta) -> tuple[np.ndarray, np.ndarray]:
    """Camera poses ``(o_M_l, o_M_r)`` of a head whose base the neck turns by ``zeta`` [rad]
    about the vertical (Sigma_0's y) through the baseline's centre ``head``: each pose
    premultiplied by ``Ry(zeta)`` about ``head`` (:func:`lvs.model.neck.neck_rotation`)."""
    if np.ndim(zeta):  # a batch (B,) of necks and poses (B, 4, 4): stacked products
        M = np.zeros(np.shape(zeta) + (4, 4))
        M[..., 3, 3] = 1.0
        M[..., :3, :3] = neck_rotation(zeta)
        M[..., :3, 3] = head - np.matmul(M[..., :3, :3], np.asarray(head, dtype=float)[:, None])[..., 0]
        return tuple(np.matmul(M, o_M_c) for o_M_c in poses)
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
        """Pixel features ``(u^L, u^R, v^L, v^R)`` of the points P (B, 3) [m] of the plant's
        B heads, (B, 4)."""
        return _features_px(plant.camera, plant._camera_poses(), P)

    def project(self, plant: KinematicPlant, side: str, P: np.ndarray) -> np.ndarray:
        """Pixel (u, v) of P in the ``side`` image, outside the image too: one head's of P
        (..., 3), (..., 2); a batched plant's of P (B, 3), one per head, (B, 2)."""
        o_M_c = plant._camera_poses()[("left", "right").index(side)]
        P = np.asarray(P, dtype=float)
        if plant.batch is None:
            o_M_c = o_M_c[0]
        return plant.camera.meter_to_pixel(project(o_M_c, P))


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
        """Pixel features ``(u^L, u^R, v^L, v^R)`` of the points P (B, 3) [m], (B, 4)."""
        g, cam = plant.geometry, plant.camera
        a = angles_from_binocular(binocular_from_point_neck(P, g.head, g.E, plant._zeta))
        d = a - plant._alpha
        with np.errstate(invalid="ignore"):
            x = np.where(np.abs(d) < np.pi / 2, np.tan(d), np.nan)
        xy = np.stack([np.stack([x[..., 0], x[..., 2]], -1), np.stack([x[..., 1], x[..., 2]], -1)], -2)
        uv = cam.meter_to_pixel(xy)  # (B, eye, (u, v))
        return np.stack([uv[..., 0, 0], uv[..., 1, 0], uv[..., 0, 1], uv[..., 1, 1]], axis=-1)

    def project(self, plant: KinematicPlant, side: str, P: np.ndarray) -> np.ndarray:
        """Pixel (u, v) of Sigma_0 points P (..., 3) in the ``side`` image, (..., 2); a batched
        plant's of P (B, 3), one per head, (B, 2)."""
        P, e = np.asarray(P, dtype=float), ("left", "right").index(side)
        if plant.batch is not None:
            I = self.features_px(plant, P)
            return np.stack([I[:, e], I[:, 2 + e]], axis=-1)
        uv = [(I[e], I[2 + e]) for I in map(plant.features_px, P.reshape(-1, 3))]
        return np.array(uv).reshape(P.shape[:-1] + (2,))


class KinematicPlant:
    """Ideal velocity tracking and exact model cameras (module docstring), for one episode or
    a batch of B.

    A batch is a leading axis of the start state: ``joints`` of shape (B, 3) makes B
    independent plants stepped together (each its own camera angles, neck, target and noise
    generator); every reading then has that axis ((B, 3) joints, (B,) neck, :meth:`capture`'s
    centres (B,) each) and every command takes it. One episode keeps the unbatched shapes;
    inside, it is a batch of one, so both are the same arithmetic. :meth:`keep` drops the
    heads of stopped episodes (the loop's frozen ones).

    Parameters
    ----------
    geometry : Geometry
        The true system (arm, head, joint limits).
    camera : CameraParameters, optional
        True intrinsics; default ``CameraParameters.from_sensor`` of the geometry.
    joints, camera_angles : array_like (3,) or (B, 3)
        Start state [rad].
    neck : float or array_like (B,)
        Start neck angle zeta [rad] (:class:`lvs.plant.interface.NeckPlant`).
    target : array_like (3,) or (B, 3), optional
        Target point in Sigma_0 [m] (None: no target is seen).
    noise_px : float or array_like (B,)
        Standard deviation of Gaussian noise on every reported centre [px] (0: exact).
    latency_frames : int
        The cameras report the centres of this many periods ago.
    seed : int or sequence of B int
        Seeds the noise (one generator per episode: a batch's episode i draws what a single
        episode of seed ``seed[i]`` draws).
    dt : float
        Control period [s].
    cameras : PinholeCameras or AngularCameras
        What the cameras report (default :class:`PinholeCameras`).
    """

    #: Its cameras report marker centres, no images.
    camera_capabilities = CameraCapabilities(windows=False, supersample=False, images=False)

    def __init__(self, geometry: Geometry, camera: CameraParameters | None = None, *,
                 joints=(0.0, 0.0, 0.0), camera_angles=(0.0, 0.0, 0.0), neck=0.0, target=None,
                 noise_px: float = 0.0, latency_frames: int = 0, seed=0,
                 dt: float = 1.0 / 30.0, cameras: PinholeCameras | AngularCameras | None = None
                 ) -> None:
        self.geometry = geometry
        self.cameras = cameras or PinholeCameras()
        self.camera = camera or CameraParameters.from_sensor(geometry.focal, geometry.sensor,
                                                             geometry.resolution)
        self.FRAME_DT = float(dt)
        self.latency_frames = int(latency_frames)
        j = np.asarray(joints, dtype=float)
        self.batch = None if j.ndim == 1 else len(j)
        B = 1 if self.batch is None else self.batch
        self._noise = np.array(np.broadcast_to(np.asarray(noise_px, dtype=float), (B,)))
        seeds = np.broadcast_to(np.asarray(seed), (B,)).tolist()
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._lo, self._hi = np.array(geometry.joint_lower), np.array(geometry.joint_upper)
        self._j = np.array(np.broadcast_to(j, (B, 3)))
        self._alpha = np.array(np.broadcast_to(np.asarray(camera_angles, dtype=float), (B, 3)))
        self._zeta = np.array(np.broadcast_to(np.asarray(neck, dtype=float), (B,)))
        self._w_neck = np.zeros(B)
        self._target = None if target is None else np.array(
            np.broadcast_to(np.asarray(target, dtype=float), (B, 3)))
        self._u, self._w, self._v = np.zeros((B, 3)), np.zeros((B, 3)), np.zeros((B, 3))
        self.time, self._steps = 0.0, 0
        self._poses = None  # camera poses of the current camera angles, computed once
        self._features: dict = {}  # this period's features of a point (centres and truth alike)
        self._seen: deque = deque(maxlen=self.latency_frames + 1)  # the last periods' centres
        self._seen.append(self._centres())

    def _out(self, a: np.ndarray) -> np.ndarray:
        """A reading: a copy of the batch's rows, or of the one episode's."""
        return a[0].copy() if self.batch is None else a.copy()

    def _in(self, a, shape: tuple) -> np.ndarray:
        """A command: the batch's rows (B, ...) from one episode's or a batch's."""
        return np.array(np.broadcast_to(np.asarray(a, dtype=float), (len(self._j),) + shape))

    def keep(self, rows: np.ndarray) -> None:
        """Keep only the heads ``rows`` (bool (B,) or indices) of a batch: the others' episodes
        have stopped and are no longer stepped or read."""
        for name in ("_j", "_alpha", "_zeta", "_w_neck", "_target", "_u", "_w", "_v", "_noise"):
            if getattr(self, name) is not None:
                setattr(self, name, getattr(self, name)[rows])
        self._rngs = [self._rngs[i] for i in np.arange(len(self._rngs))[rows].tolist()]
        self._seen = deque((I[rows] for I in self._seen), maxlen=self._seen.maxlen)
        self._poses, self._features = None, {}
        self.batch = len(self._j)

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
        w[:, :2] = rate_within_array(w[:, :2], self._alpha[:, :2], -g.pan_limit, g.pan_limit, dt)
        self._alpha = self._alpha + w * dt
        self._zeta = self._zeta + rate_within_array(self._w_neck, self._zeta, -g.neck_limit,
                                                    g.neck_limit, dt) * dt
        self._steps += 1
        self.time = self._steps * self.FRAME_DT  # the clock of period k is k FRAME_DT exactly
        self._poses, self._features = None, {}
        self._seen.append(self._centres())

    def joint_angles(self) -> np.ndarray:
        return self._out(self._j)

    def joint_velocities(self) -> np.ndarray:
        """Mean joint velocity over the last period [rad/s] (the command, unless clipped)."""
        return self._out(self._v)

    def camera_angles(self) -> np.ndarray:
        return self._out(self._alpha)

    def set_joint_velocities(self, u) -> None:
        self._u = self._in(u, (3,))

    def set_camera_velocities(self, w) -> None:
        self._w = self._in(w, (3,))

    # ----- NeckPlant ---------------------------------------------------------------------
    def neck_angle(self):
        """zeta [rad]: a float, or (B,) for a batch."""
        return float(self._zeta[0]) if self.batch is None else self._zeta.copy()

    def set_neck_velocity(self, w) -> None:
        self._w_neck = self._in(w, ())

    def capture(self, side: str, window=None, k: int = 1) -> Frame:
        """The marker centres the ``side`` camera reports (``latency_frames`` old, noisy as
        configured); no image. A window changes nothing: the whole view is reported. A batch's
        centres are (B,) arrays each."""
        e = ("left", "right").index(side)
        I = self._seen[0]
        if self.batch is None:
            I = I[0]
        return Frame(self.time, None, (0, 0),
                     {name: (I[..., m, e], I[..., m, 2 + e]) for m, name in enumerate(("hand", "target"))})

    def features_px(self, P: np.ndarray) -> np.ndarray:
        """The cameras' exact features of point P (3,) this period, (4,) [px]; of a batch, of
        the points P (B, 3), one per head, (B, 4) (computed once)."""
        P = np.asarray(P, dtype=float)
        if self.batch is None:
            return self._features_rows(P.reshape(1, 3))[0]
        return self._features_rows(P)

    def _features_rows(self, P: np.ndarray) -> np.ndarray:
        key = P.tobytes()
        if key not in self._features:
            self._features[key] = self.cameras.features_px(self, P)
        return self._features[key]

    def _centres(self) -> np.ndarray:
        """Centres seen now, (B, 2, 4) [px] (hand, target), with this period's noise (each
        episode's from its own generator)."""
        hand = self._features_rows(forward(self._j, self.geometry.Lu, self.geometry.Lf))
        target = (self._features_rows(self._target) if self._target is not None
                  else np.full(hand.shape, np.nan))
        I = np.stack([hand, target], axis=1)
        noisy = self._noise > 0
        if noisy.any():
            drawn = np.stack([r.normal(0.0, s, (2, 4)) if s > 0 else np.zeros((2, 4))
                              for r, s in zip(self._rngs, self._noise.tolist(), strict=True)])
            I = np.where(noisy[:, None, None], I + drawn, I)
        return I

    @property
    def noise_px(self):
        """The noise's standard deviation [px]: a float, or (B,) for a batch."""
        return float(self._noise[0]) if self.batch is None else self._noise.copy()

    # ----- GroundTruth -------------------------------------------------------------------
    def hand_position(self) -> np.ndarray:
        """Hand point of eq (1) [m], (3,) or (B, 3)."""
        return self._out(forward(self._j, self.geometry.Lu, self.geometry.Lf))

    def target_position(self) -> np.ndarray | None:
        return None if self._target is None else self._out(self._target)

    def _camera_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """The heads' camera poses ``(o_M_l, o_M_r)``, (B, 4, 4) each."""
        if self._poses is None:
            g = self.geometry
            if self.batch is None:  # one head: the single products (a batch's numbers, faster)
                one = neck_poses(stereo_poses(self._alpha[0], g.head, g.E), g.head, float(self._zeta[0]))
                self._poses = tuple(M[None] for M in one)
            else:
                self._poses = neck_poses(stereo_poses(self._alpha, g.head, g.E), g.head, self._zeta)
        return self._poses

    def project(self, side: str, P) -> np.ndarray:
        return self.cameras.project(self, side, P)

    def true_joint_angles(self) -> np.ndarray:
        return self._out(self._j)

    def true_camera_angles(self) -> np.ndarray:
        return self._out(self._alpha)
