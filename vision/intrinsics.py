"""Camera intrinsics from images of a planar grid of dots (``lvs calibrate-camera``).

Our dot search (:func:`lvs.vision.dot.find_dots`) finds the grid's dots in each image,
:func:`lvs.vision.grid.order_grid` orders them row by row, and OpenCV's ``calibrateCamera``
fits the intrinsics to the grid's known geometry (no home-made solver).

Model mapping, OpenCV to ViSP (:class:`lvs.model.camera.CameraParameters`):
``px = fx``, ``py = fy``, ``u0 = cx``, ``v0 = cy`` (both put pixel centres at integers).
Without distortion every OpenCV coefficient is held at 0 (ViSP's model without
distortion). With ``distortion`` only OpenCV's ``k1`` is fitted (``k2 = k3 = p1 = p2 = 0``):
``x_d = x (1 + k1 r^2)`` is ViSP's undistorted-to-distorted model, so ``kud = k1``; ViSP's
distorted-to-undistorted ``kdu`` (``x = x_d (1 + kdu r_d^2)``) is the least-squares
inverse of that map over the image's pixels.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from lvs.model.camera import CameraParameters
from lvs.vision.dot import find_dots
from lvs.vision.grid import GridError, grid_points, order_grid

__all__ = ["IntrinsicCalibration", "calibrate_intrinsics", "kdu_from_kud"]


@dataclass(frozen=True)
class IntrinsicCalibration:
    """The result: ViSP's ``px, py, u0, v0`` [px] (and ``kud, kdu``), the reprojection RMS
    ``rms_px`` over every dot of every image (and per image), the images, the resolution."""

    px: float
    py: float
    u0: float
    v0: float
    kud: float
    kdu: float
    rms_px: float
    rms_per_image_px: list[float]
    images: list[str]
    resolution: list[int]
    grid: list[int]
    spacing_mm: float
    distortion: bool

    @property
    def camera(self) -> CameraParameters:
        w, h = self.resolution
        return CameraParameters(self.px, self.py, self.u0, self.v0, w, h, self.kud, self.kdu)

    def save(self, path: str) -> None:
        """Write ``CAM.json`` atomically (temporary file and rename)."""
        tmp = f"{path}.tmp"
        with open(tmp, "w") as f:
            json.dump(asdict(self), f, indent=2)
            f.write("\n")
        os.replace(tmp, path)


def kdu_from_kud(kud: float, camera: CameraParameters, n: int = 41) -> float:
    """ViSP's ``kdu`` that best inverts ``x_d = x (1 + kud r^2)`` over the image (an
    ``n x n`` grid of pixels): ``min sum |x_d (1 + kdu r_d^2) - x|^2``, linear in ``kdu``."""
    if kud == 0.0:
        return 0.0
    uu, vv = np.meshgrid(np.linspace(0, camera.width - 1, n), np.linspace(0, camera.height - 1, n))
    xd = np.column_stack([(uu.ravel() - camera.u0) / camera.px, (vv.ravel() - camera.v0) / camera.py])
    x = xd.copy()
    for _ in range(50):  # undistort by fixed-point iteration: x = x_d / (1 + kud |x|^2)
        x = xd / (1.0 + kud * (x ** 2).sum(axis=1, keepdims=True))
    rd2 = (xd ** 2).sum(axis=1, keepdims=True)
    a = (xd * rd2).ravel()
    return float(a @ (x - xd).ravel() / (a @ a))


def calibrate_intrinsics(images: Sequence[str], cols: int, rows: int, spacing_mm: float,
                         distortion: bool = False) -> IntrinsicCalibration:
    """Fit the intrinsics to images of a ``cols x rows`` dot grid of pitch ``spacing_mm``.

    Raises
    ------
    ValueError
        An image that is unreadable, of another size, or where the grid is not found (the
        message names it and the number of dots found); fewer than 2 images.
    """
    if len(images) < 2:
        raise ValueError(f"calibrate-camera needs at least 2 images of the grid, got {len(images)}")
    obj = np.column_stack([grid_points(cols, rows, spacing_mm / 1000.0), np.zeros(cols * rows)])
    obj_pts, img_pts, size = [], [], None
    for path in images:
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"{path}: not a readable image")
        if size is None:
            size = (img.shape[1], img.shape[0])
        elif (img.shape[1], img.shape[0]) != size:
            raise ValueError(f"{path}: {img.shape[1]}x{img.shape[0]}, the others are {size[0]}x{size[1]}")
        dots = find_dots(img)
        try:
            ordered = order_grid(np.array([d.center for d in dots]).reshape(-1, 2), cols, rows)
        except GridError as exc:
            raise ValueError(f"{path}: {exc}; check --grid COLSxROWS and that the whole grid "
                             "is in view") from None
        obj_pts.append(obj.astype(np.float32))
        img_pts.append(ordered.astype(np.float32))
    flags = cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    if not distortion:
        flags |= cv2.CALIB_FIX_K1
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj_pts, img_pts, size, None, None, flags=flags)
    per_image = []
    for o, i, r, t in zip(obj_pts, img_pts, rvecs, tvecs, strict=True):
        p, _ = cv2.projectPoints(o, r, t, K, dist)
        per_image.append(float(np.sqrt(np.mean(np.sum((p[:, 0] - i) ** 2, axis=1)))))
    kud = float(dist.ravel()[0]) if distortion else 0.0
    cam = CameraParameters(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), size[0], size[1])
    return IntrinsicCalibration(cam.px, cam.py, cam.u0, cam.v0, kud, kdu_from_kud(kud, cam), float(rms),
                                per_image, [str(p) for p in images], [size[0], size[1]], [cols, rows],
                                float(spacing_mm), bool(distortion))
