"""Pinhole camera in ViSP's terms, and the pan-tilt stereo head model.

Camera parameters ``px, py, u0, v0``: focal lengths in pixels and principal point.
Pixel -> normalised metre: ``x = (u - u0)/px``, ``y = (v - v0)/py``; and back.

Pixel convention: (u, v) with u to the right and v down, pixel *centres* at integer
coordinates, so the top-left pixel's centre is (0, 0) and a symmetric frustum's optical
axis meets the image at ``u0 = (width - 1)/2``, ``v0 = (height - 1)/2``. This is OpenCV's
convention; ViSP's ``vpImagePoint(i, j)`` is (row, column) = (v, u), the other order.
Every array here is (u, v) unless a name says ``ij``.

Camera frame: x right, y down, z along the optical axis (as Sigma_0 itself).

Radial distortion, ViSP's two one-coefficient models: ``kud`` maps undistorted to
distorted, ``u = u0 + px x (1 + kud r^2)`` with ``r^2 = x^2 + y^2`` (:meth:`meter_to_pixel`);
``kdu`` maps distorted to undistorted, ``x = (u - u0)/px (1 + kdu r_d^2)`` with
``r_d^2 = ((u - u0)/px)^2 + ((v - v0)/py)^2`` (:meth:`pixel_to_meter`). Both 0 by default.
A ``CAM.json`` (``lvs calibrate-camera``) holds ``px, py, u0, v0`` [px], ``kud, kdu``,
``resolution`` [w, h] (:meth:`CameraParameters.from_json`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraParameters", "stereo_poses", "to_camera", "project", "normalise_features"]


@dataclass(frozen=True)
class CameraParameters:
    """Intrinsics ``px, py, u0, v0`` [px], image size ``width, height`` [px] and ViSP's
    radial distortion coefficients ``kud``, ``kdu`` (module docstring)."""

    px: float
    py: float
    u0: float
    v0: float
    width: int
    height: int
    kud: float = 0.0
    kdu: float = 0.0

    @classmethod
    def from_json(cls, path: str) -> CameraParameters:
        """Read a ``CAM.json`` (``px, py, u0, v0``, ``resolution`` [w, h], optional ``kud, kdu``).

        Raises
        ------
        ValueError
            Missing keys or non-positive focal lengths (the message names the file).
        OSError
            The file cannot be read.
        """
        where = f"camera file {path}"
        if os.path.isdir(path):
            raise ValueError(f"{where}: is a directory; give the CAM.json of lvs calibrate-camera")
        try:
            with open(path, encoding="utf-8") as f:
                d = json.load(f, parse_constant=lambda c: math.nan)
        except UnicodeDecodeError:
            raise ValueError(f"{where}: not a text (JSON) file; give the CAM.json of lvs "
                             "calibrate-camera") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"{where}: not a JSON camera file ({exc.msg})") from None
        return cls.from_json_dict(d, where)

    @classmethod
    def from_json_dict(cls, d, where: str = "camera") -> CameraParameters:
        """Check a CAM.json object, key by key: numbers (not true/false), finite, in range.

        ``px, py`` in (0, 100 w], ``u0`` in [0, w - 1], ``v0`` in [0, h - 1], ``resolution``
        two whole numbers 16..8192, ``kud, kdu`` in [-5, 5] (the normalised radius of a
        320x240 image's corner is about 0.3: larger coefficients fold the image)."""
        if not isinstance(d, dict):
            raise ValueError(f"{where}: not a JSON object; give the CAM.json of lvs calibrate-camera")
        missing = [k for k in ("px", "py", "u0", "v0", "resolution") if k not in d]
        if missing:
            raise ValueError(f"{where}: a camera file needs px, py, u0, v0 and resolution [w, h]; "
                             f"lacks {', '.join(missing)}")

        def num(key: str, default: float | None = None) -> float:
            v = d.get(key, default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{where}: {key} is {json.dumps(v)}, expected a finite number")
            return float(v)

        res = d["resolution"]
        if (not isinstance(res, list) or len(res) != 2
                or any(isinstance(x, bool) or not isinstance(x, int) or not 16 <= x <= 8192 for x in res)):
            raise ValueError(f"{where}: resolution is {json.dumps(res)}, expected [w, h], whole "
                             "numbers from 16 to 8192")
        w, h = res
        cam = cls(num("px"), num("py"), num("u0"), num("v0"), w, h, num("kud", 0.0), num("kdu", 0.0))
        for key, lo, hi in (("px", 1e-9, 100.0 * w), ("py", 1e-9, 100.0 * h), ("u0", 0.0, w - 1.0),
                            ("v0", 0.0, h - 1.0), ("kud", -5.0, 5.0), ("kdu", -5.0, 5.0)):
            v = getattr(cam, key)
            if not lo <= v <= hi:
                raise ValueError(f"{where}: {key} = {v:g} is out of range {max(lo, 0):g} to {hi:g} for a "
                                 f"{w}x{h} image; re-run lvs calibrate-camera")
        return cam

    @classmethod
    def from_sensor(cls, focal: float, sensor: tuple[float, float],
                    resolution: tuple[int, int]) -> CameraParameters:
        """From focal length [m], sensor size (w, h) [m] and resolution (w, h) [px].

        ``px = focal * width / sensor_w``; principal point at the image centre.
        """
        w, h = resolution
        return cls(px=focal * w / sensor[0], py=focal * h / sensor[1],
                   u0=(w - 1) / 2, v0=(h - 1) / 2, width=int(w), height=int(h))

    @classmethod
    def from_fov(cls, hfov: float, resolution: tuple[int, int]) -> CameraParameters:
        """From the full horizontal field of view [rad], square pixels."""
        w, h = resolution
        px = 0.5 * w / math.tan(0.5 * hfov)
        return cls(px=px, py=px, u0=(w - 1) / 2, v0=(h - 1) / 2, width=int(w), height=int(h))

    def to_dict(self) -> dict:
        """``px, py, u0, v0, width, height``, and ``kud, kdu`` only when not 0 (the form run
        logs and maps store)."""
        d = {"px": float(self.px), "py": float(self.py), "u0": float(self.u0), "v0": float(self.v0),
             "width": int(self.width), "height": int(self.height)}
        d.update({k: float(getattr(self, k)) for k in ("kud", "kdu") if getattr(self, k)})
        return d

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix mapping normalised (x, y, 1) to (u, v, 1)."""
        return np.array([[self.px, 0, self.u0], [0, self.py, self.v0], [0, 0, 1.0]])

    def pixel_to_meter(self, uv: np.ndarray) -> np.ndarray:
        """(u, v) [px], shape (..., 2) -> normalised (x, y), shape (..., 2)
        (``x = (u - u0)/px (1 + kdu r_d^2)``)."""
        uv = np.asarray(uv, dtype=float)
        xy = np.stack([(uv[..., 0] - self.u0) / self.px, (uv[..., 1] - self.v0) / self.py], axis=-1)
        if self.kdu:
            xy = xy * (1.0 + self.kdu * (xy ** 2).sum(axis=-1, keepdims=True))
        return xy

    def meter_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Normalised (x, y), shape (..., 2) -> (u, v) [px], shape (..., 2)
        (``u = u0 + px x (1 + kud r^2)``)."""
        xy = np.asarray(xy, dtype=float)
        if self.kud:
            xy = xy * (1.0 + self.kud * (xy ** 2).sum(axis=-1, keepdims=True))
        return np.stack([xy[..., 0] * self.px + self.u0, xy[..., 1] * self.py + self.v0],
                        axis=-1)


def stereo_poses(alpha: np.ndarray, head: np.ndarray, E: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses of the left and right cameras of the pan-tilt head in Sigma_0.

    The common tilt ``alpha_D`` turns both cameras about the baseline (x) axis, each pan
    about its camera's own y axis; both axes pass through the optical centre, which
    therefore stays at ``head -+ (E, 0, 0)``. Rotation of a camera:
    ``0_R_c = Rx(-alpha_D) @ Ry(alpha)`` (positive pan turns the optical axis to +x,
    positive tilt to +y, down).

    Parameters
    ----------
    alpha : array_like, shape (3,)
        (alpha_L, alpha_R, alpha_D) [rad].
    head : array_like, shape (3,)
        Baseline centre [m].
    E : float
        Half baseline [m].

    Returns
    -------
    o_M_l, o_M_r : ndarray, shape (4, 4)
        Homogeneous poses (camera frame in Sigma_0), ViSP's ``aMb`` naming.
    """
    if np.ndim(alpha) > 1:  # a batch of heads, (..., 3): the same entries, (..., 4, 4) each
        return _stereo_poses_batch(np.asarray(alpha, dtype=float), head, E)
    aL, aR, aD = (float(a) for a in alpha)
    hx, hy, hz = (float(h) for h in head)
    cd, sd = math.cos(aD), math.sin(aD)
    poses = []
    for a, sign in ((aL, -1.0), (aR, 1.0)):
        ca, sa = math.cos(a), math.sin(a)
        # 0_R_c = Rx @ Ry with Rx = [[1, 0, 0], [0, cd, sd], [0, -sd, cd]] and Ry = [[ca, 0, sa],
        # [0, 1, 0], [-sa, 0, ca]], each entry the product's sum of three terms: the same numbers
        # as numpy's product, signed zeros included, without its call (docs/decisions.md, Model)
        poses.append(np.array([
            [ca + 0.0 * 0.0 + 0.0 * -sa, 0.0 + 0.0 + 0.0, sa + 0.0 * 0.0 + 0.0 * ca,
             hx + sign * E],
            [0.0 * ca + cd * 0.0 + sd * -sa, 0.0 * 0.0 + cd + sd * 0.0, 0.0 * sa + cd * 0.0 + sd * ca,
             hy + 0.0],
            [0.0 * ca + -sd * 0.0 + cd * -sa, 0.0 * 0.0 - sd + cd * 0.0, 0.0 * sa + -sd * 0.0 + cd * ca,
             hz + 0.0],
            [0.0, 0.0, 0.0, 1.0]]))
    return poses[0], poses[1]


def _stereo_poses_batch(alpha: np.ndarray, head: np.ndarray, E: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`stereo_poses` of a batch of camera angles (..., 3): poses (..., 4, 4), each entry
    the same sum of products as the single head's (np.cos and np.sin give math's numbers)."""
    hx, hy, hz = (float(h) for h in head)
    aD = alpha[..., 2]
    cd, sd = np.cos(aD), np.sin(aD)
    poses = []
    for a, sign in ((alpha[..., 0], -1.0), (alpha[..., 1], 1.0)):
        ca, sa = np.cos(a), np.sin(a)
        M = np.zeros(alpha.shape[:-1] + (4, 4))
        M[..., 0, 0], M[..., 0, 1] = ca + 0.0 * 0.0 + 0.0 * -sa, 0.0 + 0.0 + 0.0
        M[..., 0, 2], M[..., 0, 3] = sa + 0.0 * 0.0 + 0.0 * ca, hx + sign * E
        M[..., 1, 0], M[..., 1, 1] = 0.0 * ca + cd * 0.0 + sd * -sa, 0.0 * 0.0 + cd + sd * 0.0
        M[..., 1, 2], M[..., 1, 3] = 0.0 * sa + cd * 0.0 + sd * ca, hy + 0.0
        M[..., 2, 0], M[..., 2, 1] = 0.0 * ca + -sd * 0.0 + cd * -sa, 0.0 * 0.0 - sd + cd * 0.0
        M[..., 2, 2], M[..., 2, 3] = 0.0 * sa + -sd * 0.0 + cd * ca, hz + 0.0
        M[..., 3, 3] = 1.0
        poses.append(M)
    return poses[0], poses[1]


def to_camera(o_M_c: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Sigma_0 points P, shape (..., 3), in the frame of a camera posed at ``o_M_c`` (4, 4):
    ``c_P = o_R_c^T (P - o_t_c)``, shape (..., 3) [m] (x right, y down, z the depth). A batch
    of poses (..., 4, 4) takes a batch of points (..., 3), one each."""
    if o_M_c.ndim > 2:  # stacked products: each one the single product's numbers
        d = np.asarray(P, dtype=float) - o_M_c[..., :3, 3]
        return np.matmul(d[..., None, :], o_M_c[..., :3, :3])[..., 0, :]
    return (np.asarray(P, dtype=float) - o_M_c[:3, 3]) @ o_M_c[:3, :3]


def project(o_M_c: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Normalised image coordinates ``(x, y) = (X/Z, Y/Z)`` of Sigma_0 points P, shape (..., 3)
    -> (..., 2), where ``(X, Y, Z)`` is P in the camera frame (:func:`to_camera`); pixels are
    :meth:`CameraParameters.meter_to_pixel` of them."""
    Pc = to_camera(o_M_c, P)
    return Pc[..., :2] / Pc[..., 2:3]


def normalise_features(I_px: np.ndarray, camera: CameraParameters) -> np.ndarray:
    """(X^L, X^R, Y^L, Y^R) [px], shape (..., 4) -> normalised (x^L, x^R, y^L, y^R) of eq (8):
    each eye's (u, v) through :meth:`CameraParameters.pixel_to_meter`,
    ``x = (u - u0)/px (1 + kdu r_d^2)``, ``y = (v - v0)/py (1 + kdu r_d^2)``."""
    I = np.asarray(I_px, dtype=float)
    xy = camera.pixel_to_meter(np.stack([I[..., :2], I[..., 2:]], axis=-1))  # (..., eye, (x, y))
    return np.concatenate([xy[..., 0], xy[..., 1]], axis=-1)
