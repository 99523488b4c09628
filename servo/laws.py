"""The two control laws: Linear Visual Servoing (eq 7/8) and the conventional scheme (eq 14).

Both are blocks with the same per-period input, a :class:`lvs.servo.task.Measurement`, and the
same two methods, ``error(m)`` and ``control(m, lambda_) -> u`` (joint velocities (3,)
[rad/s], linear in ``lambda_``); :class:`lvs.servo.task.ServoTask` adds gain, saturation and
the joint-limit guard.

* :class:`LinearVS` uses the image features alone: ``u = -lambda R e_V`` with
  ``e_V = V_hand - V_target`` from eq (4), in which the camera angles cancel. It never reads
  ``m.camera_angles`` or ``m.joints``.
* :class:`ConventionalVS` uses what it *believes*: image Jacobian from believed head
  position, baseline and focal length and the *measured* camera angles; robot Jacobian
  from believed link lengths and the *measured* joints. :class:`Miscalibration` changes
  only those beliefs.

Planar laws (the paper's experiments, arm in the level plane) command (j1, j2) and leave
``u[0] = 0``; 3-D laws command all three joints.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from lvs.calibration.online import OnlineForwardMap
from lvs.model.binocular import Form, binocular_error
from lvs.model.camera import CameraParameters, normalise_features, stereo_poses, to_camera
from lvs.model.geometry import Geometry, GeometryError
from lvs.model.kinematics import forward, jacobian
from lvs.servo.task import Measurement, ServoInputError

__all__ = ["lvs_law", "LinearVS", "cvs_law", "triangulate",
           "stereo_image_jacobian", "Miscalibration", "MiscalibrationError",
           "parse_miscalibration", "ConventionalVS", "OnlineLVS"]


def _embed(u_sub: np.ndarray) -> np.ndarray:
    """(j1, j2) velocities -> (0, j1, j2); a 3-vector is returned as it is."""
    u_sub = np.asarray(u_sub, dtype=float)
    if u_sub.ndim == 2:  # a batch (B, 2) or (B, 3)
        return u_sub if u_sub.shape[1] == 3 else np.concatenate([np.zeros((len(u_sub), 1)), u_sub], 1)
    if u_sub.shape != (2,):
        return u_sub
    u = np.empty(3)
    u[0], u[1:] = 0.0, u_sub
    return u


def normalised(m: Measurement, camera: CameraParameters) -> tuple[np.ndarray, np.ndarray]:
    """Hand and target features of ``m`` in ``camera``'s normalised coordinates
    (:func:`lvs.model.camera.normalise_features`), shape (4,) each, computed once per
    measurement and camera: a period's law and gaze read the same pair (do not modify it)."""
    memo = m._normalised
    if memo is None or memo[0] is not camera:
        memo = (camera, normalise_features(m.I_hand_px, camera), normalise_features(m.I_target_px, camera))
        object.__setattr__(m, "_normalised", memo)
    return memo[1], memo[2]


# ----- L-VS ------------------------------------------------------------------------------
def lvs_law(R: np.ndarray, e_V: np.ndarray, lambda_: float) -> np.ndarray:
    """Eq (7): Linear Visual Servoing, ``u = -lambda R (V - V_d) = -lambda R e_V``.

    Parameters
    ----------
    R : array_like, shape (n, m)
        Map from binocular to joint space [rad/rad]; planar (2, 2): (gamma, theta) ->
        (j1, j2); 3-D (3, 3). With ``e_V`` the pixel difference ``I - I_d`` (4,) and
        ``R = R_px`` of shape (n, 4) this is eq (8), ``u = -lambda R T (I - I_d)``.
    e_V : array_like, shape (m,)
    lambda_ : float
        Gain [1/s].

    Returns
    -------
    ndarray, shape (n,)
        Joint velocities [rad/s]; a batch of errors (B, m) gives (B, n), each row the single
        product's numbers (stacked products).
    """
    e_V = np.asarray(e_V, dtype=float)
    if e_V.ndim == 2:
        return -lambda_ * np.matmul(np.asarray(R, dtype=float), e_V[..., None])[..., 0]
    return -lambda_ * (np.asarray(R, dtype=float) @ e_V)


class LinearVS:
    """L-VS, eq (7)/(8): joint velocities from R and the image features alone.

    Parameters
    ----------
    R : array_like, shape (2, 2) or (3, 3), optional if ``R_px`` is given
        Binocular -> joint map of eq (5) [rad/rad] (``lvs.calibration.design.model_fit(g).R``
        for the model-based planar map, or a learned one).
    C : array_like, optional
        Intercept of eq (5); kept with the map, not used by the law (it cancels in e_V).
    form : {"atan", "linear"}
        Eq (4) with ``arctan(x)`` (exact in the epipolar plane) or ``x`` (the paper's).
    R_px : array_like, shape (2, 4) or (3, 4), optional
        Eq (8)'s ``R T`` acting directly on pixel differences (linear form only). Then
        ``error`` is ``I_hand_px - I_target_px`` (4,) [px] and no camera is needed.
    camera : CameraParameters, optional
        Intrinsics for pixel -> normalised coordinates (required unless ``R_px``).

    Notes
    -----
    ``error`` and ``control`` read only ``m.I_hand_px`` and ``m.I_target_px``. Both take a batch
    of measurements (``batched``): a row whose features are not finite gets a NaN error.
    """

    batched = True
    lost_reason = "L-VS: a hand or target feature is not finite (feature lost)"

    def __init__(self, R: np.ndarray | None = None, C: np.ndarray | None = None,
                 form: Form = "atan", R_px: np.ndarray | None = None,
                 camera: CameraParameters | None = None) -> None:
        if form not in ("atan", "linear"):
            raise ValueError(f"LinearVS: form must be 'linear' or 'atan', got {form!r}")
        if R_px is not None:
            if form != "linear":
                raise ValueError("LinearVS: R_px acts on pixel differences, which is the linear "
                                 "form of eq (4); use form='linear' or give R and a camera")
            R_px = np.asarray(R_px, dtype=float)
            if R_px.shape not in ((2, 4), (3, 4)):
                raise ValueError(f"LinearVS: R_px must be (2, 4) or (3, 4), got {R_px.shape}")
        else:
            if R is None or camera is None:
                raise ValueError("LinearVS: give R and a camera (or R_px for pixel differences)")
            R = np.asarray(R, dtype=float)
            if R.shape not in ((2, 2), (3, 3)):
                raise ValueError(f"LinearVS: R must be (2, 2) planar or (3, 3), got {R.shape}")
        for name, a in (("R", R), ("R_px", R_px)):
            if a is not None and not np.all(np.isfinite(a)):
                raise ValueError(f"LinearVS: {name} has non-finite entries")
        self.R = R
        self.C = None if C is None else np.asarray(C, dtype=float)
        self.form = form
        self.R_px = R_px
        self.camera = camera
        self.planar = (R_px if R_px is not None else R).shape[0] == 2
        self.error_size = 4 if R_px is not None else (2 if self.planar else 3)

    def reset(self) -> None:
        """L-VS keeps no state."""

    def error(self, m: Measurement) -> np.ndarray:
        """``e_V = V_hand - V_target`` from eq (4) without camera angles [rad], shape (2,)
        planar or (3,); with ``R_px``, ``I_hand_px - I_target_px`` (4,) [px]."""
        if m.batch is None and not m.features_finite:
            raise ServoInputError(self.lost_reason)
        if self.R_px is not None:
            return m.I_hand_px - m.I_target_px
        e_V = binocular_error(*normalised(m, self.camera), self.form)
        return e_V[..., :2] if self.planar else e_V

    def control(self, m: Measurement, lambda_: float, e: np.ndarray | None = None) -> np.ndarray:
        """Eq (7)/(8): ``u = -lambda R e_V`` (or ``-lambda R_px (I - I_d)``), shape (3,);
        ``e``: :meth:`error` of ``m`` if the caller has it already."""
        R = self.R_px if self.R_px is not None else self.R
        return _embed(lvs_law(R, self.error(m) if e is None else e, lambda_))


# ----- C-VS ------------------------------------------------------------------------------
def cvs_law(J_R: np.ndarray, J_I: np.ndarray, e_I: np.ndarray, lambda_: float) -> np.ndarray:
    """Eq (14): ``u = -lambda J_R^-1 J_I^+ (I - I_d)``.

    Parameters
    ----------
    J_R : array_like, shape (n, n)
        Robot Jacobian d(hand position)/d(joints) [m/rad]; planar: rows (x, z), columns
        (j1, j2).
    J_I : array_like, shape (4, n)
        Image Jacobian dI/d(hand position) [1/m], columns matching J_R's rows.
    e_I : array_like, shape (4,)
        ``I - I_d``, normalised image features.
    lambda_ : float

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ServoInputError
        If J_R is singular (the arm stretched or folded).
    """
    v = np.linalg.pinv(np.asarray(J_I, dtype=float), rcond=1e-6) @ np.asarray(e_I, dtype=float)
    try:
        return -lambda_ * np.linalg.solve(np.asarray(J_R, dtype=float), v)
    except np.linalg.LinAlgError:
        raise ServoInputError("C-VS: the robot Jacobian is singular here") from None


def triangulate(o_M_l: np.ndarray, o_M_r: np.ndarray, xy_l: np.ndarray,
                xy_r: np.ndarray) -> np.ndarray:
    """Point of Sigma_0 nearest to both viewing rays (midpoint of their common normal).

    Parameters
    ----------
    o_M_l, o_M_r : ndarray, shape (4, 4)
        Camera poses in Sigma_0 (:func:`lvs.model.camera.stereo_poses`).
    xy_l, xy_r : array_like, shape (2,)
        Normalised image coordinates of the point in each camera.

    Returns
    -------
    ndarray, shape (3,) [m]

    Raises
    ------
    ServoInputError
        If the rays are (nearly) parallel or the point is not in front of both cameras.
    """
    o_l, o_r = o_M_l[:3, 3], o_M_r[:3, 3]
    d_l = o_M_l[:3, :3] @ np.array([xy_l[0], xy_l[1], 1.0])
    d_r = o_M_r[:3, :3] @ np.array([xy_r[0], xy_r[1], 1.0])
    A = np.column_stack([d_l, -d_r])
    AtA = A.T @ A
    if np.linalg.cond(AtA) > 1e12:
        raise ServoInputError("C-VS: the two viewing rays are parallel; cannot triangulate")
    s, t = np.linalg.solve(AtA, A.T @ (o_r - o_l))
    if not (s > 0 and t > 0):
        raise ServoInputError("C-VS: the triangulated point is behind a camera")
    return 0.5 * (o_l + s * d_l + o_r + t * d_r)


def stereo_image_jacobian(o_M_l: np.ndarray, o_M_r: np.ndarray, I: np.ndarray,
                          P: np.ndarray) -> np.ndarray:
    """Image Jacobian of a stereo point feature, ``dI/dP``, shape (4, 3), rows
    ``(x^L, x^R, y^L, y^R)``, columns the point's velocity in Sigma_0 [1/m].

    Per camera, the translation part of the point-feature interaction matrix,
    ``L_x = [-1/Z, 0, x/Z]``, ``L_y = [0, -1/Z, y/Z]``, is for a *camera* moving past a
    still point; a point moving past a still camera has the opposite sign, and its velocity
    is rotated into the camera frame by ``c_R_0 = o_R_c^T``:
    ``dx/dP = -L_x c_R_0``. x, y are the measured features, Z the depth of P in that camera.
    """
    J = np.empty((4, 3))
    for k, o_M_c in enumerate((o_M_l, o_M_r)):
        c_R_o = o_M_c[:3, :3].T
        Z = float(to_camera(o_M_c, P)[2])
        x, y = I[k], I[2 + k]
        J[k] = -np.array([-1 / Z, 0.0, x / Z]) @ c_R_o
        J[2 + k] = -np.array([0.0, -1 / Z, y / Z]) @ c_R_o
    return J


class MiscalibrationError(ValueError):
    """A ``--miscalibrate KEY=VALUE`` that cannot be applied."""


def _numbers(value: str, n_allowed: tuple[int, ...], key: str, example: str) -> tuple[float, ...]:
    try:
        parts = tuple(float(p) for p in value.split(","))
    except ValueError:
        parts = ()
    if len(parts) not in n_allowed or not all(math.isfinite(p) for p in parts):
        raise MiscalibrationError(f"--miscalibrate {key}={value}: expected "
                                  f"{' or '.join(str(n) for n in n_allowed)} comma-separated "
                                  f"number(s), for example {key}={example}")
    return parts


@dataclass(frozen=True)
class Miscalibration:
    """What C-VS believes wrongly (all zero / False: C-VS knows the true system).

    Attributes
    ----------
    camera_position : tuple of 3 float
        Offset of the believed head (baseline centre) position [m].
    baseline_pct, focal_pct, link_pct : float
        Relative error of the believed baseline, focal length (px and py) and both link
        lengths [%]: believed = true * (1 + pct/100).
    camera_angle : tuple of 3 float
        Offset added to the angle readings (alpha_L, alpha_R, alpha_D) [rad].
    camera_angles_frozen : bool
        Angles not measured: C-VS keeps the first reading (plus any offset).
    """

    camera_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    baseline_pct: float = 0.0
    focal_pct: float = 0.0
    camera_angle: tuple[float, float, float] = (0.0, 0.0, 0.0)
    link_pct: float = 0.0
    camera_angles_frozen: bool = False

    def believed_geometry(self, g: Geometry) -> Geometry:
        """The geometry C-VS believes: head moved, baseline, focal and links scaled."""
        try:
            return dataclasses.replace(
                g, W=g.W + self.camera_position[0], K=g.K + self.camera_position[1],
                G=g.G + self.camera_position[2],
                baseline=g.baseline * (1 + self.baseline_pct / 100),
                focal=g.focal * (1 + self.focal_pct / 100),
                Lu=g.Lu * (1 + self.link_pct / 100), Lf=g.Lf * (1 + self.link_pct / 100))
        except GeometryError as exc:
            raise MiscalibrationError(f"--miscalibrate: {exc}") from None

    def believed_camera(self, camera: CameraParameters) -> CameraParameters:
        """The intrinsics C-VS believes: px, py scaled by the focal error."""
        k = 1 + self.focal_pct / 100
        return dataclasses.replace(camera, px=camera.px * k, py=camera.py * k)

    def to_cli_dict(self) -> dict[str, object]:
        """The knobs under their command-line names (mm, %, deg)."""
        return {"camera_position_mm": [round(v * 1e3, 6) for v in self.camera_position],
                "baseline_pct": self.baseline_pct, "focal_pct": self.focal_pct,
                "camera_angle_deg": [round(math.degrees(v), 6) for v in self.camera_angle],
                "link_pct": self.link_pct,
                "camera_angles": "frozen" if self.camera_angles_frozen else "measured"}


_MISCAL_KEYS = ("camera_position_mm", "baseline_pct", "focal_pct", "camera_angle_deg",
                "link_pct", "camera_angles")


def parse_miscalibration(items: list[str]) -> Miscalibration:
    """Parse ``--miscalibrate KEY=VALUE`` strings into a :class:`Miscalibration`.

    Keys: ``camera_position_mm=D`` (same offset on x, y, z) or ``=X,Y,Z``;
    ``baseline_pct=P``; ``focal_pct=P``; ``link_pct=P`` (P > -100);
    ``camera_angle_deg=D`` (same offset on both pans and the tilt) or ``=L,R,D``;
    ``camera_angles=frozen|measured``.

    Raises
    ------
    MiscalibrationError
        One line naming the bad key or value and an example.
    """
    kw: dict[str, object] = {}
    for item in items:
        if "=" not in item:
            raise MiscalibrationError(f"--miscalibrate {item!r}: expected KEY=VALUE, for example "
                                      "baseline_pct=5")
        key, value = (s.strip() for s in item.split("=", 1))
        if key not in _MISCAL_KEYS:
            raise MiscalibrationError(f"--miscalibrate {key}: unknown key; known keys: "
                                      f"{', '.join(_MISCAL_KEYS)}")
        if key == "camera_position_mm":
            v = _numbers(value, (1, 3), key, "10 or 10,0,-5")
            kw["camera_position"] = tuple(x * 1e-3 for x in (v * 3 if len(v) == 1 else v))
        elif key == "camera_angle_deg":
            v = _numbers(value, (1, 3), key, "2 or 2,2,0")
            kw["camera_angle"] = tuple(math.radians(x) for x in (v * 3 if len(v) == 1 else v))
        elif key == "camera_angles":
            if value not in ("frozen", "measured"):
                raise MiscalibrationError(f"--miscalibrate camera_angles={value}: expected "
                                          "'frozen' or 'measured'")
            kw["camera_angles_frozen"] = value == "frozen"
        else:
            (p,) = _numbers(value, (1,), key, "5")
            if not p > -100:
                raise MiscalibrationError(f"--miscalibrate {key}={value}: must be above -100 %")
            kw[key] = p
    return Miscalibration(**kw)


class ConventionalVS:
    """C-VS, eq (14), from believed geometry and measured angles.

    Parameters
    ----------
    geometry : Geometry
        The true hand-eye system (what an exact calibration would believe).
    camera : CameraParameters
        The true intrinsics.
    planar : bool
        Command (j1, j2) only, hand motion in its arm plane (rows x, z); else all joints.
    miscalibration : Miscalibration
        What is believed wrongly; applied to ``geometry`` and ``camera`` here, once.
    depth : {"stereo", "kinematic"}
        Where the hand's depth in the image Jacobian comes from: triangulation of the
        measured features in the believed camera poses (default), or the believed forward
        kinematics at the joint readings. With "stereo" a wrong head *position* changes
        nothing (a common translation of both believed cameras moves the triangulated point
        with them, so every depth and J_I stay the same); with "kinematic" it does.

    Notes
    -----
    Per period: normalised features from the believed intrinsics; camera poses from the
    believed head and baseline and the angle readings (plus the offset; or the first
    reading when frozen); the hand's depth by triangulation in those poses (or ``depth``);
    :func:`stereo_image_jacobian`; the robot Jacobian at the joint readings with the
    believed links; then :func:`cvs_law`. ``error`` is ``I_hand - I_target``, normalised,
    shape (4,).
    """

    error_size = 4

    def __init__(self, geometry: Geometry, camera: CameraParameters, planar: bool = True,
                 miscalibration: Miscalibration | None = None, depth: str = "stereo") -> None:
        if depth not in ("stereo", "kinematic"):
            raise ValueError(f"ConventionalVS: depth must be 'stereo' or 'kinematic', got {depth!r}")
        self.depth = depth
        self.miscalibration = miscalibration or Miscalibration()
        self.geometry = self.miscalibration.believed_geometry(geometry)
        self.camera = self.miscalibration.believed_camera(camera)
        self.planar = bool(planar)
        self._frozen: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the frozen angle reading."""
        self._frozen = None

    def believed_angles(self, m: Measurement) -> np.ndarray:
        """Camera angles C-VS uses this period [rad], shape (3,)."""
        reading = m.camera_angles
        if self.miscalibration.camera_angles_frozen:
            if self._frozen is None and np.all(np.isfinite(reading)):
                self._frozen = reading.copy()
            reading = self._frozen if self._frozen is not None else reading
        alpha = reading + np.asarray(self.miscalibration.camera_angle)
        if not np.all(np.isfinite(alpha)):
            raise ServoInputError("C-VS: camera angle readings are missing (NaN)")
        return alpha

    def error(self, m: Measurement) -> np.ndarray:
        """``I - I_d`` in believed normalised coordinates, shape (4,)."""
        if not m.features_finite:
            raise ServoInputError("C-VS: a hand or target feature is not finite (feature lost)")
        return (normalise_features(m.I_hand_px, self.camera)
                - normalise_features(m.I_target_px, self.camera))

    def jacobians(self, m: Measurement) -> tuple[np.ndarray, np.ndarray]:
        """Believed ``J_R`` (3, 3) and ``J_I`` (4, 3) at this period's readings."""
        if not np.all(np.isfinite(m.joints)):
            raise ServoInputError("C-VS: joint readings are missing (NaN)")
        g = self.geometry
        o_M_l, o_M_r = stereo_poses(self.believed_angles(m), g.head, g.E)
        I = normalise_features(m.I_hand_px, self.camera)
        P = (triangulate(o_M_l, o_M_r, I[[0, 2]], I[[1, 3]]) if self.depth == "stereo"
             else forward(m.joints, g.Lu, g.Lf))
        return jacobian(m.joints, g.Lu, g.Lf), stereo_image_jacobian(o_M_l, o_M_r, I, P)

    def control(self, m: Measurement, lambda_: float, e: np.ndarray | None = None) -> np.ndarray:
        """Eq (14), shape (3,); planar: ``u[0] = 0``. ``e``: :meth:`error` of ``m`` if the caller
        has it already."""
        e = self.error(m) if e is None else e
        J_R, J_I = self.jacobians(m)
        if self.planar:
            return _embed(cvs_law(J_R[np.ix_([0, 2], [1, 2])], J_I[:, [0, 2]], e, lambda_))
        return cvs_law(J_R, J_I, e, lambda_)


class OnlineLVS:
    """L-VS, eq (7) ``u = -lambda R e_V``, with R learned online from the loop's increments.

    Parameters
    ----------
    learner : OnlineForwardMap
        Holds the forward map and its guards; its :attr:`~OnlineForwardMap.R` is used.
    camera : CameraParameters
        Intrinsics for pixel -> normalised coordinates.
    form : {"atan", "linear"}
        Eq (4)'s image part.

    Notes
    -----
    Reads only ``m.I_hand_px``, ``m.I_target_px`` and ``m.joints`` (the encoders the
    learner needs; no camera angle).
    """

    def __init__(self, learner: OnlineForwardMap, camera: CameraParameters, form: Form = "atan") -> None:
        self.learner = learner
        self._lvs = LinearVS(R=self._law_R(), camera=camera, form=form)
        self.planar, self.error_size = self._lvs.planar, self._lvs.error_size

    def _law_R(self) -> np.ndarray:
        R = self.learner.R
        return R[1:, :2] if self.learner.dims == "planar" else R

    def reset(self) -> None:
        """A new episode: no increment spans two; the learned map stays."""
        self.learner.reset()

    def error(self, m: Measurement) -> np.ndarray:
        """``e_V`` of :meth:`lvs.servo.laws.LinearVS.error`."""
        return self._lvs.error(m)

    def control(self, m: Measurement, lambda_: float, e: np.ndarray | None = None) -> np.ndarray:
        """Feed ``(m.joints, e_V)`` to the learner, then eq (7) with its current R, shape (3,)."""
        e = self.error(m) if e is None else e
        self.learner.observe(m.joints, e)
        self._lvs.R = self._law_R()
        return self._lvs.control(m, lambda_, e)
