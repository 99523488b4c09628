"""A hand-eye plant written outside the package: a 3-DOF arm and a pan-tilt stereo head drawn with OpenCV.

It uses nothing of ``HandEyeSim`` or ``KinematicPlant``: only the public model (eq (1)'s arm,
the head's camera poses and the pinhole camera) and :mod:`lvs.plant.interface`. The arm's
joints follow the velocity command through a first-order lag of ``lag_s`` (0.02 s), integrated
in steps of 0.001 s; the cameras' angles follow theirs exactly. Each camera draws, with OpenCV's
anti-aliased polygons, the hand sphere's outline and the target ring (an annulus facing the
head centre), nearer over farther, on a flat background.

Run it::

    python -m lvs.cli servo --plant examples.opencv_plant:make
    python -m lvs.cli servo --plant examples.opencv_plant:make --plant-arg period=0.0667

:func:`make` is the factory ``--plant MODULE:FACTORY`` calls,
``make(*, joints, camera_angles, target, **plant_args)``; its keyword options (each also a
``--plant-arg KEY=VALUE``):

==================  =====================================================================
``align=8``         windows start and end on 8-px boundaries (the camera returns the larger
                    window and its true origin)
``plain=1``         plain pixels: full frames only, no supersampling (``k`` ignored)
``period=S``        control period [s] (default 1/30)
``smart=1``         a smart camera: marker centres (``Frame.points``), no images
``stiction=V``      a joint commanded slower than V [rad/s] does not move
``hand=R,G,B``      hand colour (default 255,0,0); ``target_color=R,G,B`` (default 0,255,0);
``background=R,G,B`` (default 255,255,255)
``truth=0``         no ground truth (a real robot's case)
``gray=1``          a monochrome camera (one channel): a bright hand and a dark ring on grey 128
``declare=0``       the plant does not declare its ``markers`` (the trackers use ``--markers``
                    or the default)
``width=W``         image width (height ``3 W / 4``; default 320)
==================  =====================================================================
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from lvs.model.camera import CameraParameters, stereo_poses, to_camera
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.model.markers import Marker, Markers
from lvs.plant.interface import CameraCapabilities, Frame, rate_within_limits

__all__ = ["OpenCVPlant", "OpenCVPlantWithTruth", "make"]

_SHIFT = 6  # fixed-point bits of cv2.fillPoly's coordinates (1/64 px)
_N_OUTLINE = 96  # points of a drawn circle
_SENSOR_SAMPLES = 4  # a plain-pixel camera's pixel integrates its light: drawn 4 x 4, averaged, rounded


#: Grey levels a monochrome camera sees of a bright and a dark marker.
_GREY_LEVELS = {"bright": 235.0, "dark": 25.0}


def _level(marker: Marker) -> tuple[float, float, float]:
    """The RGB a marker is drawn in (a grey-level marker as its grey)."""
    return marker.color if marker.color is not None else (_GREY_LEVELS[marker.gray],) * 3


def _rgb(text) -> tuple[float, float, float]:
    if isinstance(text, str):
        return tuple(float(x) for x in text.split(","))
    return tuple(float(x) for x in text)


class OpenCVPlant:
    """The plant (module docstring); ground truth only in :class:`OpenCVPlantWithTruth`.

    Parameters
    ----------
    joints, camera_angles, target : array_like (3,) [rad, rad, m]; camera_angles and target may be None
    period : float
        Control period [s].
    align : int
        Window origins and ends rounded out to multiples of this [px] (1: free windows).
    plain : bool
        Full frames only, plain pixels.
    smart : bool
        Report marker centres instead of images.
    stiction : float
        Joint speed command below which a joint stays put [rad/s] (0: none).
    lag_s : float
        Time constant of the joints' velocity response [s].
    markers : Markers
    width : int
        Image width [px] (height 3/4 of it).
    """

    def __init__(self, joints, camera_angles=None, target=None, *, period: float = 1.0 / 30.0,
                 align: int = 1, plain: bool = False, smart: bool = False, stiction: float = 0.0,
                 lag_s: float = 0.02, markers: Markers | None = None, width: int = 320) -> None:
        self.geometry = Geometry().with_overrides([f"resolution={int(width)}x{int(width) * 3 // 4}"])
        self._markers = markers or Markers()
        self._declare = True
        self.FRAME_DT = float(period)
        self.camera_capabilities = CameraCapabilities(windows=not plain, supersample=not plain,
                                                      images=not smart,
                                                      channels=1 if self._markers.gray else 3)
        self.align, self.stiction, self.lag_s = max(1, int(align)), float(stiction), float(lag_s)
        g = self.geometry
        self._camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
        self._lo, self._hi = np.array(g.joint_lower), np.array(g.joint_upper)
        self._j = np.asarray(joints, dtype=float).copy()
        self._v = np.zeros(3)
        self._alpha = np.zeros(3) if camera_angles is None else np.asarray(camera_angles, dtype=float).copy()
        self._target = None if target is None else np.asarray(target, dtype=float).copy()
        self._u, self._w = np.zeros(3), np.zeros(3)
        self.time = 0.0

    @property
    def markers(self) -> Markers:
        """What its cameras see (absent with ``declare=0``: a plant that does not say)."""
        if not self._declare:
            raise AttributeError("markers")
        return self._markers

    # ----- HandEyePlant ----------------------------------------------------------------
    @property
    def image_size(self) -> tuple[int, int]:
        return self.geometry.resolution

    def step_frame(self) -> None:
        n = max(1, int(round(self.FRAME_DT / 1e-3)))
        h = self.FRAME_DT / n
        u = np.where(np.abs(self._u) < self.stiction, 0.0, self._u)
        a = math.exp(-h / self.lag_s)
        for _ in range(n):
            self._v = a * self._v + (1 - a) * u
            j = np.clip(self._j + self._v * h, self._lo, self._hi)
            self._v = np.where(j == self._j, 0.0, self._v)
            self._j = j
        w = self._w.copy()
        w[:2] = rate_within_limits(w[:2], self._alpha[:2], self.geometry.pan_limit, self.FRAME_DT)
        self._alpha = self._alpha + w * self.FRAME_DT
        self.time += self.FRAME_DT

    def joint_angles(self) -> np.ndarray:
        return self._j.copy()

    def joint_velocities(self) -> np.ndarray:
        return self._v.copy()

    def camera_angles(self) -> np.ndarray:
        return self._alpha.copy()

    def set_joint_velocities(self, u) -> None:
        self._u = np.asarray(u, dtype=float).reshape(3).copy()

    def set_camera_velocities(self, w) -> None:
        self._w = np.asarray(w, dtype=float).reshape(3).copy()

    def capture(self, side: str, window=None, k: int = 1) -> Frame:
        """Draw the ``side`` camera's view: the full image, or ``window`` rounded out to the
        camera's alignment, ``k x k`` samples a pixel averaged (float32) when ``k > 1``."""
        pose = self._poses()[("left", "right").index(side)]
        if not self.camera_capabilities.images:
            nan = (math.nan, math.nan)
            pts = {"hand": self._pixel(pose, self._hand()),
                   "target": nan if self._target is None else self._pixel(pose, self._target)}
            return Frame(self.time, None, (0, 0), pts)
        W, H = self.image_size
        if window is None or not self.camera_capabilities.windows:  # a full frame
            u0, v0, w, h, k = 0, 0, W, H, 1
            if not self.camera_capabilities.supersample:  # its pixels integrate light, in uint8
                img = self._draw(pose, 0, 0, W, H, _SENSOR_SAMPLES)
                return Frame(self.time, np.round(img).astype(np.uint8), (0, 0))
        else:
            u0, v0, w, h = (int(x) for x in window)
            a = self.align
            u1, v1 = min(W, -(-(u0 + w) // a) * a), min(H, -(-(v0 + h) // a) * a)
            u0, v0 = max(0, u0 // a * a), max(0, v0 // a * a)
            w, h = u1 - u0, v1 - v0
            k = max(1, int(k)) if self.camera_capabilities.supersample else 1
        return Frame(self.time, self._draw(pose, u0, v0, w, h, k), (u0, v0))

    # ----- drawing -----------------------------------------------------------------------
    def _poses(self):
        g = self.geometry
        return stereo_poses(self._alpha, g.head, g.E)

    def _hand(self) -> np.ndarray:
        return forward(self._j, self.geometry.Lu, self.geometry.Lf)

    def _pixel(self, pose, P) -> tuple[float, float]:
        Pc = to_camera(pose, P)
        u, v = self._camera.meter_to_pixel(Pc[:2] / Pc[2])
        W, H = self.image_size
        inside = Pc[2] > 0 and -0.5 <= u <= W - 0.5 and -0.5 <= v <= H - 0.5
        return (float(u), float(v)) if inside else (math.nan, math.nan)

    def _outline(self, pose, centre, radius, normal) -> np.ndarray:
        """Pixels (N, 2) of a 3-D circle of ``radius`` [m] about ``centre`` [m], plane normal ``normal``."""
        n = normal / np.linalg.norm(normal)
        ref = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(ref, n)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        t = np.linspace(0.0, 2 * np.pi, _N_OUTLINE, endpoint=False)
        P = centre + radius * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
        Pc = to_camera(pose, P)
        return self._camera.meter_to_pixel(Pc[:, :2] / Pc[:, 2:3])

    def _draw(self, pose, u0: int, v0: int, w: int, h: int, k: int) -> np.ndarray:
        img = self._draw_rgb(pose, u0, v0, w, h, k)
        return img[..., 0].copy() if self._markers.gray else img  # a monochrome camera: one channel

    def _draw_rgb(self, pose, u0: int, v0: int, w: int, h: int, k: int) -> np.ndarray:
        m = self._markers
        bg = m.background or (255.0, 255.0, 255.0)
        img = np.empty((h * k, w * k, 3), np.uint8)
        img[:] = np.round(bg).astype(np.uint8)
        items = []
        cam = pose[:3, 3]
        H = self._hand()
        d = H - cam
        dist = float(np.linalg.norm(d))
        r = m.hand.radius_m
        if dist > r:  # the sphere's outline: its tangent circle seen from the camera
            c = H - d * (r * r / dist ** 2)
            rho = r * math.sqrt(1 - r * r / dist ** 2)
            items.append((to_camera(pose, H)[2], [self._outline(pose, c, rho, d)], _level(m.hand)))
        if self._target is not None:
            T = self._target
            n = self.geometry.head - T
            items.append((to_camera(pose, T)[2],
                          [self._outline(pose, T, 0.5e-3 * m.target.outer_mm, n),
                           self._outline(pose, T, 0.5e-3 * m.target.inner_mm, n)], _level(m.target)))
        for depth, polys, color in sorted(items, key=lambda it: -it[0]):  # far first
            if depth <= 0:
                continue
            pts = [np.round(((p - (u0, v0) + 0.5) * k - 0.5) * (1 << _SHIFT)).astype(np.int32) for p in polys]
            cv2.fillPoly(img, pts, tuple(int(round(c)) for c in color), cv2.LINE_AA, _SHIFT)
        if k == 1:
            return img
        return cv2.resize(img.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)


class OpenCVPlantWithTruth(OpenCVPlant):
    """:class:`OpenCVPlant` with ground truth (:class:`lvs.plant.interface.GroundTruth`)."""

    def hand_position(self) -> np.ndarray:
        return self._hand()

    def target_position(self) -> np.ndarray | None:
        return None if self._target is None else self._target.copy()

    def project(self, side: str, P) -> np.ndarray:
        pose = self._poses()[("left", "right").index(side)]
        Pc = to_camera(pose, np.asarray(P, dtype=float))
        return self._camera.meter_to_pixel(Pc[..., :2] / Pc[..., 2:3])

    def true_joint_angles(self) -> np.ndarray:
        return self._j.copy()

    def true_camera_angles(self) -> np.ndarray:
        return self._alpha.copy()


def make(*, joints, camera_angles=None, target=None, period=1.0 / 30.0, align="1",
         plain="0", smart="0", stiction="0", truth="1", hand="255,0,0", target_color="0,255,0",
         background="255,255,255", width="320", declare="1", gray="0",
         markers: Markers | None = None) -> OpenCVPlant:
    """The factory of ``--plant examples.opencv_plant:make`` (options: module docstring; each a
    string as ``--plant-arg`` gives it, or a number). ``markers`` (from Python), when given,
    overrides ``hand``, ``target_color`` and ``background``."""
    if markers is None and str(gray) in ("1", "true", "yes"):
        markers = Markers(Marker("sphere", gray="bright"), Marker("ring", gray="dark"), (128.0, 128.0, 128.0))
    if markers is None:
        markers = Markers(Marker("sphere", _rgb(hand), diameter_mm=16.0),
                          Marker("ring", _rgb(target_color), inner_mm=33.0, outer_mm=47.0), _rgb(background))
    cls = OpenCVPlantWithTruth if str(truth) not in ("0", "false", "no") else OpenCVPlant
    plant = cls(joints, camera_angles, target, period=float(period), align=int(align),
                plain=str(plain) in ("1", "true", "yes"), smart=str(smart) in ("1", "true", "yes"),
                stiction=float(stiction), markers=markers, width=int(width))
    plant._declare = str(declare) not in ("0", "false", "no")
    return plant
