"""The imaging model between the scene and a capture: sensor, exposure, lens (numpy only).

One object, :class:`Imaging`, holds every choice; the plant (:mod:`lvs.plant.imaging`, every
capture of :class:`lvs.plant.sim.HandEyeSim`) and :mod:`lvs.vision.synthetic` (users' tracker
tests) both apply it through the functions here. :data:`IDEAL` is today's camera: every step
is off, and the plant is not wrapped at all (:meth:`Imaging.is_ideal`).

Steps, in the order light takes them (symbols of EMVA Standard 1288's linear camera model,
docs/decisions.md, Issue 29):

1. **Exposure blur.** The pixel integrates the moving scene over ``[t - T/2, t + T/2]`` about
   the capture time ``t`` (global shutter, ``T`` = ``exposure_ms``): the mean of
   ``blur_samples`` renders at the midpoints :func:`exposure_offsets` of ``n`` equal
   sub-intervals. A marker moving at v px/s draws a streak of length ``v T`` whose centroid is
   its position at ``t``.
2. **Lens distortion** of the true camera, ViSP's ``kud`` (:mod:`lvs.model.camera`):
   ``u = u0 + px x (1 + kud r^2)``. Each distorted pixel is the pinhole image sampled (bilinear)
   at the undistorted point :func:`undistort` of it.
3. **Vignetting**, cos^4-style: the relative illumination ``1 - v (1 - cos^4 theta)`` with
   ``cos theta = 1 / sqrt(1 + x^2 + y^2)`` the field angle of the undistorted ray (``v`` =
   ``vignetting``: 0 none, 1 the natural cos^4 law).
4. **Sensor** (:meth:`Imaging.expose`, EMVA 1288): a pixel of colour ``c`` (0..255 per
   channel, relative radiance ``c / 255``) collects ``mu_p = c/255 PHOTONS_PER_MS light t_exp``
   photons; ``mu_e = eta mu_p`` electrons, Poisson distributed (shot noise,
   ``sigma_e^2 = mu_e``); clipped at the full well; dark signal ``mu_d`` and read noise
   ``sigma_d`` Gaussian in electrons; ``y = round(K (n_e + n_d))`` with K = ``gain_dn_per_e``,
   clipped to ``0 .. 2^bits - 1``. The image the tracker reads is ``y 255 / (2^bits - 1)``:
   the digital number on the 8-bit scale of the renderers.

Every draw comes from the ``numpy.random.Generator`` given, seeded by the run's seed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from lvs.model.camera import CameraParameters

__all__ = ["Imaging", "IDEAL", "REALISTIC", "PRESETS", "IMAGING_KEYS", "PHOTONS_PER_MS",
           "exposure_offsets", "undistort", "window_rays", "fit_kdu", "bilinear", "vignetting_factor",
           "background_at_infinity", "procedural_texture"]

#: Photons reaching one pixel per millisecond from a white (255) surface at ``light`` = 1.
PHOTONS_PER_MS = 1000.0


@dataclass(frozen=True)
class Imaging:
    """Every parameter of the imaging model (module docstring for the equations).

    Attributes
    ----------
    noise : bool
        The sensor (photons, shot and read noise, full well, gain, quantisation) is on; off,
        the renderer's colours pass unchanged and ``light`` .. ``bits`` are not used.
    exposure_ms : float
        Exposure time T [ms] (the sensor's t_exp and the blur's length).
    blur_samples : int
        Sub-frame renders averaged over the exposure; 1: an instantaneous capture.
    light : float
        Scale of the scene's light (1: :data:`PHOTONS_PER_MS` from white).
    qe : float
        Quantum efficiency eta, 0..1.
    dark_e, read_noise_e : float
        Mean dark signal mu_d (with the black level) and read noise sigma_d [e-].
    full_well_e : float
        Saturation capacity [e-].
    gain_dn_per_e : float
        System gain K [DN/e-].
    bits : int
        ADC resolution: 8, 10 or 12.
    kud : float
        ViSP's radial distortion of the true lens (0: pinhole).
    vignetting : float
        Strength v of the cos^4 fall-off, 0..1.
    """

    noise: bool = False
    exposure_ms: float = 10.0
    blur_samples: int = 1
    light: float = 1.0
    qe: float = 0.55
    dark_e: float = 60.0
    read_noise_e: float = 6.0
    full_well_e: float = 6000.0
    gain_dn_per_e: float = 1023.0 / 6000.0
    bits: int = 10
    kud: float = 0.0
    vignetting: float = 0.0

    def __post_init__(self) -> None:
        checks = (("exposure_ms", 0.0 < self.exposure_ms <= 1000.0, "in (0, 1000]"),
                  ("blur_samples", 1 <= self.blur_samples <= 64, "an integer 1..64"),
                  ("light", 0.0 <= self.light <= 1e6, "in [0, 1e6]"),
                  ("qe", 0.0 < self.qe <= 1.0, "in (0, 1]"),
                  ("dark_e", 0.0 <= self.dark_e <= 1e6, ">= 0"),
                  ("read_noise_e", 0.0 <= self.read_noise_e <= 1e4, "in [0, 1e4]"),
                  ("full_well_e", 1.0 <= self.full_well_e <= 1e7, "in [1, 1e7]"),
                  ("gain_dn_per_e", 0.0 < self.gain_dn_per_e <= 100.0, "in (0, 100]"),
                  ("bits", self.bits in (8, 10, 12), "8, 10 or 12"),
                  ("kud", -0.5 <= self.kud <= 0.5, "in [-0.5, 0.5]"),
                  ("vignetting", 0.0 <= self.vignetting <= 1.0, "in [0, 1]"))
        for name, ok, what in checks:
            if not ok:
                raise ValueError(f"imaging {name}={getattr(self, name)}: must be {what}")

    @property
    def is_ideal(self) -> bool:
        """Every step off: the capture is the renderer's image, unchanged."""
        return (not self.noise and self.blur_samples == 1 and self.kud == 0.0
                and self.vignetting == 0.0)

    @property
    def top_code(self) -> int:
        """The largest digital number, ``2^bits - 1``."""
        return (1 << self.bits) - 1

    def with_overrides(self, items: list[str]) -> Imaging:
        """A copy with ``KEY=VALUE`` strings of :data:`IMAGING_KEYS` applied (``noise`` 0/1).

        Raises
        ------
        ValueError
            Unknown key or a value that is not a number in range (the message names it).
        """
        changes = {}
        for item in items:
            key, sep, value = item.partition("=")
            if not sep or key not in IMAGING_KEYS:
                raise ValueError(f"--set {item}: imaging keys are {', '.join(IMAGING_KEYS)}")
            try:
                x = float(value)
            except ValueError:
                raise ValueError(f"--set {item}: {key} needs a number") from None
            if not math.isfinite(x):
                raise ValueError(f"--set {item}: {key} must be finite")
            kind = type(getattr(IDEAL, key))
            if kind is not float and x != int(x):
                raise ValueError(f"--set {item}: {key} needs an integer")
            changes[key] = kind(x)
        try:
            return dataclasses.replace(self, **changes)
        except ValueError as exc:
            raise ValueError(f"--set {exc}") from None

    def describe(self) -> dict:
        """JSON-ready parameters (what ``metrics.json``'s ``spec.imaging`` holds)."""
        return dataclasses.asdict(self)

    def mean_electrons(self, rgb: np.ndarray) -> np.ndarray:
        """``mu_e = eta rgb/255 PHOTONS_PER_MS light t_exp`` [e-], the shape of ``rgb``."""
        return (self.qe * PHOTONS_PER_MS * self.light * self.exposure_ms / 255.0) * np.asarray(rgb, float)

    def expose(self, rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """EMVA 1288's camera: colour 0..255 (any shape) -> digital numbers y (float, integers
        ``0 .. 2^bits - 1``): Poisson electrons, full well, Gaussian dark and read noise,
        ``y = round(K (n_e + n_d))``."""
        n_e = np.minimum(rng.poisson(self.mean_electrons(rgb)), self.full_well_e)
        n_d = self.dark_e + self.read_noise_e * rng.standard_normal(n_e.shape)
        return np.clip(np.rint(self.gain_dn_per_e * (n_e + n_d)), 0, self.top_code)

    def to_8bit_scale(self, y: np.ndarray) -> np.ndarray:
        """Digital numbers on the renderers' 0..255 scale, ``y 255 / (2^bits - 1)``, float32."""
        return (np.asarray(y, float) * (255.0 / self.top_code)).astype(np.float32)

    def sensor(self, rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:meth:`expose` then :meth:`to_8bit_scale` when ``noise``; else ``rgb`` as float32."""
        if not self.noise:
            return np.asarray(rgb, dtype=np.float32)
        return self.to_8bit_scale(self.expose(rgb, rng))

    def true_camera(self, camera: CameraParameters) -> CameraParameters:
        """The true camera: ``camera`` with this lens's ``kud``."""
        return dataclasses.replace(camera, kud=self.kud)

    def knowing_camera(self, camera: CameraParameters) -> CameraParameters:
        """A believed camera that knows the lens: ``kud``, and ``kdu`` by :func:`fit_kdu`."""
        return dataclasses.replace(camera, kud=self.kud, kdu=fit_kdu(self.kud, camera))


#: Today's cameras: nothing between the renderer and the tracker.
IDEAL = Imaging()

#: A typical 1/3-inch CMOS camera at 30 fps (docs/decisions.md, Issue 29, says why each value):
#: exposure_ms = 10 with 5 sub-frame samples, QE 0.55, 6000 e- full well, 6 e- read noise, 60 e-
#: dark level, 10 bits with the full well at the top code, kud = -0.05 (barrel), v = 0.3.
REALISTIC = Imaging(noise=True, exposure_ms=10.0, blur_samples=5, kud=-0.05, vignetting=0.3)

PRESETS = {"ideal": IDEAL, "realistic": REALISTIC}

#: The ``--set`` keys of the imaging model.
IMAGING_KEYS = tuple(f.name for f in dataclasses.fields(Imaging))


def exposure_offsets(exposure_s: float, n: int) -> np.ndarray:
    """Times of ``n`` sub-frame samples relative to the capture time [s], shape (n,): the
    midpoints ``T ((i + 1/2)/n - 1/2)`` of ``n`` equal parts of ``[-T/2, T/2]`` (a midpoint
    rule for the exposure's integral; ``n = 1`` gives 0)."""
    return exposure_s * ((np.arange(n) + 0.5) / n - 0.5)


def undistort(xy_d: np.ndarray, kud: float, iterations: int = 30) -> np.ndarray:
    """The exact inverse of ViSP's ``kud``: normalised distorted ``x_d`` (..., 2) -> the
    undistorted ``x`` with ``x_d = x (1 + kud |x|^2)``, by the fixed point
    ``x <- x_d / (1 + kud |x|^2)`` (a contraction for ``|kud| r^2 < 1/3``)."""
    xy_d = np.asarray(xy_d, dtype=float)
    xy = xy_d.copy()
    for _ in range(iterations if kud else 0):
        xy = xy_d / (1.0 + kud * (xy ** 2).sum(axis=-1, keepdims=True))
    return xy


def window_rays(camera: CameraParameters, kud: float,
                window: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The pixel centres of ``window`` ``(u0, v0, w, h)`` of the true (distorted) image, as
    undistorted normalised rays ``xy`` (h, w, 2) and their pinhole pixels ``u = u0 + px x``
    (h, w, 2): where the renderer's pinhole image is sampled for each true pixel."""
    u0, v0, w, h = window
    vv, uu = np.mgrid[v0:v0 + h, u0:u0 + w].astype(float)
    xy = undistort(np.stack([(uu - camera.u0) / camera.px, (vv - camera.v0) / camera.py], axis=-1), kud)
    return xy, np.stack([camera.u0 + camera.px * xy[..., 0], camera.v0 + camera.py * xy[..., 1]], axis=-1)


def fit_kdu(kud: float, camera: CameraParameters, n: int = 41) -> float:
    """ViSP's one-coefficient inverse ``kdu`` that best undoes ``kud`` over the image: least
    squares of ``x_d kdu r_d^2 = x - x_d`` on an ``n x n`` grid of distorted pixels."""
    if not kud:
        return 0.0
    u, v = np.meshgrid(np.linspace(0, camera.width - 1, n), np.linspace(0, camera.height - 1, n))
    xd = np.stack([(u - camera.u0) / camera.px, (v - camera.v0) / camera.py], axis=-1).reshape(-1, 2)
    a = xd * (xd ** 2).sum(axis=1, keepdims=True)
    return float(np.sum(a * (undistort(xd, kud) - xd)) / np.sum(a * a))


def bilinear(src: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``src`` (h, w, c) sampled at pixel coordinates ``uv`` (..., 2) (u column, v row, pixel
    centres at integers), bilinear, clamped to the border: (..., c) float32."""
    h, w = src.shape[:2]
    u = np.clip(uv[..., 0], 0, w - 1)
    v = np.clip(uv[..., 1], 0, h - 1)
    i0 = np.minimum(np.floor(u).astype(int), w - 2) if w > 1 else np.zeros(u.shape, int)
    j0 = np.minimum(np.floor(v).astype(int), h - 2) if h > 1 else np.zeros(v.shape, int)
    fu = (u - i0)[..., None]
    fv = (v - j0)[..., None]
    i1, j1 = np.minimum(i0 + 1, w - 1), np.minimum(j0 + 1, h - 1)
    s = np.asarray(src, dtype=np.float32)
    top = s[j0, i0] * (1 - fu) + s[j0, i1] * fu
    bottom = s[j1, i0] * (1 - fu) + s[j1, i1] * fu
    return (top * (1 - fv) + bottom * fv).astype(np.float32)


def vignetting_factor(xy: np.ndarray, strength: float) -> np.ndarray:
    """Relative illumination ``1 - v (1 - cos^4 theta)``, ``cos^2 theta = 1 / (1 + |x|^2)``, of
    undistorted normalised points ``xy`` (..., 2) -> (...,)."""
    c2 = 1.0 / (1.0 + (np.asarray(xy, float) ** 2).sum(axis=-1))
    return 1.0 - strength * (1.0 - c2 * c2)


def background_at_infinity(texture: np.ndarray, o_R_c: np.ndarray, xy: np.ndarray,
                           px_per_rad: float) -> np.ndarray:
    """A backdrop at infinity: the colour (..., 3) seen along the undistorted rays ``xy``
    (..., 2) of a camera turned by ``o_R_c`` (3, 3). The ray's azimuth and elevation in Sigma_0,
    ``px_per_rad`` texture pixels per radian from the texture's centre, index the texture
    (tiled), so the backdrop is the same for both eyes and moves when the cameras turn."""
    rays = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1) @ o_R_c.T
    az = np.arctan2(rays[..., 0], rays[..., 2])
    el = np.arctan2(rays[..., 1], np.hypot(rays[..., 0], rays[..., 2]))
    th, tw = texture.shape[:2]
    uv = np.stack([np.mod(tw / 2 + px_per_rad * az, tw - 1), np.mod(th / 2 + px_per_rad * el, th - 1)],
                  axis=-1)
    return bilinear(texture, uv)


def procedural_texture(seed: int = 0, size: tuple[int, int] = (512, 512)) -> np.ndarray:
    """A cluttered backdrop (h, w, 3) float32 0..255: seeded smooth blobs of muted colours
    (none near a marker's pure red or green) over low-contrast stripes."""
    rng = np.random.default_rng(seed)
    w, h = size
    v, u = np.mgrid[0:h, 0:w].astype(float)
    img = np.full((h, w, 3), 150.0) + 25.0 * np.sin(u / 9.0)[..., None] * np.array([1.0, 0.9, 0.8])
    for _ in range(160):
        c = rng.uniform([0, 0], [w, h])
        r = rng.uniform(4, 24)
        colour = rng.uniform(60, 200) + rng.uniform(-30, 30, 3)
        a = np.exp(-(((u - c[0]) ** 2 + (v - c[1]) ** 2) / (2 * r * r)))[..., None]
        img = img * (1 - a) + a * colour
    return np.clip(img, 0, 255).astype(np.float32)
