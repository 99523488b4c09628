"""Every capture of a simulated plant through the imaging model of :mod:`lvs.model.imaging`.

:class:`ImagedPlant` wraps a :class:`lvs.plant.sim.HandEyeSim` (any renderer: the compiled
windows, TinyRenderer, EGL; windows and full frames alike) and passes everything through but
:meth:`ImagedPlant.capture` and :meth:`ImagedPlant.project`. :func:`imaged` wraps only when the
model is not :data:`lvs.model.imaging.IDEAL`: on the ideal path there is no wrapper at all, and
the capture is today's, bit for bit.

One capture of the pixels ``(u0, v0, w, h)`` of the true (distorted) image:

1. each pixel centre ``(u, v)`` becomes its undistorted pixel (``kud``,
   :func:`lvs.model.imaging.undistort`), and the window that bounds them (a margin of 2 px) is
   what the renderer draws, at the readout's ``k``;
2. that window is drawn at each sub-frame time of the exposure (the arm, cameras and neck at
   ``q + q' s``, :meth:`lvs.plant.sim.HandEyeSim.posed_at`) and the draws averaged;
3. with a backdrop, the pixels left at the renderer's clear colour take the backdrop's colour
   (:func:`lvs.model.imaging.background_at_infinity`; pixels partly covered keep their mix with
   the clear colour, a rim of at most one pixel);
4. it is sampled (bilinear) at the undistorted pixels of step 1, multiplied by the vignetting
   factor, and passed through the sensor (:meth:`lvs.model.imaging.Imaging.sensor`), drawing
   from the plant's own seeded generator.

A full frame comes back as uint8 (rounded), a window as float32, as the plant gives them.
Ground truth :meth:`ImagedPlant.project` is where a point appears in the true image: the
pinhole projection distorted by ``kud``.
"""

from __future__ import annotations

import math

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.model.imaging import Imaging, background_at_infinity, bilinear, exposure_offsets, vignetting_factor, \
    window_rays
from lvs.plant.interface import Frame

__all__ = ["ImagedPlant", "imaged"]


def imaged(plant, imaging: Imaging | None, seed: int = 0, background: np.ndarray | None = None):
    """``plant`` itself for the ideal model without a backdrop; else :class:`ImagedPlant`."""
    if (imaging is None or imaging.is_ideal) and background is None:
        return plant
    return ImagedPlant(plant, imaging or Imaging(), seed, background)


class ImagedPlant:
    """A plant whose captures go through ``imaging`` (module docstring).

    Parameters
    ----------
    plant : lvs.plant.sim.HandEyeSim
        Needs ``capture``, ``project``, ``camera``, ``camera_pose``, ``background_rgb`` and
        ``posed_at``.
    imaging : Imaging
    seed : int
        Seeds the sensor's draws.
    background : ndarray (h, w, 3), optional
        A backdrop at infinity (0..255 RGB), e.g. a real image or
        :func:`lvs.model.imaging.procedural_texture`.

    Attributes
    ----------
    true_camera : CameraParameters
        The plant's pinhole with the lens's ``kud``.
    """

    def __init__(self, plant, imaging: Imaging, seed: int = 0, background: np.ndarray | None = None) -> None:
        self.plant = plant
        self.imaging = imaging
        self.background = None if background is None else np.asarray(background, dtype=np.float32)
        self.true_camera: CameraParameters = imaging.true_camera(plant.camera)
        self._rng = np.random.default_rng(seed)
        self._offsets = exposure_offsets(imaging.exposure_ms * 1e-3, imaging.blur_samples).tolist()

    def __getattr__(self, name: str):
        return getattr(self.plant, name)

    def project(self, side: str, P) -> np.ndarray:
        """Pixel (u, v) of Sigma_0 points ``P`` (..., 3) in the true, distorted ``side`` image (..., 2)."""
        pin = self.plant.camera
        return self.true_camera.meter_to_pixel(pin.pixel_to_meter(self.plant.project(side, P)))

    def capture(self, side: str, window: tuple[int, int, int, int] | None = None, k: int = 1) -> Frame:
        """The window ``(u0, v0, w, h)`` at ``k`` (or the full frame) through the model."""
        plant, im, cam = self.plant, self.imaging, self.plant.camera
        full = window is None
        u0, v0, w, h = (0, 0, cam.width, cam.height) if full else (int(x) for x in window)
        xy, src_uv = window_rays(cam, im.kud, (u0, v0, w, h))
        if im.kud:
            b0 = (math.floor(src_uv[..., 0].min()) - 2, math.floor(src_uv[..., 1].min()) - 2)
            b1 = (math.ceil(src_uv[..., 0].max()) + 3, math.ceil(src_uv[..., 1].max()) + 3)
            box = (b0[0], b0[1], b1[0] - b0[0], b1[1] - b0[1])
        else:
            box = (u0, v0, w, h)
        acc = None
        for s in self._offsets:
            with plant.posed_at(s):
                img = (plant.capture(side).image if full and not im.kud
                       else plant.capture(side, box, k).image).astype(np.float32)
            acc = img if acc is None else acc + img
        img = acc / np.float32(len(self._offsets)) if len(self._offsets) > 1 else acc
        if self.background is not None:
            img = self._backdrop(side, img, box)
        if im.kud:
            img = bilinear(img, src_uv - np.array(box[:2], dtype=float))
        if im.vignetting:
            img = img * vignetting_factor(xy, im.vignetting)[..., None].astype(np.float32)
        img = im.sensor(img, self._rng)
        if full:
            return Frame(plant.time, np.clip(np.rint(img), 0, 255).astype(np.uint8))
        return Frame(plant.time, img.astype(np.float32), (u0, v0))

    def _backdrop(self, side: str, img: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
        """The pixels of ``img`` (the undistorted window ``box``) left at the clear colour,
        replaced by the backdrop seen along their rays."""
        clear = np.asarray(self.plant.background_rgb, dtype=np.float32)
        empty = np.all(img == clear, axis=-1)
        if not empty.any():
            return img
        cam = self.plant.camera
        jj, ii = np.nonzero(empty)
        xy = np.stack([(ii + box[0] - cam.u0) / cam.px, (jj + box[1] - cam.v0) / cam.py], axis=-1)
        out = img.copy()
        out[jj, ii] = background_at_infinity(self.background, self.plant.camera_pose(side)[:3, :3], xy,
                                             cam.px)
        return out
