"""Full frames and windows of the simulated cameras, drawn by PyBullet's renderers.

Camera: the intrinsics are :class:`lvs.model.camera.CameraParameters` from focal length, sensor
and resolution (``px = focal W / sensor_w``, ``u0 = (W - 1)/2``; pixel centres at integer
coordinates), the pose the camera link's. The projection matrix is the frustum of the pixels
asked for, computed from them with ``pybullet.computeProjectionMatrix(left, right, bottom,
top, near, far)``, never a free field of view. TinyRenderer draws its image +0.5 px right and
-0.5 px up of the frustum it is given, EGL where OpenGL says: the frustum is shifted by the
opposite amount (:data:`RENDERER_OFFSET_PX`), so that the rendered image is the ideal pinhole
image and :meth:`lvs.plant.sim.HandEyeSim.project` is what is drawn (``tests/test_plant.py``).

A window of pixels is drawn through the off-axis sub-frustum of the same camera that covers
exactly those pixels, ``k x k`` supersampled and box-filtered: each output pixel is the mean
of ``k**2`` samples over its area, like a real pixel integrating light. With ``k = 1`` it
equals the crop of the full frame pixel for pixel.

Lighting ``"flat"`` (ambient 1, diffuse 0, specular 0, no shadow) gives every pixel of a body
exactly its colour (:mod:`lvs.plant.scene`); ``"lit"`` shades with a directional light (for
robustness tests). TinyRenderer processes every triangle of every drawn body on each call, so
the bodies that cannot reach the frustum are hidden for that call (:attr:`BulletRenderer.cull`;
docs/decisions.md, Plant).
The compiled renderer of the marker windows, :mod:`lvs.plant.raster`, follows the same rules.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np

from lvs.model.camera import to_camera
from lvs.model.frames import FAR, NEAR, SIGMA_TO_WORLD, sigma_to_world
from lvs.plant.bullet import pybullet, quiet_fds
from lvs.plant.interface import clocked
from lvs.plant.scene import RING_RADIUS, RING_TUBE_RADIUS, TARGET_RGB, rgba

__all__ = ["BulletRenderer", "BACKGROUND_RGB", "BACKGROUND_RGB_BY_RENDERER", "RENDERER_OFFSET_PX",
           "load_egl"]

BACKGROUND_RGB = (255, 255, 255)  # TinyRenderer's clear colour (tests/test_plant.py checks it)
#: Background colour per renderer (EGL clears to PyBullet's blue-grey and shades with its own light).
BACKGROUND_RGB_BY_RENDERER = {"tiny": BACKGROUND_RGB, "compiled": BACKGROUND_RGB, "egl": (178, 178, 204)}

#: Where each renderer draws its image relative to the frustum it is given, in pixels of the
#: rendered image (u right, v down); the frustum is shifted by the opposite amount.
RENDERER_OFFSET_PX = {"tiny": (0.5, -0.5), "compiled": (0.5, -0.5), "egl": (0.0, 0.0)}

_FLAT = dict(lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0, shadow=0)


def load_egl(p) -> None:
    """Load PyBullet's EGL renderer plugin into client ``p`` (before any body is made)."""
    origin = importlib.util.find_spec("eglRenderer").origin
    with quiet_fds((1, 2)):
        p.loadPlugin(origin, "_eglRendererPlugin")


class BulletRenderer:
    """Full frames and windows of a :class:`lvs.plant.sim.HandEyeSim` by TinyRenderer or EGL.

    Parameters
    ----------
    sim : HandEyeSim
        Its client, renderer name, lighting, camera, and the poses of its bodies (read at
        each call).
    spheres : list of (body, link, centre (3,), radius, rgba)
        The bounding sphere of each drawn link in its link frame [m], for :meth:`cull`
        (:func:`lvs.plant.scene.bounding_spheres`); the target is added at each call.

    Attributes
    ----------
    cull : bool
        Hide the bodies that miss the frustum of each call (TinyRenderer in the lean scene).
    hidden : set of (body, link)
        The links hidden now (alpha 0).
    """

    def __init__(self, sim, spheres: list) -> None:
        self.sim = sim
        self.cull = sim.renderer != "egl" and sim.scene == "lean"
        self.hidden: set[tuple[int, int]] = set()
        self._spheres = spheres
        egl = sim.renderer == "egl"
        self._flag = pybullet.ER_BULLET_HARDWARE_OPENGL if egl else pybullet.ER_TINY_RENDERER
        if sim.lighting == "flat":
            self._light = _FLAT
        else:
            self._light = dict(lightAmbientCoeff=0.45, lightDiffuseCoeff=0.55, lightSpecularCoeff=0.1,
                               shadow=0, lightDirection=sigma_to_world([-0.4, -1.0, -0.5]).tolist())

    def frame(self, side: str) -> np.ndarray:
        """Full frame of the ``side`` camera, uint8 (height, width, 3) RGB: a view of the
        renderer's fresh RGBA buffer (its colour channels; not C-contiguous, not copied)."""
        c = self.sim.camera
        return self.draw(side, 0, 0, c.width, c.height, 1)[..., :3]

    def window(self, side: str, u0: int, v0: int, w: int, h: int, k: int) -> np.ndarray:
        """Pixels ``u0..u0+w-1``, ``v0..v0+h-1``, each the mean of its k x k samples: float32
        (h, w, 3), 0..255."""
        rgba_ = self.draw(side, u0, v0, w, h, k)
        if k == 1:
            return rgba_[..., :3].astype(np.float32)
        # exact integer sums of the k x k samples of each pixel, on the contiguous RGBA buffer: the
        # k sample rows in one reduction, then the k sample columns added one by one (faster than
        # a numpy reduction over that short, strided axis)
        acc = np.uint16 if k <= 16 else np.uint32
        rows = rgba_.reshape(h, k, k * w * 4).sum(axis=1, dtype=acc).reshape(h, w, k, 4)
        s = rows[:, :, 0, :3].copy()
        for i in range(1, k):
            s += rows[:, :, i, :3]
        return s.astype(np.float32) / np.float32(k * k)

    @clocked
    def draw(self, side: str, u_first: float, v_first: float, w: int, h: int, k: int) -> np.ndarray:
        """Render pixels u_first.., v_first.. (w x h of the full image) at k x k samples each:
        the renderer's uint8 RGBA buffer, (k h, k w, 4), counted in
        :data:`lvs.plant.interface.RENDER_CLOCK`."""
        s = self.sim
        c = s.camera
        ox, oy = RENDERER_OFFSET_PX[s.renderer]
        # frustum edges in normalised image coordinates (x right, y down): the window's outer
        # pixel edges, shifted against the renderer's own offset (ox, oy) in rendered pixels
        # (1/k of a camera pixel)
        (x0, y0), (x1, y1) = c.pixel_to_meter([[u_first - 0.5 + ox / k, v_first - 0.5 + oy / k],
                                               [u_first + w - 0.5 + ox / k, v_first + h - 0.5 + oy / k]])
        proj = pybullet.computeProjectionMatrix(x0 * NEAR, x1 * NEAR, -y1 * NEAR, -y0 * NEAR, NEAR, FAR)
        self._cull(side, x0, x1, y0, y1)
        args = (k * w, k * h, self._view_matrix(side), proj)
        kwargs = dict(renderer=self._flag, flags=pybullet.ER_NO_SEGMENTATION_MASK, **self._light)
        if s.renderer == "egl":
            with quiet_fds((1, 2)):  # the EGL plugin prints "ven = Mesa/X.org" on stdout
                img = s._p.getCameraImage(*args, **kwargs)[2]
        else:
            img = s._p.getCameraImage(*args, **kwargs)[2]
        return np.asarray(img, dtype=np.uint8).reshape(k * h, k * w, 4)

    def _view_matrix(self, side: str) -> list[float]:
        """OpenGL view matrix (column-major 16 floats) of a camera: eye axes (x, -y, -z) of the camera."""
        s = self.sim
        M = s._link_pose(s._head, s._camera_link(side))
        R = SIGMA_TO_WORLD @ M[:3, :3] @ np.diag([1.0, -1.0, -1.0])
        t = sigma_to_world(M[:3, 3])
        V = np.eye(4)
        V[:3, :3] = R.T
        V[:3, 3] = -R.T @ t
        return V.T.reshape(-1).tolist()

    def _cull(self, side: str, x0: float, x1: float, y0: float, y1: float) -> None:
        """Hide (alpha 0) every link and the target whose bounding sphere misses the frustum
        ``x0 <= X/Z <= x1``, ``y0 <= Y/Z <= y1``, ``NEAR <= Z <= FAR`` of the ``side`` camera;
        show the others. Exact: a hidden object could not have drawn a pixel. With
        :attr:`cull` False, everything is shown."""
        s = self.sim
        if not self.cull:
            for key in list(self.hidden):
                colour = next(c for b, lk, _, _, c in self._spheres if (b, lk) == key) if key[1] >= 0 \
                    else rgba(TARGET_RGB)
                s._p.changeVisualShape(key[0], key[1], rgbaColor=colour)
            self.hidden.clear()
            return
        M = s._link_pose(s._head, s._camera_link(side))
        centres, r, keys, colours = s._cached("spheres", self._sphere_centres)
        X, Y, Z = to_camera(M, centres).T
        inside = ((Z > NEAR - r) & (Z < FAR + r)
                  & ((X - x0 * Z) / math.hypot(1, x0) > -r) & ((x1 * Z - X) / math.hypot(1, x1) > -r)
                  & ((Y - y0 * Z) / math.hypot(1, y0) > -r) & ((y1 * Z - Y) / math.hypot(1, y1) > -r))
        for key, colour, show in zip(keys, colours, inside, strict=True):
            if show == (key in self.hidden):  # state changes only
                s._p.changeVisualShape(key[0], key[1], rgbaColor=colour if show else colour[:3] + [0.0])
                (self.hidden.discard if show else self.hidden.add)(key)

    def _sphere_centres(self) -> tuple[np.ndarray, np.ndarray, list, list]:
        """The bounding spheres of :meth:`_cull` in the current state, the target's last:
        centres (n, 3) Sigma_0 [m], radii (n,) [m] with a margin, (body, link) keys, colours."""
        s = self.sim
        centres, radii, keys, colours = [], [], [], []
        for b, lk, c, r, colour in self._spheres:
            M = s._link_pose(b, lk)
            centres.append(M[:3, :3] @ c + M[:3, 3])
            radii.append(r)
            keys.append((b, lk))
            colours.append(colour)
        if s._target_body is not None:
            centres.append(s.target_position())
            radii.append(RING_RADIUS + RING_TUBE_RADIUS)
            keys.append((s._target_body, -1))
            colours.append(rgba(TARGET_RGB))
        r = np.array(radii) * 1.05 + 0.002  # margin for the meshes' facets and round-off
        return np.array(centres), r, keys, colours
