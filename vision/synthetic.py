"""Synthetic test frames with exactly known sub-pixel centres, for testing blob trackers.

Every shape is drawn by its *coverage*: the fraction of each pixel's square that the shape
covers, which is what a real camera (and the plant's supersampled, box-filtered windows)
integrate. Coverage is computed by ``k x k`` supersampling of the pixels an edge crosses,
each sub-sample itself anti-aliased by an analytic ramp over its signed distance, so a
disc's coverage-weighted centroid equals its true centre within 0.005 px
(``tests/test_vision_synthetic.py``). A pixel is then
``coverage * colour + (1 - coverage) * under`` (painter's order: later layers on top).

Pixel convention of :mod:`lvs.model.camera`: (u, v), pixel centres at integers; images are
float arrays of shape (height, width, 3) in 0..255 RGB (see :func:`to_uint8`).

Usage, e.g. in a user's own test::

    rng = np.random.default_rng(0)
    img = compose((320, 240), (128, 128, 128), [(disc((320, 240), (100.3, 80.7), 6.0), (255, 0, 0))])
    img = to_uint8(add_noise(img, 5.0, rng))
    # the true centre is (100.3, 80.7)

3-D: :func:`sphere_conic` and :func:`circle_conic` give the exact image conic of a sphere
and of a planar circle through a pinhole camera posed by :func:`lvs.model.camera.stereo_poses`;
:func:`stereo_scene` renders both eyes and returns the true projections of the centres.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lvs.model.camera import CameraParameters, project, to_camera
from lvs.model.imaging import (
    Imaging,
    bilinear,
    exposure_offsets,
    procedural_texture,
    vignetting_factor,
    window_rays,
)
from lvs.vision.blob import read_image

__all__ = [
    "coverage_from_sdf", "disc", "annulus", "capsule", "ellipse", "conic", "compose", "add_noise",
    "blur", "brightness", "to_uint8", "random_disc_frame", "DiscFrame", "sphere_conic",
    "circle_conic", "stereo_scene", "StereoScene", "Sphere", "Ring", "Torus", "torus_coverage",
    "camera_image", "exposure", "backdrop",
]

Size = tuple[int, int]  # (width, height) [px]
Color = Sequence[float]


def coverage_from_sdf(size: Size, sdf: Callable[[np.ndarray, np.ndarray], np.ndarray],
                      bbox: tuple[float, float, float, float] | None = None, k: int = 8) -> np.ndarray:
    """Pixel coverage of the region ``sdf(u, v) < 0``.

    Parameters
    ----------
    size : (width, height)
    sdf : callable (u, v) -> signed distance [px] (negative inside); only its sign must be
        exact, its magnitude only near the boundary (a first-order ``f/|grad f|`` is fine).
    bbox : (u_min, v_min, u_max, v_max), optional
        Bounds of the shape [px]; pixels outside get 0. Default: whole image.
    k : int
        Sub-samples per pixel side on edge pixels.

    Returns
    -------
    ndarray, shape (height, width), float64 in 0..1
    """
    w, h = size
    cov = np.zeros((h, w))
    if bbox is None:
        bbox = (0, 0, w - 1, h - 1)
    u_lo, v_lo = max(int(np.floor(bbox[0])) - 2, 0), max(int(np.floor(bbox[1])) - 2, 0)
    u_hi, v_hi = min(int(np.ceil(bbox[2])) + 3, w), min(int(np.ceil(bbox[3])) + 3, h)
    if u_lo >= u_hi or v_lo >= v_hi:
        return cov
    vv, uu = np.mgrid[v_lo:v_hi, u_lo:u_hi].astype(float)
    d = sdf(uu, vv)
    inside = d < 0
    # edge pixels: near the boundary, or whose corners disagree in sign
    edge = np.abs(d) < 1.5
    for du, dv in ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)):
        edge |= (sdf(uu + du, vv + dv) < 0) != inside
    sub = cov[v_lo:v_hi, u_lo:u_hi]
    sub[inside & ~edge] = 1.0
    ev, eu = np.nonzero(edge)
    if ev.size:
        off = (np.arange(k) + 0.5) / k - 0.5
        ou, ov = np.meshgrid(off, off)
        su = uu[ev, eu][:, None] + ou.ravel()[None, :]
        sv = vv[ev, eu][:, None] + ov.ravel()[None, :]
        ds = sdf(su, sv)
        sub[ev, eu] = np.clip(0.5 - ds * k, 0.0, 1.0).mean(axis=1)
    return cov


def disc(size: Size, center: Sequence[float], radius: float, k: int = 8) -> np.ndarray:
    """Coverage of a disc of ``radius`` [px] centred at ``center`` = (u, v) [px]."""
    cu, cv = center
    return coverage_from_sdf(size, lambda u, v: np.hypot(u - cu, v - cv) - radius,
                             (cu - radius, cv - radius, cu + radius, cv + radius), k)


def annulus(size: Size, center: Sequence[float], r_in: float, r_out: float, k: int = 8) -> np.ndarray:
    """Coverage of a flat ring between radii ``r_in < r_out`` [px] (outer disc minus inner)."""
    return disc(size, center, r_out, k) - disc(size, center, r_in, k)


def capsule(size: Size, p0: Sequence[float], p1: Sequence[float], half_width: float,
            k: int = 8) -> np.ndarray:
    """Coverage of a bar (a thin forearm): points within ``half_width`` [px] of segment p0-p1."""
    a, b = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    ab = b - a
    L2 = float(ab @ ab)

    def sdf(u, v):
        t = np.clip(((u - a[0]) * ab[0] + (v - a[1]) * ab[1]) / L2, 0.0, 1.0)
        return np.hypot(u - a[0] - t * ab[0], v - a[1] - t * ab[1]) - half_width
    lo, hi = np.minimum(a, b) - half_width, np.maximum(a, b) + half_width
    return coverage_from_sdf(size, sdf, (lo[0], lo[1], hi[0], hi[1]), k)


def _conic_sdf(C: np.ndarray) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """First-order signed distance ``f / |grad f|`` of the conic ``p^T C p`` (p = (u, v, 1))."""
    a, b, c = C[0, 0], C[0, 1], C[1, 1]
    d, e, f = C[0, 2], C[1, 2], C[2, 2]

    def sdf(u, v):
        val = a * u * u + 2 * b * u * v + c * v * v + 2 * d * u + 2 * e * v + f
        gu = 2 * (a * u + b * v + d)
        gv = 2 * (b * u + c * v + e)
        return val / np.maximum(np.hypot(gu, gv), 1e-12)
    return sdf


def _ellipse_matrix(axes: Sequence[float], angle: float) -> np.ndarray:
    ca, sa = np.cos(angle), np.sin(angle)
    Rm = np.array([[ca, -sa], [sa, ca]])
    return Rm @ np.diag([1 / axes[0] ** 2, 1 / axes[1] ** 2]) @ Rm.T


def conic(size: Size, C: np.ndarray, k: int = 8) -> np.ndarray:
    """Coverage of the inside of an ellipse given as a 3x3 pixel conic (inside: p^T C p < 0).

    ``C`` may have either sign; it is normalised so that its centre is inside.
    """
    C = np.asarray(C, dtype=float)
    centre = np.linalg.solve(C[:2, :2], -C[:2, 2])
    ph = np.append(centre, 1.0)
    if ph @ C @ ph > 0:
        C = -C
    A = -C[:2, :2] / (ph @ C @ ph)  # ellipse (p - c)^T A (p - c) = 1
    half = np.sqrt(np.diag(np.linalg.inv(A)))
    bbox = (centre[0] - half[0], centre[1] - half[1], centre[0] + half[0], centre[1] + half[1])
    return coverage_from_sdf(size, _conic_sdf(C), bbox, k)


def ellipse(size: Size, center: Sequence[float], axes: Sequence[float], angle: float = 0.0,
            k: int = 8) -> np.ndarray:
    """Coverage of an ellipse: semi-axes ``axes`` = (a, b) [px], ``angle`` [rad] of a from +u."""
    A = _ellipse_matrix(axes, angle)
    c = np.asarray(center, dtype=float)
    C = np.zeros((3, 3))
    C[:2, :2] = A
    C[:2, 2] = C[2, :2] = -A @ c
    C[2, 2] = c @ A @ c - 1
    return conic(size, C, k)


def compose(size: Size, background: Color, layers: Sequence[tuple[np.ndarray, Color]]) -> np.ndarray:
    """Paint coverage layers over a uniform background, in order (later on top).

    Returns
    -------
    ndarray, shape (height, width, 3), float64 RGB 0..255
    """
    w, h = size
    img = np.empty((h, w, 3))
    img[:] = np.asarray(background, dtype=float)
    for cov, color in layers:
        img += cov[..., None] * (np.asarray(color, dtype=float) - img)
    return img


def add_noise(img: np.ndarray, sigma: float, rng: np.random.Generator, grey: bool = False) -> np.ndarray:
    """Add Gaussian noise of ``sigma`` grey levels, independent per channel (``grey``: same on all)."""
    shape = img.shape[:2] + (1,) if grey else img.shape
    return img + sigma * rng.standard_normal(shape, dtype=np.float32)


def blur(img: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of ``sigma`` [px] (separable, symmetric: centres are unchanged)."""
    r = max(int(np.ceil(3 * sigma)), 1)
    x = np.arange(-r, r + 1)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    out = np.apply_along_axis(lambda a: np.convolve(a, g, mode="same"), 0,
                              np.pad(img, ((r, r), (0, 0), (0, 0)), mode="edge"))[r:-r]
    out = np.apply_along_axis(lambda a: np.convolve(a, g, mode="same"), 1,
                              np.pad(out, ((0, 0), (r, r), (0, 0)), mode="edge"))[:, r:-r]
    return out


def brightness(img: np.ndarray, gain: float, offset: float = 0.0) -> np.ndarray:
    """Global brightness change ``gain * img + offset``."""
    return gain * img + offset


def to_uint8(img: np.ndarray) -> np.ndarray:
    """Round and clip to an 8-bit RGB image, shape (height, width, 3)."""
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def exposure(render_at: Callable[[float], np.ndarray], imaging: Imaging) -> np.ndarray:
    """Exposure blur: the mean of ``render_at(s)`` (an image of the scene ``s`` seconds after
    the capture time) over the sub-frame times of :func:`lvs.model.imaging.exposure_offsets`,
    as the plant's captures do."""
    times = exposure_offsets(imaging.exposure_ms * 1e-3, imaging.blur_samples)
    return np.mean([np.asarray(render_at(float(s)), dtype=float) for s in times], axis=0)


def camera_image(img: np.ndarray, imaging: Imaging, rng: np.random.Generator,
                 camera: CameraParameters | None = None) -> np.ndarray:
    """An ideal (pinhole, noiseless) frame (h, w, 3) 0..255 through the plant's imaging model:
    the lens's ``kud`` (bilinear resampling, clamped at the border) and vignetting (both need
    ``camera``; default a pinhole centred on the frame with ``px = py = w``), then the EMVA 1288
    sensor of :meth:`lvs.model.imaging.Imaging.sensor`. Returns float32 0..255."""
    h, w = img.shape[:2]
    cam = camera or CameraParameters(float(w), float(w), (w - 1) / 2, (h - 1) / 2, w, h)
    out = np.asarray(img, dtype=np.float32)
    if imaging.kud or imaging.vignetting:
        xy, src_uv = window_rays(cam, imaging.kud, (0, 0, w, h))
        if imaging.kud:
            out = bilinear(out, src_uv)
        if imaging.vignetting:
            out = out * vignetting_factor(xy, imaging.vignetting)[..., None].astype(np.float32)
    return imaging.sensor(out, rng)


def backdrop(name: str, seed: int = 0) -> np.ndarray:
    """A backdrop for the plant's imaging (``--background``): ``"texture"`` gives
    :func:`lvs.model.imaging.procedural_texture` of ``seed``, anything else is an image file
    read as RGB. Raises :class:`lvs.vision.blob.ImageReadError` for a file that cannot be read."""
    if name == "texture":
        return procedural_texture(seed)
    return read_image(name).astype(np.float32)


@dataclass(frozen=True)
class DiscFrame:
    """A random disc frame: ``image`` (h, w, 3) uint8, true ``center`` (u, v) [px], ``radius`` [px]."""

    image: np.ndarray
    center: np.ndarray
    radius: float
    color: tuple[float, float, float]
    background: tuple[float, float, float]


def random_disc_frame(rng: np.random.Generator, size: Size = (320, 240),
                      radius: tuple[float, float] = (4.0, 20.0), sigma: float = 0.0,
                      color: Color = (255, 0, 0), background: Color = (128, 128, 128),
                      margin: float = 2.0) -> DiscFrame:
    """One disc of random radius and sub-pixel centre, fully inside the frame by ``margin`` px."""
    w, h = size
    r = rng.uniform(*radius)
    c = np.array([rng.uniform(r + margin, w - 1 - r - margin), rng.uniform(r + margin, h - 1 - r - margin)])
    img = compose(size, background, [(disc(size, c, r), color)])
    if sigma > 0:
        img = add_noise(img, sigma, rng)
    return DiscFrame(to_uint8(img), c, r, tuple(float(x) for x in color),
                     tuple(float(x) for x in background))


# ----- 3-D: exact image conics through the camera model ---------------------------------------

def _plane_frame(o_M_c: np.ndarray, center: Sequence[float], normal: Sequence[float]):
    """A planar circle's frame in camera coordinates: unit normal n, centre c and two unit
    in-plane axes e1, e2 (n, e1, e2 right-handed)."""
    n = o_M_c[:3, :3].T @ np.asarray(normal, dtype=float)
    n /= np.linalg.norm(n)
    c = to_camera(o_M_c, center)
    e1 = np.cross(n, [0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return n, c, e1, np.cross(n, e1)


def sphere_conic(camera: CameraParameters, o_M_c: np.ndarray, center: Sequence[float],
                 radius: float) -> np.ndarray:
    """Image conic (3x3, pixel homogeneous coordinates) of a sphere's outline.

    The rays tangent to a sphere of centre ``S`` (camera frame) and radius ``rho`` form
    the cone ``(d . S)^2 = (|S|^2 - rho^2) |d|^2``; in normalised coordinates
    ``C_n = S S^T - (|S|^2 - rho^2) I``, in pixels ``C = K^-T C_n K^-1``.
    """
    S = to_camera(o_M_c, center)
    Cn = np.outer(S, S) - (S @ S - radius ** 2) * np.eye(3)
    Ki = np.linalg.inv(camera.K)
    return Ki.T @ Cn @ Ki


def circle_conic(camera: CameraParameters, o_M_c: np.ndarray, center: Sequence[float],
                 normal: Sequence[float], radius: float) -> np.ndarray:
    """Image conic (3x3, pixels) of a planar circle (centre, unit normal in Sigma_0, radius [m]).

    The plane homography ``H = K [e1 e2 c]`` (camera frame) maps the unit circle
    ``diag(1, 1, -rho^2)`` to ``C = H^-T diag(1, 1, -rho^2) H^-1``.
    """
    n, c, e1, e2 = _plane_frame(o_M_c, center, normal)
    H = camera.K @ np.column_stack([e1, e2, c])
    Hi = np.linalg.inv(H)
    return Hi.T @ np.diag([1.0, 1.0, -radius ** 2]) @ Hi


@dataclass(frozen=True)
class Sphere:
    """A sphere marker: ``center`` in Sigma_0 [m], ``radius`` [m], RGB ``color``."""

    center: Sequence[float]
    radius: float
    color: Color = (255, 0, 0)


@dataclass(frozen=True)
class Ring:
    """A flat ring (annulus) of mid-radius ``radius`` and half-width ``tube`` [m], facing ``normal``.

    A model of the plant's torus target (ring radius 20 mm, tube 3-4 mm): seen nearly face-on a
    torus' outline is that of the annulus between ``radius -+ tube``. ``normal=None`` makes it
    face the head centre given to :func:`stereo_scene`.
    """

    center: Sequence[float]
    radius: float
    tube: float
    color: Color = (0, 255, 0)
    normal: Sequence[float] | None = None


@dataclass(frozen=True)
class Torus:
    """A torus marker (the plant's target): ring ``radius`` and ``tube`` radius [m], facing ``normal``.

    Drawn by ray casting: a pixel sub-sample is inside when its ray passes within ``tube`` of
    the ring's centre circle. ``normal=None`` makes it face the head centre.
    """

    center: Sequence[float]
    radius: float
    tube: float
    color: Color = (0, 255, 0)
    normal: Sequence[float] | None = None


def torus_coverage(camera: CameraParameters, o_M_c: np.ndarray, center: Sequence[float],
                   normal: Sequence[float], radius: float, tube: float, k: int = 8) -> np.ndarray:
    """Pixel coverage of a torus (centre, unit normal in Sigma_0, ring and tube radii [m])."""
    n, c, e1, e2 = _plane_frame(o_M_c, center, normal)
    phi = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    Ki = np.linalg.inv(camera.K)

    def circle(ph):
        return c + radius * (np.cos(ph)[..., None] * e1 + np.sin(ph)[..., None] * e2)

    def ray_dist2(X, r):  # squared distance of points X (..., 3) from rays r (..., 3) through 0
        return np.einsum("...k,...k->...", X, X) - np.einsum("...k,...k->...", X, r) ** 2

    def sdf(u, v):
        shp = np.shape(u)
        r = np.stack([np.ravel(u), np.ravel(v), np.ones(np.size(u))], axis=-1) @ Ki.T
        r /= np.linalg.norm(r, axis=1, keepdims=True)
        out = np.empty(len(r))
        for s0 in range(0, len(r), 4096):
            rr = r[s0:s0 + 4096]
            d2 = ray_dist2(circle(phi)[None, :, :], rr[:, None, :])
            ph = phi[np.argmin(d2, axis=1)]
            h = 1e-4
            for _ in range(4):  # Newton on the circle angle
                f0 = ray_dist2(circle(ph), rr)
                fp, fm = ray_dist2(circle(ph + h), rr), ray_dist2(circle(ph - h), rr)
                g, H = (fp - fm) / (2 * h), (fp - 2 * f0 + fm) / (h * h)
                ph = ph - np.where(H > 0, g / np.where(H > 0, H, 1), 0)
            X = circle(ph)
            depth = np.einsum("ik,ik->i", X, rr)
            out[s0:s0 + 4096] = (np.sqrt(np.maximum(ray_dist2(X, rr), 0)) - tube) * camera.px / depth
        return out.reshape(shp)
    C = circle_conic(camera, o_M_c, center, normal, radius + tube)
    centre = np.linalg.solve(C[:2, :2], -C[:2, 2])
    half = np.sqrt(np.abs(np.diag(np.linalg.inv(C[:2, :2]) * (centre @ C[:2, :2] @ centre - C[2, 2]))))
    bbox = (centre[0] - half[0], centre[1] - half[1], centre[0] + half[0], centre[1] + half[1])
    return coverage_from_sdf((camera.width, camera.height), sdf, bbox, k)


@dataclass(frozen=True)
class StereoScene:
    """Both eyes' images (float64 (h, w, 3)), camera poses and true centre projections [px].

    ``truth[i]`` = ((u_L, v_L), (u_R, v_R)) of ``markers[i]``; ``normals_camera[i]`` the
    ring's unit normal in the (left, right) camera frames (None for spheres).
    """

    left: np.ndarray
    right: np.ndarray
    o_M_l: np.ndarray
    o_M_r: np.ndarray
    truth: list[np.ndarray]
    normals_camera: list[tuple[np.ndarray, np.ndarray] | None]


def stereo_scene(camera: CameraParameters, o_M_l: np.ndarray, o_M_r: np.ndarray,
                 markers: Sequence[Sphere | Ring | Torus], head: Sequence[float] | None = None,
                 background: Color = (128, 128, 128), k: int = 8) -> StereoScene:
    """Render spheres and rings in both cameras, painted in the order given (later on top).

    ``head``: the point rings with ``normal=None`` face (the baseline centre).
    """
    size = (camera.width, camera.height)
    images, truth, normals = [], [[] for _ in markers], [None] * len(markers)
    for eye, M in enumerate((o_M_l, o_M_r)):
        layers = []
        for i, mk in enumerate(markers):
            if isinstance(mk, Sphere):
                layers.append((conic(size, sphere_conic(camera, M, mk.center, mk.radius), k), mk.color))
            else:  # Ring or Torus
                n = mk.normal
                if n is None:
                    n = np.asarray(head, dtype=float) - np.asarray(mk.center, dtype=float)
                n = np.asarray(n, dtype=float) / np.linalg.norm(n)
                if isinstance(mk, Torus):
                    cov = torus_coverage(camera, M, mk.center, n, mk.radius, mk.tube, k)
                else:
                    cov = (conic(size, circle_conic(camera, M, mk.center, n, mk.radius + mk.tube), k)
                           - conic(size, circle_conic(camera, M, mk.center, n, mk.radius - mk.tube), k))
                layers.append((np.clip(cov, 0, 1), mk.color))
                nc = M[:3, :3].T @ n
                normals[i] = (nc,) if eye == 0 else (normals[i][0], nc)
            truth[i].append(camera.meter_to_pixel(project(M, np.asarray(mk.center, dtype=float))))
        images.append(compose(size, background, layers))
    return StereoScene(images[0], images[1], o_M_l, o_M_r, [np.array(t) for t in truth],
                       [None if n is None else tuple(n) for n in normals])
