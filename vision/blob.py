"""A colour blob tracker in the spirit of ViSP's vpDot2, on OpenCV and numpy.

Per pixel ``p`` the marker colour ``m`` and the local background ``b`` give a *coverage*
estimate ``s = (p - b).(m - b) / |m - b|^2`` (1 on the marker, 0 on the background, linear
in between: exact for anti-aliased flat colours, ``p = c m + (1 - c) b``) and a colour
residual ``r = |p - b - s (m - b)| / |m - b|`` (how far ``p`` is off the background-marker
line: large on other colours). Pixels with ``s > 0.5 level`` and ``r < 0.6`` form the mask,
its connected components the candidates; the chosen blob's centre is the first moment of
the weights ``w = clip(s / level, 0, 1)`` over the component grown by 2 px, so edge pixels
count by their coverage rather than by a threshold. ``level`` is the median ``s`` of the
blob's interior (1 on flat colours; follows brightness changes and the lit interior).

Tracking (vpDot2): search a window ``window_factor`` times the blob size around the
predicted position; candidates must not outgrow the previous whole blob (vpDot2's size test,
its growth side: area below ``A / p_s^2``, bounding-box width and height at most
``(w + 1) / p_s - 1``, ``p_s`` = 0.65; a candidate may shrink, as a marker sliding behind the
other or the arm does); the nearest valid one wins. Otherwise the window is doubled and
searched again up to the whole image; then :class:`FeatureLostError`. Given a window (float32
supersampled render plus its origin ``(u0, v0)`` in the full image) the tracker cannot grow it
itself: it raises and :meth:`BlobTracker.window` asks for a larger one next frame.

Coordinates are full-image pixels (u, v), u right, v down, pixel centres at integers;
``bbox = (u_min, v_min, width, height)``. ViSP's vpImagePoint is (i, j) = (v, u).

Shape models (the tracked centre is the image of the marker's 3-D centre):
``shape="sphere"``: :func:`sphere_center` (from the blob's moments), or
:func:`sphere_center_arcs` where an occluder touches it; ``shape="ring"``: the pole of the
vanishing line with respect to its edges, from :func:`ring_conics` (moments of the hole and
the filled disc) when the ring is whole, else from :func:`ring_center` (edge points along
rays that miss the occluder). Measured on paper-1's recorded windows (320x240, default k = 4,
12 s: 626 ring windows, 471 whole sphere windows and 155 touched by an occluder; each
estimator called back to back on its windows, best of 10, 2026-12-17): the fast estimators
cost 5-11 us a window compiled (17-34 us on the numpy path), the occlusion-proof ones 54-75 us
(183-213 us).

Size: over 500 lines because the tracker and its four centre estimators share one representation
(the coverage weights and the component mask of a window, in full-image coordinates) and one set
of conventions stated above; each estimator is a function of that representation with its own
test against frames of known centre, and the tracker picks among them by what the mask shows
(whole or occluded), so they are read and changed together.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from lvs.model.camera import CameraParameters

try:  # the compiled per-blob pass (vision/_compiled.py); the numpy/OpenCV path is its reference
    from lvs.vision import _compiled
except ImportError:  # numba not installed
    _compiled = None

#: Use :mod:`lvs.vision._compiled` for each blob's pass (score, mask, components, choice, weights,
#: moments) and the centre estimators' inner loops (same results within float32 rounding;
#: tests/test_tracker_compiled.py compares the two paths). False: numpy and OpenCV.
COMPILED = _compiled is not None

__all__ = [
    "FeatureLostError", "Blob", "BlobTracker", "MARKER_COLORS", "parse_color",
    "coverage_map", "moments_of", "sphere_center", "sphere_center_from_conic", "sphere_center_arcs",
    "ring_center", "ring_conics", "conic_from_moments", "fit_conic", "pole_center",
    "ring_normal_in_camera", "read_image", "ImageReadError", "track_image",
]

MARKER_COLORS = {"hand": (255.0, 0.0, 0.0), "target": (0.0, 255.0, 0.0)}
"""The plant's flat marker colours (RGB): hand sphere pure red, target ring pure green."""

_BOX_VARIANCE = 1.0 / 12.0  # variance a pixel's box filter adds to a coverage image [px^2]
_NO_K = np.eye(3)  # the compiled pass's intrinsics argument for a tracker without a camera (shape "disc")
_NO_K.flags.writeable = False
_NO_B = np.zeros(3, np.float32)  # ... and its background and score vector arguments when they are not known
_NO_B.flags.writeable = False
_K3, _K5 = np.ones((3, 3), np.uint8), np.ones((5, 5), np.uint8)
_R2_MAX = np.float32(0.36)  # the mask's largest squared colour residual (r < 0.6)


class FeatureLostError(RuntimeError):
    """No valid blob was found (nothing of the colour, or nothing matching the previous blob)."""


class ImageReadError(OSError):
    """An image file is missing or is not a readable PNG/JPEG."""


def parse_color(spec: str | Sequence[float]) -> tuple[float, float, float]:
    """``"hand"``, ``"target"``, ``"R,G,B"`` (0..255) or a sequence of three numbers -> RGB."""
    if isinstance(spec, str):
        if spec.lower() in MARKER_COLORS:
            return MARKER_COLORS[spec.lower()]
        parts = spec.split(",")
        try:
            rgb = tuple(float(x) for x in parts)
        except ValueError:
            rgb = ()
        if len(rgb) != 3:
            raise ValueError(f"colour {spec!r}: give 'hand', 'target' or R,G,B (three numbers 0..255)")
    else:
        rgb = tuple(float(x) for x in spec)
        if len(rgb) != 3:
            raise ValueError(f"colour {spec!r}: need three numbers R,G,B")
    if not all(0 <= c <= 255 for c in rgb):
        raise ValueError(f"colour {spec!r}: components must be within 0..255")
    return rgb  # type: ignore[return-value]


@dataclass(frozen=True)
class Blob:
    """One tracked blob, full-image pixel coordinates.

    Attributes
    ----------
    u, v : float
        Centre [px]: the image of the marker's centre (shape-corrected if a shape model
        was applied, else the coverage-weighted centroid).
    area : float
        Coverage area [px^2] (sum of weights).
    bbox : (u_min, v_min, width, height)
        Integer bounding box of the thresholded blob [px].
    partial : bool
        Occluded by another colour, or cut by the image or window edge: the centre may be biased.
    border : bool
        Touches the image edge.
    centroid : (float, float)
        Raw coverage-weighted centroid [px].
    mu : ndarray, shape (2, 2)
        Central second moments of the weights [px^2] (u, v order).
    method : str
        ``"centroid"``, ``"sphere"``, ``"sphere-arcs"`` (fitted to the visible outline) or ``"ring-pole"``.
    ambiguous : bool
        Another blob of the colour lies within two blob sizes of the predicted position: which
        one is the marker cannot be told from this frame (a same-coloured distractor passing).
    """

    u: float
    v: float
    area: float
    bbox: tuple[int, int, int, int]
    partial: bool
    border: bool
    centroid: tuple[float, float]
    mu: np.ndarray = field(repr=False)
    method: str = "centroid"
    ambiguous: bool = False

    @property
    def center(self) -> np.ndarray:
        """(u, v) [px], shape (2,)."""
        return np.array([self.u, self.v])

    @property
    def reliable(self) -> bool:
        """Whole, or occluded but measured from its visible outline (sphere-arcs, ring-pole),
        and not :attr:`ambiguous`."""
        if self.ambiguous:
            return False
        return not self.partial or (not self.border and self.method in ("sphere-arcs", "ring-pole"))

    @property
    def flags(self) -> list[str]:
        """Names of the raised flags: a subset of ``["partial", "border"]``."""
        return [n for n in ("partial", "border") if getattr(self, n)]

    def to_dict(self) -> dict:
        """JSON-ready summary (u, v, area, bbox, flags, method)."""
        return {"u": self.u, "v": self.v, "area": self.area, "bbox": list(self.bbox),
                "flags": self.flags, "method": self.method}


def _rgb32(region: np.ndarray) -> np.ndarray:
    """The region's RGB pixels as float32 (h, w, 3)."""
    p = np.asarray(region, dtype=np.float32)
    if p.ndim != 3 or p.shape[2] < 3:
        raise ValueError(f"expected an RGB image of shape (h, w, 3), got shape {p.shape}")
    if p.shape[2] > 3:
        p = np.ascontiguousarray(p[..., :3])
    return p


def _prepare(region: np.ndarray, color: Sequence[float], background: Sequence[float] | None,
             unmix: Sequence[Sequence[float]] = (), achromatic: bool = False):
    """float32 RGB pixels, background b, |d|^2 (d = m - b) and the score vector w.

    ``s = (p - b) . w`` with ``w = d' / (d . d')``, where ``d'`` is ``d`` with the directions
    of the ``unmix`` colours (``c - b``) and, if ``achromatic``, the grey axis (1, 1, 1)
    projected out: a pixel mixing background, greys and those colours scores 0, one mixing
    in the marker scores its coverage exactly (see module docstring).
    """
    p = _rgb32(region)
    if background is None and COMPILED:
        b = _compiled.edge_median(p)  # the same median, in one call
    elif background is None:
        edge = np.concatenate([p[0, ::2], p[-1, ::2], p[::2, 0], p[::2, -1]])
        k = len(edge) // 2
        b = np.partition(edge, k, axis=0)[k]  # per-channel median
    else:
        b = np.asarray(background, dtype=np.float32)
    dd, w = _score_vector(tuple(color), tuple(b.tolist()), tuple(tuple(c) for c in unmix),
                             bool(achromatic))
    return p, b, dd, w


@functools.lru_cache(maxsize=256)
def _score_vector(color: tuple, b: tuple, unmix: tuple, achromatic: bool):
    """|d|^2 (d = m - b) and the score vector w of :func:`_prepare`, cached: the background
    of a tracked window repeats from frame to frame, and the QR costs more than the rest."""
    b = np.asarray(b, dtype=np.float32)
    d = np.asarray(color, dtype=np.float32) - b
    dd = float(d @ d)
    if dd < 100.0:  # colours closer than 10 grey levels: nothing to measure
        raise FeatureLostError("marker colour equals the background colour; give the background or "
                               "another colour")
    E = [np.asarray(c, dtype=np.float64) - b for c in unmix] + ([np.ones(3)] if achromatic else [])
    dp = d.astype(np.float64)
    if E:
        Q, _ = np.linalg.qr(np.column_stack(E))
        dp = dp - Q @ (Q.T @ dp)
    if float(dp @ d) < 0.05 * dd:
        raise FeatureLostError("marker colour cannot be told from the colours it is unmixed from")
    w = (dp / float(dp @ d)).astype(np.float32)
    w.flags.writeable = False
    return dd, w


def _score(p: np.ndarray, b: np.ndarray, w: np.ndarray, dd: float) -> tuple[np.ndarray, np.ndarray]:
    """Coverage estimate ``s = (p - b) . w`` and squared colour residual
    ``r^2 = |p - b - s d|^2 / |d|^2 = |p - b|^2 / |d|^2 - s^2`` (exact when ``w`` is ``d / |d|^2``;
    with unmixing, the residual from the background-marker line), both (h, w) float32."""
    q = p - b
    s = cv2.transform(q, w[None, :])
    r2 = cv2.transform(q * q, np.full((1, 3), 1.0 / dd, np.float32)) - s * s
    return s, r2


def _reject_achromatic(p: np.ndarray, b: np.ndarray, s: np.ndarray, color: Sequence[float],
                       unmix: tuple = ()) -> None:
    """Zero the score ``s`` (in place) where a pixel's colour is mostly grey.

    ``s_a`` is the score with the grey axis projected out (:func:`_prepare`'s ``achromatic``):
    a mixture of background, marker and greys has ``s_a`` = its marker share, a grey, black or
    white pixel ``s_a = 0`` whatever its ``s``. Where ``s_a < 0.4 s`` the pixel's score owes
    more to grey than to the marker's colour: it is no marker (a grey disc, a black dot, a
    grey bar over the marker), yet a shaded marker (dimmed towards black, ``s_a / s >= 0.5``
    down to a third of its brightness) keeps its full score.
    """
    _, wa = _score_vector(tuple(color), tuple(np.asarray(b, dtype=np.float32).tolist()),
                          tuple(tuple(c) for c in unmix), True)
    sa = cv2.transform(p - b, wa[None, :])
    s[sa < 0.4 * s] = 0.0


def coverage_map(region: np.ndarray, color: Sequence[float],
                 background: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel coverage estimate ``s`` and colour residual ``r`` of a marker colour.

    Parameters
    ----------
    region : ndarray, shape (h, w, 3)
        RGB image or window, uint8 or float 0..255.
    color : RGB of the marker.
    background : RGB, optional
        Default: the per-channel median of the region's outermost pixels.

    Returns
    -------
    s, r : ndarray, shape (h, w), float32
    """
    p, b, dd, w = _prepare(region, color, background)
    s, r2 = _score(p, b, w, dd)
    return s, np.sqrt(np.maximum(r2, 0.0))


def moments_of(w: np.ndarray, origin: Sequence[float] = (0.0, 0.0)) -> tuple[float, np.ndarray, np.ndarray]:
    """Zeroth, first and central second moments of a weight image (``cv2.moments``).

    Returns
    -------
    m00 : float; c : ndarray (2,) centroid (u, v) [px]; mu : ndarray (2, 2) [px^2]
    """
    m = cv2.moments(np.asarray(w, dtype=np.float32))
    m00 = m["m00"]
    if m00 <= 0:
        raise FeatureLostError("blob has no weight")
    muu, muv, mvv = m["mu20"] / m00, m["mu11"] / m00, m["mu02"] / m00
    return m00, np.array([m["m10"] / m00 + origin[0], m["m01"] / m00 + origin[1]]), \
        np.array([[muu, muv], [muv, mvv]])


def conic_from_moments(centroid: Sequence[float], mu: np.ndarray) -> np.ndarray:
    """The ellipse whose uniform coverage has these moments, as a 3x3 conic (pixels).

    ``(p - c)^T (4 Sigma)^-1 (p - c) = 1`` with ``Sigma = mu - I/12``: a uniform ellipse of
    covariance ``Sigma`` has semi-axes twice its standard deviations, and the pixel box filter
    adds 1/12 px^2 to the variance of a coverage image.
    """
    cu, cv = float(centroid[0]), float(centroid[1])
    suu, suv, svv = mu[0][0] - _BOX_VARIANCE, mu[0][1], mu[1][1] - _BOX_VARIANCE
    k = 0.25 / (suu * svv - suv * suv)
    a, b, c = k * svv, -k * suv, k * suu  # A = (4 Sigma)^-1 = [[a, b], [b, c]]
    gu, gv = -(a * cu + b * cv), -(b * cu + c * cv)  # -A c
    return np.array([[a, b, gu], [b, c, gv], [gu, gv, -(gu * cu + gv * cv) - 1.0]])


def sphere_center(centroid: Sequence[float], mu: np.ndarray, camera: CameraParameters) -> np.ndarray:
    """Image of a sphere's centre from its outline's coverage moments (exact under perspective).

    The outline is the ellipse of :func:`conic_from_moments`; :func:`sphere_center_from_conic`.

    Returns
    -------
    ndarray, shape (2,): (u, v) [px]
    """
    if COMPILED:
        (cu, cv), ((muu, muv), (_, mvv)) = centroid, mu
        u, v = _compiled.sphere_center(float(cu), float(cv), float(muu), float(muv), float(mvv),
                                       _BOX_VARIANCE, _intrinsics(camera)[0])
        if math.isfinite(u) and math.isfinite(v):
            return np.array([u, v])
    return sphere_center_from_conic(conic_from_moments(centroid, mu), camera)


def sphere_center_from_conic(C: np.ndarray, camera: CameraParameters) -> np.ndarray:
    """Image of a sphere's centre from its outline conic ``C`` (3x3, pixels).

    In normalised coordinates the conic ``C_n = K^T C K`` is the cone of rays tangent to the
    sphere, a right circular cone ``a a^T - cos^2(phi) I`` (up to scale) whose axis ``a`` -- the
    eigenvector of the eigenvalue of unique sign -- points at the sphere's centre, whose
    image is ``K a / a_z`` (the outline's centroid is not: it is off by up to ~0.15 px here).
    """
    K = camera.K
    lam, vec = np.linalg.eigh(K.T @ C @ K)
    i = int(np.argmax(lam)) if (lam > 0).sum() == 1 else int(np.argmin(lam))
    p = K @ vec[:, i]
    return p[:2] / p[2]


@functools.lru_cache(maxsize=16)
def _intrinsics(camera: CameraParameters) -> tuple[np.ndarray, np.ndarray]:
    """``K`` and ``K^-1`` of a camera (3, 3), cached (read-only) for the compiled estimators."""
    K = camera.K
    out = (K, np.linalg.inv(K))
    for a in out:
        a.flags.writeable = False
    return out


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array (the same value), without its overhead (~4x faster here)."""
    n = len(a)
    part = np.partition(a, ((n - 1) // 2, n // 2))
    return float((part[(n - 1) // 2] + part[n // 2]) / 2)  # in a's dtype, as np.median


def fit_conic(points: np.ndarray) -> np.ndarray:
    """Ellipse through points (N, 2) [px] by direct least squares (Fitzgibbon; OpenCV's
    ``fitEllipseDirect``), as the 3x3 symmetric conic ``C`` with ``p^T C p = 0`` on the curve
    (p = (u, v, 1)) and ``C < 0`` inside.
    """
    P = np.asarray(points, dtype=float)
    if len(P) < 6:
        raise FeatureLostError(f"ring: only {len(P)} edge points, need at least 6 to fit an ellipse")
    m = P.mean(axis=0)
    (cu, cv), (w, h), deg = cv2.fitEllipseDirect((P - m).astype(np.float32))
    if not (w > 0 and h > 0 and math.isfinite(w * h)):
        raise FeatureLostError("ring: the edge points fit no ellipse")
    t = math.radians(deg)
    ct, st, ka, kb = math.cos(t), math.sin(t), 4.0 / (w * w), 4.0 / (h * h)
    a, b, c = ka * ct * ct + kb * st * st, (ka - kb) * ct * st, ka * st * st + kb * ct * ct
    cu, cv = cu + float(m[0]), cv + float(m[1])  # (p - c)^T [[a, b], [b, c]] (p - c) = 1
    gu, gv = -(a * cu + b * cv), -(b * cu + c * cv)
    return np.array([[a, b, gu], [b, c, gv], [gu, gv, -(gu * cu + gv * cv) - 1.0]])


def _conic_distance(C: np.ndarray, P: np.ndarray) -> np.ndarray:
    ph = np.column_stack([P, np.ones(len(P))])
    g = ph @ C
    return np.einsum("ij,ij->i", g, ph) / np.maximum(2 * np.hypot(g[:, 0], g[:, 1]), 1e-12)


def _robust_conic(P: np.ndarray) -> np.ndarray:
    """Conic fit with two rounds of rejecting points beyond 3 robust sigmas (min 0.05 px)."""
    if COMPILED:  # the same fit and rejections compiled; OpenCV's fit where its own refuses
        ok, C = _compiled.robust_conic(np.ascontiguousarray(P, dtype=float))
        if ok:
            return C
    keep = np.ones(len(P), bool)
    C = fit_conic(P)
    for _ in range(2):
        r = np.abs(_conic_distance(C, P))
        tol = max(3 * 1.4826 * _median(r[keep]), 0.05)
        new = r < tol
        if new.sum() < 6 or np.array_equal(new, keep):
            break
        keep = new
        C = fit_conic(P[keep])
    return C


def pole_center(C: np.ndarray, normal: Sequence[float], camera: CameraParameters) -> np.ndarray:
    """Image of a circle's centre: the pole ``C^-1 l`` of its plane's vanishing line ``l = K^-T n``.

    ``normal``: the circle plane's normal in the camera frame (x right, y down, z forward);
    its sign does not matter. Returns (u, v) [px].
    """
    l0, l1, l2 = _vanishing_line(normal, camera)
    (a, b, d), (_, c, e), (_, _, f) = C.tolist()  # symmetric: p ~ adj(C) l (scale cancels)
    p0 = (c * f - e * e) * l0 + (d * e - b * f) * l1 + (b * e - c * d) * l2
    p1 = (d * e - b * f) * l0 + (a * f - d * d) * l1 + (b * d - a * e) * l2
    p2 = (b * e - c * d) * l0 + (b * d - a * e) * l1 + (a * c - b * b) * l2
    return np.array([p0 / p2, p1 / p2])


def _vanishing_line(normal: Sequence[float], camera: CameraParameters) -> tuple[float, float, float]:
    """``l = K^-T n`` [px^-1] of a plane with this normal (camera frame), as three floats."""
    nx, ny, nz = float(normal[0]), float(normal[1]), float(normal[2])
    l0, l1 = nx / camera.px, ny / camera.py
    return l0, l1, nz - camera.u0 * l0 - camera.v0 * l1


_RAY_STEP = 0.25  # sample spacing along a ray [px]


@functools.lru_cache(maxsize=1)
def _remap_grid32() -> bool:
    """Whether this OpenCV's ``cv2.remap`` rounds float positions to 1/32 px (OpenCV 4's
    fixed-point maps) rather than interpolating at them (OpenCV 5.1): 0.03 px into a 0-to-1
    ramp gives 0.03125 or 0.03."""
    ramp = np.array([[0.0, 1.0]], np.float32)
    x, y = np.array([[0.03]], np.float32), np.zeros((1, 1), np.float32)
    return abs(float(cv2.remap(ramp, x, y, cv2.INTER_LINEAR)[0, 0]) - 0.03125) < 1e-6


@functools.lru_cache(maxsize=64)
def _rays(n_rays: int, n_samples: int):
    """Sample radii (n_samples,), unit directions (n_rays, 2) and the (n_rays, n_samples) offsets
    u, v of ``n_rays`` rays from the origin, cached (read-only)."""
    rho = np.arange(n_samples, dtype=np.float32) * np.float32(_RAY_STEP)
    phi = np.arange(n_rays) * (2 * np.pi / n_rays)
    dirs = np.column_stack([np.cos(phi), np.sin(phi)])
    out = (rho, dirs, (rho[None, :] * dirs[:, :1]).astype(np.float32),
           (rho[None, :] * dirs[:, 1:]).astype(np.float32))
    for a in out:
        a.flags.writeable = False
    return out


def _ray_table(shape: tuple[int, int], c0: Sequence[float], origin: Sequence[float], n_rays: int):
    """:func:`_rays` reaching from ``c0`` (full image) to the farthest corner of an array of this
    ``shape`` whose top-left pixel is at ``origin``."""
    h, wd = shape
    cu, cv = float(c0[0]) - float(origin[0]), float(c0[1]) - float(origin[1])
    du, dv = max(abs(cu), abs(wd - 1 - cu)), max(abs(cv), abs(h - 1 - cv))
    return _rays(n_rays, int(math.hypot(du, dv) / _RAY_STEP) + 2)  # to the farthest corner


def _ray_integrals(w: np.ndarray, origin: Sequence[float], c0: Sequence[float],
                   foreign: np.ndarray | None, n_rays: int, return_profiles: bool = False):
    """Coverage integrals ``A0 = int w drho``, ``A1 = int w rho drho`` along rays from ``c0``.

    Returns ok (rays clear of ``foreign`` pixels and with enough coverage), A0, A1, the unit
    directions (n_rays, 2) and ``c0`` in the coordinates of ``w``; with ``return_profiles`` also
    the sampled profiles (n_rays, n_samples) and whether each starts inside (above 0.95) and
    leaves once (never rises by more than 0.05 after falling).
    """
    c = np.array([float(c0[0]) - float(origin[0]), float(c0[1]) - float(origin[1])])
    rho, dirs, ray_u, ray_v = _ray_table(w.shape, c0, origin, n_rays)
    if COMPILED:  # the same samples as cv2.remap's, in one pass
        f32 = np.zeros((0, 0), np.float32) if foreign is None else foreign.astype(np.float32)
        ws, A0, A1, ok, once = _compiled.ray_profiles(w.astype(np.float32, copy=False), f32, np.float32(c[0]),
                                                      np.float32(c[1]), ray_u, ray_v, _RAY_STEP,
                                                      _remap_grid32())
        return (ok, A0, A1, dirs, c, ws, once) if return_profiles else (ok, A0, A1, dirs, c)
    map_u, map_v = ray_u + np.float32(c[0]), ray_v + np.float32(c[1])
    ws = cv2.remap(w.astype(np.float32), map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    A0 = ws.sum(axis=1) * _RAY_STEP
    A1 = (ws @ rho) * _RAY_STEP
    ok = A0 > 0.4 * _median(A0[A0 > 0]) if np.any(A0 > 0) else np.zeros(n_rays, bool)
    if foreign is not None and foreign.any():
        # Only an occluder sharing pixels with the marker's own band spoils a ray; foreign
        # pixels elsewhere on it (the hand inside the ring's hole) do not, since the colour
        # unmixing already scores them zero. (Two one-channel remaps: 4x faster than one of two.)
        fs = cv2.remap(foreign.astype(np.float32), map_u, map_v, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT)
        ok &= (fs * (ws > 0.01)).max(axis=1) <= 0.0
    if return_profiles:
        drop = np.maximum.accumulate(ws[:, ::-1], axis=1)[:, ::-1]  # max of w from rho on
        once = (ws[:, 0] > 0.95) & np.all(drop - ws <= 0.05, axis=1)
        return ok, A0, A1, dirs, c, ws, once
    return ok, A0, A1, dirs, c


def ring_center(w: np.ndarray, origin: Sequence[float], c0: Sequence[float], camera: CameraParameters,
                normal: Sequence[float], foreign: np.ndarray | None = None,
                n_rays: int = 72) -> tuple[np.ndarray, int]:
    """Image of a ring's centre from its coverage weights, robust to a hidden sector.

    Along each ray from ``c0`` (a point inside the ring's hole) the coverage integrals
    ``A0 = int w drho`` and ``A1 = int w rho drho`` give the inner and outer edge crossings
    ``rho = A1/A0 -+ A0/2`` (exact for a ray crossing a band of coverage once; a symmetric
    blur leaves both integrals unchanged). Rays that meet ``foreign`` pixels (an occluder)
    or carry too little coverage are dropped; an ellipse is fitted robustly to each edge's
    points and the centre is the mean of their :func:`pole_center`.

    Parameters
    ----------
    w : ndarray (h, wd), coverage weights of the ring alone (0 elsewhere).
    origin : (u0, v0) of ``w``'s top-left pixel in the full image.
    c0 : (u, v) full-image point inside the hole (the centroid, or the last centre).
    normal : ring plane's normal in the camera frame (see :func:`ring_normal_in_camera`).
    foreign : bool (h, wd), optional; pixels of another colour.

    Returns
    -------
    center : ndarray (2,) [px]; n_used : number of rays used
    """
    ok, A0, A1, dirs, c = _ray_integrals(w, origin, c0, foreign, n_rays)
    if ok.sum() < 12:
        raise FeatureLostError(f"ring: only {int(ok.sum())} of {n_rays} rays see an unoccluded ring")
    o = np.asarray(origin, dtype=float)
    if COMPILED:  # edges, robust conics and poles compiled; the reference where a fit is refused
        status, u, v = _compiled.ring_edges(ok, A0, A1, dirs, o[0] + c[0], o[1] + c[1],
                                            *_vanishing_line(normal, camera))
        if status == 0:
            return np.array([u, v]), int(ok.sum())
    mid = A1[ok] / A0[ok]
    half = 0.5 * A0[ok]
    centres = []
    for r_edge in (mid - half, mid + half):
        pts = o + c + r_edge[:, None] * dirs[ok]
        centres.append(pole_center(_robust_conic(pts), normal, camera))
    return np.mean(centres, axis=0), int(ok.sum())


def ring_conics(w: np.ndarray, ring: np.ndarray,
                origin: Sequence[float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray] | None:
    """Outer and inner edge ellipses of a whole ring from coverage moments, or None.

    The hole is the non-ring pixels the ring encloses (not reached from the outside). Its coverage
    ``h = 1 - w`` over the hole grown by a pixel (to take in the inner edge's mixed pixels)
    has the moments of the inner ellipse, and ``w + h`` those of the outer one
    (:func:`conic_from_moments`): exact for ellipses, at a fraction of :func:`ring_center`'s
    cost. None when the ring encloses no hole, or its band is a pixel wide (the grown hole
    would take in the outside): then :func:`ring_center` is the estimator. A band so thin
    that its pixels mix hole and outside biases the two ellipses apart, which the caller's
    agreement test (:meth:`BlobTracker._ring_pole`) catches.

    Parameters
    ----------
    w : ndarray (h, wd), coverage weights of the ring alone (0 elsewhere).
    ring : bool (h, wd), the ring's pixels, with background all round them.
    origin : (u0, v0) of ``w``'s top-left pixel in the full image.

    Returns
    -------
    (outer, inner) : two 3x3 conics in full-image pixels, or None
    """
    if COMPILED:  # flood fill, grown hole and both moments in one pass
        status, outer, inner = _compiled.ring_conics(np.asarray(w, dtype=np.float32),
                                                     np.asarray(ring, dtype=bool), float(origin[0]),
                                                     float(origin[1]), _BOX_VARIANCE)
        if status == 2:
            raise FeatureLostError("blob has no weight")
        return (outer, inner) if status == 0 else None
    if ring[0, 0]:
        return None
    region = (~ring).view(np.uint8) * np.uint8(2)  # 2: not ring
    cv2.floodFill(region, None, (0, 0), 1, flags=4)  # 1: outside, reached from the corner
    hole = (region == 2).view(np.uint8)
    if not hole.any():
        return None  # the ring is open: no hole
    hole = cv2.dilate(hole, _K3)
    if np.any(hole & (region == 1).view(np.uint8)):
        return None  # a band a pixel wide: the grown hole reaches the outside
    h = (1.0 - w) * hole
    conics = []
    for m in (w + h, h):
        _, c, mu = moments_of(m, origin)
        conics.append(conic_from_moments(c, mu))
    return conics[0], conics[1]


def sphere_center_arcs(w: np.ndarray, origin: Sequence[float], pieces: Sequence[np.ndarray],
                       camera: CameraParameters, foreign: np.ndarray | None = None,
                       n_rays: int = 90) -> tuple[np.ndarray, int]:
    """Image of a sphere's centre from the visible arcs of its outline (occluded or occluding).

    From the deepest point of each visible piece (a bool mask in ``w``'s coordinates), rays
    whose coverage starts at 1 and falls once give the outline at ``rho = A0 = int w drho``;
    rays meeting ``foreign`` pixels are dropped. The outline's rays ``X_i`` (unit vectors
    through ``K^-1 (u, v, 1)``) lie on the cone of axis ``a`` and half-angle ``phi``:
    ``a . X_i = cos(phi)``, a plane fit (3 parameters, well-posed on a short arc), robust to
    outliers; the centre is ``K a / a_z``.

    Returns
    -------
    center : ndarray (2,) [px]; n_used : number of edge points used
    """
    o = np.asarray(origin, dtype=float)
    pts = []
    for piece in pieces:
        framed = np.zeros((piece.shape[0] + 2, piece.shape[1] + 2), np.uint8)  # a zero border
        framed[1:-1, 1:-1] = piece
        dist = cv2.distanceTransform(framed, cv2.DIST_L2, 5)[1:-1, 1:-1]
        vi, ui = divmod(int(np.argmax(dist)), dist.shape[1])  # its row and column
        c0 = o + (ui, vi)
        ok, A0, _, dirs, c, _, once = _ray_integrals(w, o, c0, foreign, n_rays, return_profiles=True)
        ok &= once  # starts inside, leaves once
        pts.append(o + c + A0[ok, None] * dirs[ok])
    P = np.concatenate(pts) if pts else np.zeros((0, 2))
    if len(P) < 8:
        raise FeatureLostError(f"sphere: only {len(P)} outline points visible, need 8")
    if COMPILED:  # the same robust cone fit, compiled
        u, v, n_kept = _compiled.cone_axis(np.ascontiguousarray(P, dtype=float), *_intrinsics(camera))
        return np.array([u, v]), int(n_kept)
    X = np.column_stack([P, np.ones(len(P))]) @ np.linalg.inv(camera.K).T
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    keep = np.ones(len(X), bool)
    for _ in range(3):
        m = X[keep].mean(axis=0)
        a = np.linalg.eigh(np.cov((X[keep] - m).T))[1][:, 0]
        r = np.abs((X - m) @ a)
        tol = max(3 * 1.4826 * _median(r[keep]), 1e-5)
        new = r < tol
        if new.sum() < 8 or np.array_equal(new, keep):
            break
        keep = new
    p = camera.K @ (a if a[2] > 0 else -a)
    return p[:2] / p[2], int(keep.sum())


def ring_normal_in_camera(ring_position: Sequence[float], head: Sequence[float],
                          o_M_c: np.ndarray) -> np.ndarray:
    """Unit normal, in a camera's frame, of a ring that faces the head centre.

    The ring's plane faces ``head`` (the baseline centre), so in Sigma_0 its normal is
    ``(head - P) / |head - P|``; in the camera frame it is ``0_R_c^T`` times that. ``P`` needs
    only be approximate (a triangulation of the uncorrected centres, or the commanded target):
    an error of a few millimetres tilts ``n`` by well under a degree, whose effect on the
    pole is second order (measured in tests/test_vision_shapes.py).

    Parameters
    ----------
    ring_position, head : array_like (3,), Sigma_0 [m]
    o_M_c : (4, 4) camera pose from :func:`lvs.model.camera.stereo_poses`.
    """
    n = np.asarray(head, dtype=float) - np.asarray(ring_position, dtype=float)
    return o_M_c[:3, :3].T @ (n / math.sqrt(n @ n))  # np.linalg.norm's sqrt(n . n), without its checks


class BlobTracker:
    """Track one colour blob across frames (vpDot2-like), full frames or rendered windows.

    Parameters
    ----------
    color : "hand", "target", "R,G,B" or RGB triple.
    image_size : (width, height), optional
        Full image size [px]; needed for windows (to tell the image edge from the window's).
        Learned from the first full frame otherwise.
    background : RGB, optional
        Known background colour; default: estimated from the searched region's edge.
    p_s : float
        vpDot2's size tolerance, its growth side: area below ``A / p_s^2``, width and height
        at most ``(x + 1) / p_s - 1`` of the last whole blob's (shrinking is allowed).
    window_factor : float
        Side of the tracking window in units of the blob's larger bbox side (doubled per loss;
        vpDot2 searches 5x when lost).
    min_pixels : int
        Smallest candidate (pixels of the mask).
    shape : {"disc", "sphere", "ring"}
        Centre model: coverage centroid; :func:`sphere_center`; :func:`ring_center` (pass the
        ring normal to :meth:`track`).
    camera : CameraParameters, required for "sphere" and "ring".
    foreign_tol : float
        Colour residual above which a pixel next to the blob counts as an occluder.
    unmix : sequence of colours
        Other marker colours whose mixtures with the background must score no coverage
        (the hand's red anti-aliased edge inside the ring's hole is no ring).
    achromatic : bool
        Also project out the grey axis from the coverage: greys (the arm, shading of a white
        background) score 0 and a shaded marker scores its brightness. Either way a pixel
        whose colour is mostly grey is never the marker (:func:`_reject_achromatic`): a grey
        or black blob is not found and a grey object over the marker is not merged into it.
    pole_tol_px, pole_tol_binary_px : float
        Ring: largest disagreement [px] between the centres of its outer and inner edge for
        the fast moment estimate, on coverage images and on all-or-nothing pixels
        (:meth:`_ring_pole`).

    State: ``last`` (the previous :class:`Blob` or None), ``level``, the window growth factor.
    """

    def __init__(self, color: str | Sequence[float], *, image_size: tuple[int, int] | None = None,
                 background: Sequence[float] | None = None, p_s: float = 0.65,
                 window_factor: float = 3.0, min_pixels: int = 4, shape: str = "disc",
                 camera: CameraParameters | None = None, foreign_tol: float = 0.3,
                 unmix: Sequence[Sequence[float]] = (), achromatic: bool = False,
                 pole_tol_px: float = 0.05, pole_tol_binary_px: float = 0.5) -> None:
        if shape not in ("disc", "sphere", "ring"):
            raise ValueError(f"shape must be 'disc', 'sphere' or 'ring', got {shape!r}")
        if shape != "disc" and camera is None:
            raise ValueError(f"shape={shape!r} needs camera=CameraParameters(...)")
        self.color = parse_color(color)
        if max(self.color) - min(self.color) < 30:
            raise ValueError(f"colour {tuple(int(c) for c in self.color)} is a grey: the coloured-marker "
                             "tracker never takes grey, black or white for a marker; for grey-level "
                             "dots use lvs.vision.dot (lvs track --gray)")
        self.image_size = image_size if image_size is not None else (
            (camera.width, camera.height) if camera is not None else None)
        self.background = None if background is None else np.asarray(background, dtype=float)
        self.p_s = p_s
        self.window_factor = window_factor
        self.min_pixels = min_pixels
        self.shape = shape
        self.camera = camera
        self.foreign_tol = foreign_tol
        self.unmix = tuple(parse_color(c) for c in unmix)
        self.achromatic = bool(achromatic)
        self.pole_tol_px, self.pole_tol_binary_px = float(pole_tol_px), float(pole_tol_binary_px)
        self._scores = None  # (b, 1/|d|^2, w, wa) of the last background seen (the compiled path's)
        # the compiled pass's arguments fixed at construction: has a background, it as float32,
        # K, the foreign residual threshold (float32)
        bg = self.background
        if bg is not None:  # read-only, as _NO_B: the one argument type warm_up compiled
            bg = np.array(bg, dtype=np.float32)
            bg.flags.writeable = False
        self._kernel_args = (bg is not None, _NO_B if bg is None else bg,
                             _NO_K if camera is None else _intrinsics(camera)[0],
                             np.float32(foreign_tol ** 2))
        if COMPILED:
            _compiled.warm_up()  # every kernel now, none first inside a (paced) loop
        self.reset()

    def reset(self) -> None:
        """Forget the track: the next call searches the whole image."""
        self.last: Blob | None = None
        self._prev_center: tuple[float, float] | None = None  # centre (u, v) of the blob before last
        self._ref: tuple[float, int, int] | None = None  # mask pixels, bbox w, h of the last blob
        self.level = 1.0
        self._grow = 1.0

    # ----- geometry of the search -----------------------------------------------------
    def predict(self) -> np.ndarray | None:
        """Predicted centre (u, v) [px]: constant velocity from the last two blobs."""
        uv = self._predicted()
        return None if uv is None else np.array(uv)

    def _predicted(self) -> tuple[float, float] | None:
        """:meth:`predict` as two floats (the same values)."""
        if self.last is None:
            return None
        u, v = self.last.u, self.last.v
        if self._prev_center is None:
            return u, v
        return 2 * u - self._prev_center[0], 2 * v - self._prev_center[1]

    def window(self, predicted: Sequence[float] | None = None,
               min_side: int = 24) -> tuple[int, int, int, int]:
        """Window ``(u0, v0, width, height)`` [px] to render or crop next frame.

        Centred on ``predicted`` (default :meth:`predict`), ``window_factor`` times the blob's
        size, doubled after each loss; the full image when there is no track.
        """
        if self.image_size is None:
            raise ValueError("window() needs image_size (give it to BlobTracker or track a full frame first)")
        W, H = self.image_size
        c = self._predicted() if predicted is None else predicted
        if c is None or self.last is None:
            return (0, 0, W, H)
        side = max(self.last.bbox[2], self.last.bbox[3]) * self.window_factor * self._grow
        side = int(np.ceil(max(side, min_side)))
        if side >= min(W, H):
            side_w, side_h = min(side, W), min(side, H)
        else:
            side_w = side_h = side
        u0 = min(max(round(float(c[0]) - side_w / 2), 0), W - side_w)
        v0 = min(max(round(float(c[1]) - side_h / 2), 0), H - side_h)
        return (u0, v0, side_w, side_h)

    # ----- one frame ----------------------------------------------------------------
    def track(self, image: np.ndarray, origin: Sequence[int] = (0, 0),
              predicted: Sequence[float] | None = None, normal: Sequence[float] | None = None) -> Blob:
        """Find the blob in a full frame or a window; update the track.

        Parameters
        ----------
        image : ndarray (h, w, 3)
            Full frame (uint8 or float) when ``origin == (0, 0)`` and its size is the image size;
            otherwise a window (e.g. the plant's float32 supersampled render) whose top-left
            pixel is at ``origin = (u0, v0)`` of the full image.
        predicted : (u, v), optional
            Where to look first (default :meth:`predict`; the whole image if no track).
        normal : (3,), optional
            The ring plane's normal in this camera's frame (shape "ring").

        Returns
        -------
        Blob, full-image coordinates.

        Raises
        ------
        FeatureLostError
            Nothing valid found; the track is kept, and the next window is larger.
        """
        img = np.asarray(image)
        h, w = img.shape[:2]
        o = (int(origin[0]), int(origin[1]))
        if self.image_size is None:
            if o != (0, 0):
                raise ValueError("a window needs image_size: give BlobTracker(image_size=(W, H)) or camera")
            self.image_size = (w, h)
        is_full = o == (0, 0) and (w, h) == tuple(self.image_size)
        pred = self._predicted() if predicted is None else np.asarray(predicted, dtype=float)
        try:
            if not is_full or self.last is None:
                blob = self._search(img, o, pred, validate=self.last is not None, window_edge=not is_full,
                                    normal=normal)
            else:
                blob = None
                win = self.window(pred)
                while True:
                    u0, v0, ww, wh = win
                    crop = img[v0:v0 + wh, u0:u0 + ww]
                    whole = ww >= w and wh >= h
                    try:
                        blob = self._search(crop, (u0, v0), pred, validate=True,
                                            window_edge=not whole, normal=normal)
                        if not self._cut or whole:
                            break
                    except FeatureLostError:
                        if whole:
                            raise
                    self._grow *= 2  # lost, or cut by the crop: search a larger window
                    win = self.window(pred)
        except FeatureLostError:
            self._grow = min(self._grow * 2, 64.0)
            raise
        self._grow = 2.0 if self._cut else 1.0  # a window that cut the blob: a larger one next
        if blob.ambiguous and self.last is not None:
            return blob  # keep predicting from the last unambiguous blob, not from a look-alike
        self._prev_center = None if self.last is None else (self.last.u, self.last.v)
        self.last = blob
        return blob

    def recenter_ring(self, normal: Sequence[float]) -> Blob:
        """Recompute the last ring blob's centre (:meth:`_ring_pole`) with this ``normal``.

        For a caller that learns the ring's normal only after tracking (e.g. from the stereo
        triangulation of the centroids); the weights of the last frame are reused.
        """
        if self.last is None or self.shape != "ring":
            raise FeatureLostError("recenter_ring: no ring tracked yet")
        if not self._last_weights[4]:  # cut or on the border: no centre model
            return self.last
        centre = self._ring_pole(normal)  # may raise FeatureLostError
        b = self.last
        self.last = Blob(float(centre[0]), float(centre[1]), b.area, b.bbox, b.partial, b.border, b.centroid,
                         b.mu, "ring-pole", b.ambiguous)
        return self.last

    def _ring_pole(self, normal: Sequence[float]) -> np.ndarray:
        """The ring centre from the last frame's weights.

        The mean of the poles of :func:`ring_conics`' two edges when they agree within
        ``pole_tol_px`` (``pole_tol_binary_px`` on all-or-nothing pixels, whose quantisation
        alone scatters them by up to 0.4 px at 320x240): a hidden sector biases the two edges
        apart. Otherwise :func:`ring_center`, which drops the rays through the hidden sector.
        """
        wts, o, foreign, c, _, comp = self._last_weights
        if COMPILED:  # conics, poles, agreement test and the rays in one call
            l0, l1, l2 = _vanishing_line(normal, self.camera)
            _, dirs, ray_u, ray_v = _ray_table(wts.shape, c, o, 72)
            status, u, v, n_ok = _compiled.ring_pole(
                wts, comp, foreign, float(o[0]), float(o[1]), float(c[0]), float(c[1]), l0, l1, l2,
                self.pole_tol_px, self.pole_tol_binary_px, ray_u, ray_v, dirs, _RAY_STEP, _remap_grid32(),
                _BOX_VARIANCE)
            if status <= 1:
                return np.array([u, v])
            if status == 2:
                raise FeatureLostError("blob has no weight")
            if status == 3:
                raise FeatureLostError(f"ring: only {n_ok} of 72 rays see an unoccluded ring")
            return ring_center(wts, o, c, self.camera, normal, foreign)[0]  # a fit refused: the reference
        conics = ring_conics(wts, comp, o)
        if conics is not None:
            p_out, p_in = (pole_center(C, normal, self.camera) for C in conics)
            coverage = np.count_nonzero((wts > 0.02) & (wts < 0.98)) > 0
            tol = self.pole_tol_px if coverage else self.pole_tol_binary_px
            if np.hypot(*(p_out - p_in)) < tol:
                return 0.5 * (p_out + p_in)
        return ring_center(wts, o, c, self.camera, normal, foreign)[0]

    def _search(self, region: np.ndarray, origin: tuple[int, int], pred: np.ndarray | None,
                validate: bool, window_edge: bool, normal: Sequence[float] | None) -> Blob:
        if COMPILED:
            return self._search_compiled(_rgb32(region), origin, pred, validate, window_edge, normal)
        p, b, dd, w = _prepare(region, self.color, self.background, self.unmix, self.achromatic)
        s, r2 = _score(p, b, w, dd)
        mask = ((s > 0.5 * self.level) & (r2 < 0.36)).view(np.uint8)  # residual r < 0.6
        if not self.achromatic:  # a mostly grey pixel is never the marker, in either path
            _reject_achromatic(p, b, s, self.color, self.unmix)
            mask &= (s > 0.5 * self.level).view(np.uint8)
        n, lab, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        stats, cents = stats.tolist(), cents.tolist()  # Python lists: cheap to index per blob
        cand = [i for i in range(1, n) if stats[i][cv2.CC_STAT_AREA] >= self.min_pixels]
        if validate and self._ref is not None:
            a0, w0, h0 = self._ref
            ps = self.p_s
            ok = []
            for i in cand:
                group = self._group(i, stats, cand)
                a, bw, bh, _, _ = self._group_stats(group, stats)
                # vpDot2's size test against growth (a distractor merging in); shrinking is
                # allowed, since a marker sliding behind the other one or the arm shrinks, and
                # _measure flags such a blob partial.
                if a < a0 / (ps * ps) and bw + 1 <= (w0 + 1) / ps and bh + 1 <= (h0 + 1) / ps:
                    ok.append(i)
            cand = ok
        if not cand:
            what = "matching the previous blob" if validate else "of colour"
            raise FeatureLostError(f"no blob {what} {tuple(int(c) for c in self.color)} in the "
                                   f"{region.shape[1]}x{region.shape[0]} region at {origin}")
        ambiguous = False
        if pred is not None:
            pu, pv = float(pred[0]) - origin[0], float(pred[1]) - origin[1]
            dist = {i: math.hypot(cents[i][0] - pu, cents[i][1] - pv) for i in cand}
            best = min(cand, key=dist.__getitem__)
        else:
            best = max(cand, key=lambda i: stats[i][cv2.CC_STAT_AREA])
        group = self._group(best, stats, cand)
        if validate and pred is not None and self._ref is not None:
            reach = 2.0 * max(self._ref[1], self._ref[2])
            ambiguous = any(dist[i] < reach for i in cand if i not in group)
        blob = self._measure(r2, origin, s, lab, stats, group, window_edge, normal)
        return dataclasses.replace(blob, ambiguous=True) if ambiguous else blob

    def _search_compiled(self, p, origin, pred, validate, window_edge, normal) -> Blob:
        """:meth:`_search` with the background, score, mask, components, candidates, choice, weights,
        moments, edge tests and the sphere's centre in one compiled call
        (:func:`lvs.vision._compiled.track_blob`); the same blob. The score vectors of the last
        background are kept (:func:`_score_vector` of a new one, and the call again)."""
        grey = not self.achromatic  # a mostly grey pixel is never the marker, in either path
        ref = self._ref
        if validate and ref is not None:
            r_a, r_w, r_h = float(ref[0]), float(ref[1]), float(ref[2])
        else:
            r_a, r_w, r_h = -1.0, 0.0, 0.0
        side_ref = max(ref[1], ref[2]) if ref is not None and self.last is not None else -1
        if pred is None:
            pu = pv = 0.0
        else:
            pu, pv = float(pred[0]) - origin[0], float(pred[1]) - origin[1]
        has_bg, bg, K, foreign_r2 = self._kernel_args
        W, H = self.image_size
        known = self._scores is not None
        level = self.level
        while True:
            b_last, inv_dd, w, wa = self._scores if known else (_NO_B, 1.0, _NO_B, _NO_B)
            (status, lab_s, group, group_box, ambiguous, comp, wts, foreign, n_foreign, level,
             (cu, cv, muu, muv, mvv, m00), o, border, cut, sphere_uv, b) = _compiled.track_blob(
                p, bg, has_bg, b_last, known, w, wa, grey, inv_dd, np.float32(0.5 * level),
                _R2_MAX, self.min_pixels, r_a, r_w, r_h, self.p_s, side_ref,
                self.shape == "disc", pu, pv, pred is not None, level,
                foreign_r2, origin[0], origin[1], W, H, window_edge,
                self.shape == "sphere", K, _BOX_VARIANCE)
            if status != 3:
                break
            b_key = tuple(b.tolist())  # a new background: its score vectors (may raise)
            dd, w = _score_vector(self.color, b_key, self.unmix, self.achromatic)
            wa = _score_vector(self.color, b_key, self.unmix, True)[1] if grey else w
            b.flags.writeable = False  # the kept background, read-only as _NO_B (one signature)
            self._scores, known = (b, 1.0 / dd, w, wa), True
        if status == 1:
            what = "matching the previous blob" if validate else "of colour"
            raise FeatureLostError(f"no blob {what} {tuple(int(c) for c in self.color)} in the "
                                   f"{p.shape[1]}x{p.shape[0]} region at {origin}")
        self.level = level
        if status == 2:
            raise FeatureLostError("blob has no weight")
        mu = np.array([[muu, muv], [muv, mvv]])
        blob = self._conclude(origin, o, lab_s, group, group_box, comp, wts, foreign, n_foreign, m00,
                              (cu, cv), mu, border, cut, normal, sphere_uv)
        return dataclasses.replace(blob, ambiguous=True) if ambiguous else blob

    def _group(self, i: int, stats: np.ndarray, cand: list[int]) -> list[int]:
        """A ring hidden across a sector, or a sphere behind it, falls apart: gather the pieces."""
        if self.shape == "disc":
            return [i]
        if self._ref is not None and self.last is not None:
            side = max(self._ref[1], self._ref[2])
        else:
            side = max(stats[i][2], stats[i][3])
        x, y, bw, bh = stats[i][:4]
        cx, cy = x + bw / 2, y + bh / 2
        out = []
        for j in cand:
            jx, jy, jw, jh = stats[j][:4]
            if (abs(jx + jw / 2 - cx) <= side * 0.6 + jw / 2
                    and abs(jy + jh / 2 - cy) <= side * 0.6 + jh / 2):
                out.append(j)
        return out

    @staticmethod
    def _group_stats(group: list[int], stats: list) -> tuple[int, int, int, int, int]:
        """Mask pixels, bbox width and height, and bbox left and top of a group of components."""
        if len(group) == 1:
            x0, y0, bw, bh, area = stats[group[0]][:5]
            return area, bw, bh, x0, y0
        x0 = min(stats[j][0] for j in group)
        y0 = min(stats[j][1] for j in group)
        x1 = max(stats[j][0] + stats[j][2] for j in group)
        y1 = max(stats[j][1] + stats[j][3] for j in group)
        return int(sum(stats[j][4] for j in group)), int(x1 - x0), int(y1 - y0), x0, y0

    def _measure(self, r2, origin, s, lab, stats, group, window_edge, normal) -> Blob:
        n_labels = len(stats)
        h, w = s.shape
        area_px, bw, bh, x0, y0 = self._group_stats(group, stats)
        xa, ya = max(x0 - 2, 0), max(y0 - 2, 0)
        xb, yb = min(x0 + bw + 2, w), min(y0 + bh + 2, h)
        lab_s = lab[ya:yb, xa:xb]
        o = (origin[0] + xa, origin[1] + ya)
        comp = np.isin(lab_s, group) if len(group) > 1 else lab_s == group[0]
        comp8 = comp.view(np.uint8)
        support = cv2.dilate(comp8, _K5).view(bool)
        if n_labels > 2:  # other components nearby: the weights stay off them
            support &= (lab_s == 0) | comp
        s_s = s[ya:yb, xa:xb]
        si = s_s[cv2.erode(comp8, _K3).view(bool)]
        if len(si) >= 5:
            level = float(np.partition(si, len(si) // 2)[len(si) // 2])  # median of the interior
            if level > 0.2:
                self.level = level
        wts = s_s * np.float32(1.0 / self.level)
        np.clip(wts, 0.0, 1.0, out=wts)
        wts *= support
        foreign = support & ~comp & (r2[ya:yb, xa:xb] > self.foreign_tol ** 2)
        n_foreign = int(np.count_nonzero(foreign))
        m00, c, mu = moments_of(wts, o)
        # the weights reach 2 px beyond the mask: test their extent against the edges
        box = cv2.boundingRect((wts > 0.02).view(np.uint8))
        return self._finish(origin, (h, w), o, box, (xb - xa, yb - ya), lab_s, group,
                            (area_px, bw, bh, x0, y0), comp, wts, foreign, n_foreign, m00, c, mu,
                            window_edge, normal)

    def _finish(self, origin, hw, o, box, crop_wh, lab_s, group, group_box, comp, wts, foreign, n_foreign,
                m00, c, mu, window_edge, normal) -> Blob:
        """The blob from its weights (crop ``lab_s``/``wts`` at ``o``): edge tests, shape model."""
        h, w = hw
        bu, bv, bw_t, bh_t = box
        W, H = self.image_size
        if bw_t == 0:
            bu, bv, (bw_t, bh_t) = 0, 0, crop_wh
        tu0, tv0 = o[0] + bu, o[1] + bv
        tu1, tv1 = tu0 + bw_t - 1, tv0 + bh_t - 1
        border = tu0 <= 0 or tv0 <= 0 or tu1 >= W - 1 or tv1 >= H - 1
        cut = window_edge and (tu0 <= origin[0] or tv0 <= origin[1] or tu1 >= origin[0] + w - 1
                               or tv1 >= origin[1] + h - 1) and not border
        return self._conclude(origin, o, lab_s, group, group_box, comp, wts, foreign, n_foreign, m00, c, mu,
                              border, cut, normal)

    def _conclude(self, origin, o, lab_s, group, group_box, comp, wts, foreign, n_foreign, m00, c, mu,
                  border, cut, normal, sphere_uv=None) -> Blob:
        """The blob from its weights and edge tests: flags, shape model, the reference size.
        ``sphere_uv``: :func:`sphere_center` already computed (the compiled path), NaN if refused."""
        area_px, bw, bh, x0, y0 = group_box
        self._cut = bool(cut)
        partial = bool(border or cut or n_foreign >= 2)
        whole = not border and not cut
        self._last_weights = (wts, o, foreign, c, whole, comp)
        centre, method = c, "centroid"
        if self.shape == "sphere" and whole:
            if n_foreign < 2:
                if sphere_uv is not None and math.isfinite(sphere_uv[0]) and math.isfinite(sphere_uv[1]):
                    centre = sphere_uv
                elif sphere_uv is not None:  # no finite conic: the reference
                    centre = sphere_center_from_conic(conic_from_moments(c, mu), self.camera)
                else:
                    centre = sphere_center(c, mu, self.camera)
                method = "sphere"
            else:
                try:
                    pieces = [lab_s == j for j in group]
                    centre, _ = sphere_center_arcs(wts, o, pieces, self.camera, foreign)
                    method = "sphere-arcs"
                except FeatureLostError:
                    pass  # too little outline visible: the centroid, flagged partial
        elif self.shape == "ring" and normal is not None and whole:
            try:
                centre, method = self._ring_pole(normal), "ring-pole"
            except FeatureLostError:
                partial = True  # too little ring visible: the centroid, flagged partial
        if (not cut and not partial) or self._ref is None:  # size of the last whole, unhidden blob
            self._ref = (area_px, bw, bh)
        bbox = (int(x0 + origin[0]), int(y0 + origin[1]), bw, bh)
        return Blob(float(centre[0]), float(centre[1]), m00, bbox, partial, bool(border),
                    (float(c[0]), float(c[1])), mu, method)


def read_image(path: str) -> np.ndarray:
    """Read a PNG/JPEG file as an RGB uint8 array (h, w, 3).

    Raises
    ------
    ImageReadError
        The file is missing or not a readable image.
    """
    import os
    if not os.path.isfile(path):
        raise ImageReadError(f"{path}: no such file")
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise ImageReadError(f"{path}: not a readable image (PNG or JPEG expected)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def track_image(path: str, color: str | Sequence[float] = "hand") -> Blob:
    """Detect one blob of ``color`` in an image file (the largest): used by ``lvs track``."""
    return BlobTracker(color).track(read_image(path))
