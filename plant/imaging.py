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
3. with a backdrop, the share of each pixel the scene leaves at the renderer's clear colour takes
   the backdrop's colour (:func:`lvs.model.imaging.background_at_infinity`). The compiled windows
   draw a second time on black, which gives that share exactly (``(white - black) / 255``);
   TinyRenderer and EGL clear to a fixed colour, so there only pixels wholly at it take the
   backdrop, and pixels partly covered keep their mix with it (a rim of at most one pixel);
4. it is sampled (bilinear) at the undistorted pixels of step 1, multiplied by the vignetting
   factor, and passed through the sensor (:meth:`lvs.model.imaging.Imaging.sensor`), drawing
   from a generator seeded by the run's seed, the period, the eye and the window (so that an
   observer's extra captures, for a video or a bag, change nothing the loop reads).

A full frame comes back as uint8 (rounded), a window as float32, as the plant gives them.
Ground truth :meth:`ImagedPlant.project` is where a point appears in the true image: the
pinhole projection distorted by ``kud``.
"""

from __future__ import annotations

import math

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.model.imaging import (
    Imaging,
    background_at_infinity,
    bilinear,
    exposure_offsets,
    vignetting_factor,
    window_rays,
)
from lvs.plant.interface import Frame
from lvs.plant.scene import PlantError

__all__ = ["ImagedPlant", "imaged"]


def imaged(plant, imaging: Imaging | None, seed: int = 0, background: np.ndarray | None = None):
    """``plant`` itself for the ideal model without a backdrop; else :class:`ImagedPlant`.

    Raises
    ------
    lvs.plant.scene.PlantError
        A plant that draws no images (e.g. :class:`lvs.plant.kinematic.KinematicPlant`).
    """
    if (imaging is None or imaging.is_ideal) and background is None:
        return plant
    if not all(hasattr(plant, a) for a in ("posed_at", "camera_pose", "background_rgb", "camera")):
        raise PlantError(f"the imaging model renders through a simulated camera (HandEyeSim); "
                         f"{type(plant).__name__} has none: use --imaging ideal")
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
        self._seed = int(seed) % (1 << 32)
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
        # the compiled windows draw on any clear colour: a second draw on black gives each
        # pixel's exact share of background, (white - black) / 255
        two = self.background is not None and getattr(plant, "renderer", None) == "compiled" and not (
            full and not im.kud)
        acc = None
        for s in self._offsets:
            with plant.posed_at(s):
                img = self._draw(side, None if full and not im.kud else box, k, two)
            acc = img if acc is None else acc + img
        img = acc / np.float32(len(self._offsets)) if len(self._offsets) > 1 else acc
        if self.background is not None:
            img = self._backdrop(side, img, box, two)
        if im.kud:
            img = bilinear(img, src_uv - np.array(box[:2], dtype=float))
        if im.vignetting:
            img = img * vignetting_factor(xy, im.vignetting)[..., None].astype(np.float32)
        img = im.sensor(img, self._rng(side, full, (u0, v0, w, h), k))
        if full:
            return Frame(plant.time, np.clip(np.rint(img), 0, 255).astype(np.uint8))
        return Frame(plant.time, img.astype(np.float32), (u0, v0))

    def _rng(self, side: str, full: bool, window: tuple[int, int, int, int], k: int) -> np.random.Generator:
        """The sensor's generator of one capture, seeded by the run's seed, the period, the eye
        and the pixels asked for: a capture's noise does not depend on what else was captured
        before it (an observer's full frames for a video or a bag leave the run's draws alone)."""
        period = int(round(self.plant.time / self.plant.FRAME_DT))
        u0, v0, w, h = window
        key = [self._seed, period, side == "right", full, u0 + (1 << 20), v0 + (1 << 20), w, h, k]
        return np.random.default_rng([int(x) for x in key])

    def _draw(self, side: str, box, k: int, two: bool) -> np.ndarray:
        """One draw, float32 (h, w, 3); with ``two``, (h, w, 4): the draw on black and the
        pixel's background share in the last channel."""
        plant = self.plant
        if box is None:
            return plant.capture(side).image.astype(np.float32)
        img = plant.capture(side, box, k).image.astype(np.float32)
        if not two:
            return img
        clear = plant.background_rgb
        try:
            plant.background_rgb = (0, 0, 0)
            black = plant.capture(side, box, k).image.astype(np.float32)
        finally:
            plant.background_rgb = clear
        share = (img[..., :1] - black[..., :1]) / np.float32(255)
        return np.concatenate([black, share], axis=-1)

    def _backdrop(self, side: str, img: np.ndarray, box: tuple[int, int, int, int], two: bool) -> np.ndarray:
        """``img`` (the undistorted window ``box``) with the backdrop seen along each pixel's ray
        where the scene left the clear colour: by each pixel's exact share of it (``two``), or
        only on pixels left wholly at the clear colour."""
        cam = self.plant.camera
        if two:
            share = img[..., 3]
            img = img[..., :3]
        else:
            share = np.all(img == np.asarray(self.plant.background_rgb, dtype=np.float32), axis=-1)
            share = share.astype(np.float32)
        jj, ii = np.nonzero(share > 0)
        if not len(jj):
            return img
        xy = np.stack([(ii + box[0] - cam.u0) / cam.px, (jj + box[1] - cam.v0) / cam.py], axis=-1)
        back = background_at_infinity(self.background, self.plant.camera_pose(side)[:3, :3], xy, cam.px)
        out = img.copy()
        if two:
            out[jj, ii] += share[jj, ii, None] * back
        else:
            out[jj, ii] = back
        return out
