"""Where a marker's centre images, from its coverage weights: the centre estimators.

The image of a marker's 3-D centre is not the centroid of its image under perspective. Each
estimator reads the coverage weights of one blob (:mod:`lvs.vision.segment`; full-image
pixels, u right, v down, pixel centres at integers) and returns (u, v) [px]:

- sphere, whole: :func:`sphere_center`, the axis of the cone of rays tangent to the sphere,
  from the outline conic that the weights' moments give (:func:`conic_from_moments`,
  :func:`sphere_center_from_conic`);
- sphere, touched by an occluder: :func:`sphere_center_arcs`, the same cone fitted to the
  visible arcs of the outline;
- ring (a circle of known plane normal, :func:`ring_normal_in_camera`): the pole of the plane's
  vanishing line with respect to its edge ellipses (:func:`pole_center`), the ellipses from
  the moments of the hole and the filled disc when the ring is whole (:func:`ring_conics`),
  else from edge points along rays that miss the occluder (:func:`ring_center`).

The moment estimators are the fast ones; the ray estimators read the outline point by point and
stand an occluder. Their inner loops are compiled (:mod:`lvs.vision._compiled`); where a compiled
fit refuses (no finite conic, an ellipse fit that fails), numpy's eigenvectors or OpenCV's ellipse
fit here take over.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import cv2
import numpy as np

from lvs.model.camera import CameraParameters
from lvs.vision import _compiled
from lvs.vision.segment import FeatureLostError

__all__ = ["conic_from_moments", "sphere_center", "sphere_center_from_conic", "sphere_center_arcs",
           "fit_conic", "pole_center", "ring_center", "ring_conics", "ring_normal_in_camera"]

_BOX_VARIANCE = 1.0 / 12.0  # variance a pixel's box filter adds to a coverage image [px^2]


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
    (cu, cv), ((muu, muv), (_, mvv)) = centroid, mu
    u, v = _compiled.sphere_center(float(cu), float(cv), float(muu), float(muv), float(mvv),
                                   _BOX_VARIANCE, _intrinsics(camera)[0])
    if math.isfinite(u) and math.isfinite(v):
        return np.array([u, v])
    return sphere_center_from_conic(conic_from_moments(centroid, mu), camera)  # no finite conic compiled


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
    """``np.median`` of a 1-D array (the same value), without its argument checks."""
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
    """Conic fit with two rounds of rejecting points beyond 3 robust sigmas (min 0.05 px):
    compiled (:func:`lvs.vision._compiled.robust_conic`), OpenCV's where the compiled fit refuses."""
    ok, C = _compiled.robust_conic(np.ascontiguousarray(P, dtype=float))
    return C if ok else _robust_conic_cv(P)


def _robust_conic_cv(P: np.ndarray) -> np.ndarray:
    """:func:`_robust_conic` on OpenCV's ellipse fit (:func:`fit_conic`)."""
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
    _, dirs, ray_u, ray_v = _ray_table(w.shape, c0, origin, n_rays)
    f32 = np.zeros((0, 0), np.float32) if foreign is None else foreign.astype(np.float32)
    ws, A0, A1, ok, once = _compiled.ray_profiles(w.astype(np.float32, copy=False), f32, np.float32(c[0]),
                                                  np.float32(c[1]), ray_u, ray_v, _RAY_STEP, _remap_grid32())
    return (ok, A0, A1, dirs, c, ws, once) if return_profiles else (ok, A0, A1, dirs, c)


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
    status, u, v = _compiled.ring_edges(ok, A0, A1, dirs, o[0] + c[0], o[1] + c[1],
                                        *_vanishing_line(normal, camera))
    if status == 0:
        return np.array([u, v]), int(ok.sum())
    mid = A1[ok] / A0[ok]  # a compiled conic fit refused: the edges again, through _robust_conic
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
    agreement test (:meth:`lvs.vision.blob.BlobTracker._ring_pole`) catches.

    Parameters
    ----------
    w : ndarray (h, wd), coverage weights of the ring alone (0 elsewhere).
    ring : bool (h, wd), the ring's pixels, with background all round them.
    origin : (u0, v0) of ``w``'s top-left pixel in the full image.

    Returns
    -------
    (outer, inner) : two 3x3 conics in full-image pixels, or None
    """
    status, outer, inner = _compiled.ring_conics(np.asarray(w, dtype=np.float32),
                                                 np.asarray(ring, dtype=bool), float(origin[0]),
                                                 float(origin[1]), _BOX_VARIANCE)
    if status == 2:
        raise FeatureLostError("blob has no weight")
    return (outer, inner) if status == 0 else None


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
    u, v, n_kept = _compiled.cone_axis(np.ascontiguousarray(P, dtype=float), *_intrinsics(camera))
    return np.array([u, v]), int(n_kept)


def ring_normal_in_camera(ring_position: Sequence[float], head: Sequence[float],
                          o_M_c: np.ndarray) -> np.ndarray:
    """Unit normal, in a camera's frame, of a ring that faces the head centre.

    The ring's plane faces ``head`` (the baseline centre), so in Sigma_0 its normal is
    ``(head - P) / |head - P|``; in the camera frame it is ``0_R_c^T`` times that. ``P`` needs
    only be approximate (a triangulation of the uncorrected centres, or the commanded target):
    an error of a few millimetres tilts ``n`` by well under a degree, whose effect on the
    pole is second order (tests/test_vision_shapes.py).

    Parameters
    ----------
    ring_position, head : array_like (3,), Sigma_0 [m]
    o_M_c : (4, 4) camera pose from :func:`lvs.model.camera.stereo_poses`.
    """
    n = np.asarray(head, dtype=float) - np.asarray(ring_position, dtype=float)
    return o_M_c[:3, :3].T @ (n / math.sqrt(n @ n))  # np.linalg.norm's sqrt(n . n), without its checks

