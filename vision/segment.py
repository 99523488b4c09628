"""A marker colour's segmentation: per-pixel coverage and colour residual, the score vectors.

Per pixel ``p`` the marker colour ``m`` and the local background ``b`` give a *coverage*
estimate ``s = (p - b).(m - b) / |m - b|^2`` (1 on the marker, 0 on the background, linear
in between: exact for anti-aliased flat colours, ``p = c m + (1 - c) b``) and a colour
residual ``r = |p - b - s (m - b)| / |m - b|`` (how far ``p`` is off the background-marker
line: large on other colours). The tracker's mask is ``s > 0.5 level`` and ``r < 0.6``
(``level``: the median ``s`` of the blob's interior, :mod:`lvs.vision.blob`).

Unmixing: with other colours ``c`` (their directions ``c - b``) and, optionally, the grey axis
(1, 1, 1) projected out of ``d = m - b``, the score ``s = (p - b) . w``, ``w = d' / (d . d')``,
gives 0 to a pixel mixing background, those colours and greys, and its coverage exactly to one
mixing in the marker (:func:`_score_vector`). Grey rejection: ``s_a``, the score with the grey
axis projected out, is a mixture's marker share and 0 on a grey, black or white pixel whatever
its ``s``; where ``s_a < 0.4 s`` a pixel's score owes more to grey than to the marker's colour
and is zeroed (a grey disc, a black dot, a grey bar over the marker), while a marker shaded
down to a third of its brightness (``s_a / s >= 0.5``) keeps its full score.

The tracker computes ``s``, ``r`` and the mask of a window in one compiled call
(:func:`lvs.vision._compiled.track_blob`) from the score vectors of :func:`_score_vector`;
:func:`coverage_map` and :func:`moments_of` give the same quantities for an image, to inspect it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np

__all__ = ["FeatureLostError", "coverage_map", "moments_of"]


class FeatureLostError(RuntimeError):
    """No valid blob was found (nothing of the colour, or nothing matching the previous blob)."""


def _rgb32(region: np.ndarray) -> np.ndarray:
    """The region's RGB pixels as float32 (h, w, 3)."""
    p = np.asarray(region, dtype=np.float32)
    if p.ndim != 3 or p.shape[2] < 3:
        raise ValueError(f"expected an RGB image of shape (h, w, 3), got shape {p.shape}")
    if p.shape[2] > 3:
        p = np.ascontiguousarray(p[..., :3])
    return p


@functools.lru_cache(maxsize=256)
def _score_vector(color: tuple, b: tuple, unmix: tuple, achromatic: bool):
    """|d|^2 (d = m - b) and the score vector w, ``s = (p - b) . w`` (module docstring), cached:
    the background of a tracked window repeats from frame to frame, and the QR costs more than
    the rest."""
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
        def rgb(c) -> str:
            return "(" + ", ".join(str(int(round(float(x)))) for x in c) + ")"
        parts = [f"{rgb(c)} (unmixed from it: a stereo tracker's other marker)" for c in unmix] + (
            ["grey shading"] if achromatic else [])
        raise FeatureLostError(
            f"marker colour {rgb(color)} cannot be told from {' and '.join(parts)} on the background "
            f"{rgb(b)}: under 5 % of its difference from the background is left once those are "
            f"taken out; choose another, e.g. {rgb(_separable_colour(b, Q if E else None, dp, achromatic))}")
    w = (dp / float(dp @ d)).astype(np.float32)
    w.flags.writeable = False
    return dd, w


def _separable_colour(b, Q: np.ndarray | None, dp: np.ndarray, achromatic: bool) -> np.ndarray:
    """A colour that nothing a score vector is unmixed from explains, as saturated as RGB allows:
    along the part of the refused colour left after the unmixing (``dp``; where none is left,
    any direction orthogonal to ``Q``'s columns), from the background, or with grey shading
    unmixed (which a grey level added does not change) from the grey that reaches farthest."""
    v = np.asarray(dp, dtype=float)
    if float(np.linalg.norm(v)) < 1e-6:
        v = np.linalg.qr(np.column_stack([Q, np.eye(3)]) if Q is not None else np.eye(3))[0][:, -1]
    v = v / float(np.linalg.norm(v))
    if achromatic and float(np.ptp(v)) > 1e-9:  # v is orthogonal to grey: span [0, 255] exactly
        t = 255.0 / float(np.ptp(v))
        return np.clip(np.round(-t * v.min() + t * v), 0, 255)
    b = np.asarray(b, dtype=float)

    def reach(u: np.ndarray) -> float:  # the largest t with b + t u inside [0, 255]^3
        with np.errstate(divide="ignore"):
            t = np.where(u > 0, (255.0 - b) / u, np.where(u < 0, -b / u, np.inf))
        return float(t.min())
    t, s = max((reach(v), 1.0), (reach(-v), -1.0))
    return np.clip(np.round(b + s * t * v), 0, 255)


def _prepare(region: np.ndarray, color: Sequence[float], background: Sequence[float] | None,
             unmix: Sequence[Sequence[float]] = (), achromatic: bool = False):
    """float32 RGB pixels, background b, |d|^2 (d = m - b) and the score vector w.

    ``background`` None: the per-channel median of every other pixel of the region's outermost
    rows and columns (:func:`lvs.vision._compiled.edge_median`).
    """
    from lvs.vision import _compiled  # import cost: numba (0.2 s), not for FeatureLostError's users

    p = _rgb32(region)
    b = _compiled.edge_median(p) if background is None else np.asarray(background, dtype=np.float32)
    dd, w = _score_vector(tuple(color), tuple(b.tolist()), tuple(tuple(c) for c in unmix), bool(achromatic))
    return p, b, dd, w


def _score(p: np.ndarray, b: np.ndarray, w: np.ndarray, dd: float) -> tuple[np.ndarray, np.ndarray]:
    """Coverage estimate ``s = (p - b) . w`` and squared colour residual
    ``r^2 = |p - b - s d|^2 / |d|^2 = |p - b|^2 / |d|^2 - s^2`` (exact when ``w`` is ``d / |d|^2``;
    with unmixing, the residual from the background-marker line), both (h, w) float32."""
    q = p - b
    s = cv2.transform(q, w[None, :])
    r2 = cv2.transform(q * q, np.full((1, 3), 1.0 / dd, np.float32)) - s * s
    return s, r2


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
