"""One grey-level (or colour) dot in the manner of ViSP's vpDot2: its bounds, tests and centre.

A *dot* is a connected region whose pixels lie within grey-level bounds ``[I_min, I_max]``
learned from the dot itself. From a grey level ``I`` of the dot and the grey-level
precision ``p`` (clamped to [0.05, 1]), with ``gamma = 1.5`` (vpDot2's formula)::

    I_min = 255 ((I/255)^(1/gamma) - (1 - p))^gamma,   I_max = 255 ((I/255)^(1/gamma) + (1 - p))^gamma

(each clipped to 0..255). On a colour image the bounds are per channel and a pixel must lie
within all three. Both polarities work: a light dot on a dark board and a dark dot on white
paper are the same thing to the bounds.

Validity, with vpDot2's meanings of the parameters (:class:`DotParameters`):

- *size precision* ``s``: from one frame to the next the dot's width and height stay within
  ``(s w, w / s)`` and its area within ``(s^2 A, A / s^2)`` (0 turns the test off; :func:`size_ok`);
- *ellipsoid shape precision* ``e``: the ellipse of the region's second moments, shrunk to
  ``e`` times its semi-axes, must lie inside the bounds and, grown to ``2 - e`` times, outside
  them (sampled at ``n`` points each; 0 turns the test off; :func:`ellipse_ok`);
- *bad-points percentage*: the share of those samples allowed to fail.

The sub-pixel centre (:func:`measure_dot`) is not the binary region's centroid: as in
:mod:`lvs.vision.segment`, each pixel ``p`` near the dot gets a coverage
``c = (p - B).(L - B) / |L - B|^2`` clipped to [0, 1], ``L`` the median of the dot's interior,
``B`` the median of a band around it, and the centre is the first moment of ``c`` over the
mid-level region ``c > 0.5`` grown by 2 px (other regions excluded; its interior, eroded by
2 px, counts 1 whatever its shading, so a highlight on a dark dot does not pull the centre).
It is exact for anti-aliased dots and unbiased under a symmetric blur. The moments vpDot2
exposes are those of these weights: ``m00`` (the area, px^2), ``m10``, ``m01`` and the central
``mu20, mu11, mu02`` (ViSP's j is our u, its i our v).

The search and the tracker that use these are :mod:`lvs.vision.dot`. Pixel convention: (u, v),
u right, v down, pixel centres at integers; ``bbox = (u, v, w, h)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from lvs.vision.segment import FeatureLostError

__all__ = ["GAMMA", "grey_level_bounds", "DotParameters", "Dot", "measure_dot", "as_channels", "in_bounds",
           "ellipse_ok", "ellipse_bad_share", "refusal", "size_ok", "candidates", "clip_area"]

GAMMA = 1.5
"""vpDot2's gamma in the grey-level bounds."""

_K3, _K5 = np.ones((3, 3), np.uint8), np.ones((5, 5), np.uint8)


def grey_level_bounds(level: float | Sequence[float], precision: float) -> tuple[np.ndarray, np.ndarray]:
    """vpDot2's bounds ``(I_min, I_max)`` around a grey level (or per channel of a colour).

    ``I_min = 255 ((I/255)^(1/gamma) - (1 - p))^gamma``, ``I_max = 255 ((I/255)^(1/gamma) + (1 - p))^gamma``
    with ``gamma`` = :data:`GAMMA` and ``p`` clamped to [0.05, 1]; a negative base gives 0, the
    results are clipped to 0..255.

    Returns
    -------
    I_min, I_max : ndarray, shape (C,) (C = 1 grey, 3 colour)
    """
    p = min(max(float(precision), 0.05), 1.0)
    x = (np.clip(np.atleast_1d(np.asarray(level, dtype=float)), 0, 255) / 255.0) ** (1.0 / GAMMA)
    lo = 255.0 * np.maximum(x - (1.0 - p), 0.0) ** GAMMA
    hi = 255.0 * (x + (1.0 - p)) ** GAMMA
    return np.clip(lo, 0, 255), np.clip(hi, 0, 255)


@dataclass(frozen=True)
class DotParameters:
    """vpDot2's parameters (ViSP's meanings and defaults) and the tracker's window.

    Attributes
    ----------
    grey_level_precision : float in ]0, 1]
        ``p`` of :func:`grey_level_bounds`: 1 keeps the bounds at the dot's grey level,
        smaller widens them (clamped to 0.05).
    size_precision : float in [0, 1]
        ``s``: width and height within ``(s w, w / s)``, area within ``(s^2 A, A / s^2)`` of the
        reference; 0 disables the test.
    ellipsoid_shape_precision : float in [0, 1]
        ``e``: the moment ellipse scaled by ``e`` must be inside the bounds, scaled by ``2 - e``
        outside them; 0 disables the test.
    bad_points_percentage : float in [0, 1]
        Share of the shape test's samples allowed to fail.
    window_factor : float
        Side of the tracking window in dot sizes (the larger bbox side); vpDot2 searches about 5x.
    min_pixels : int
        Smallest region taken for a dot [px].
    min_search_pixels : int
        Smallest region :func:`find_dots` takes for a dot [px] (noise specks are smaller).
    shape_samples : int
        Samples on each of the shape test's two ellipses.
    max_area_fraction : float in ]0, 1]
        Largest region taken for a dot, as a share of the image's pixels (``lvs track
        --max-area-fraction``); a larger region is refused, naming this limit.
    refuse_border : bool
        Refuse a region that touches the image border (its centre is biased) instead of
        taking it flagged ``border``.
    """

    grey_level_precision: float = 0.80
    size_precision: float = 0.65
    ellipsoid_shape_precision: float = 0.65
    bad_points_percentage: float = 0.10
    window_factor: float = 5.0
    min_pixels: int = 6
    min_search_pixels: int = 20
    shape_samples: int = 32
    max_area_fraction: float = 0.25
    refuse_border: bool = False

    def __post_init__(self) -> None:
        for name in ("grey_level_precision", "size_precision", "ellipsoid_shape_precision",
                     "bad_points_percentage"):
            x = getattr(self, name)
            if not 0.0 <= x <= 1.0:
                raise ValueError(f"{name} must be within 0..1, got {x}")
        if self.grey_level_precision <= 0:
            raise ValueError("grey_level_precision must be > 0")
        if not 0.0 < self.max_area_fraction <= 1.0:
            raise ValueError(f"max_area_fraction must be within ]0, 1], got {self.max_area_fraction}")
        if self.window_factor < 1.5:
            raise ValueError(f"window_factor must be >= 1.5, got {self.window_factor}")


@dataclass(frozen=True)
class Dot:
    """One measured dot, full-image pixels.

    Attributes
    ----------
    u, v : float
        Sub-pixel centre [px] (``m10/m00``, ``m01/m00``).
    m00, m10, m01 : float
        Zeroth and first moments of the coverage [px^2, px^3] (``m00`` is the area).
    mu20, mu11, mu02 : float
        Central second moments [px^4] (u-u, u-v, v-v), not divided by ``m00``, as ViSP's.
    bbox : (u_min, v_min, width, height)
        Of the region within the grey-level bounds [px].
    n_pixels : int
        Pixels of that region.
    level, background : ndarray (C,)
        Median grey level (or colour) of the dot's interior and of the band around it.
    bounds : (ndarray (C,), ndarray (C,))
        The grey-level bounds the region was found with.
    flags : tuple of str
        ``border`` (touches the image edge), ``coasted`` (no accepted measurement this frame:
        ``u, v`` are the smoother's prediction).
    """

    u: float
    v: float
    m00: float
    m10: float
    m01: float
    mu20: float
    mu11: float
    mu02: float
    bbox: tuple[int, int, int, int]
    n_pixels: int
    level: np.ndarray = field(repr=False)
    background: np.ndarray = field(repr=False)
    bounds: tuple[np.ndarray, np.ndarray] = field(repr=False)
    flags: tuple[str, ...] = ()

    @property
    def center(self) -> np.ndarray:
        """(u, v) [px], shape (2,)."""
        return np.array([self.u, self.v])

    @property
    def area(self) -> float:
        """``m00`` [px^2] (vpDot2's getArea)."""
        return self.m00

    @property
    def width(self) -> int:
        return self.bbox[2]

    @property
    def height(self) -> int:
        return self.bbox[3]

    def to_dict(self) -> dict:
        """JSON-ready: u, v, area, bbox, flags."""
        return {"u": self.u, "v": self.v, "area": self.m00, "bbox": list(self.bbox),
                "flags": list(self.flags)}


def as_channels(image: np.ndarray) -> np.ndarray:
    """(h, w) or (h, w, C) -> float32 (h, w, C), C = 1 or 3 (an alpha channel is dropped)."""
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[:, :, None]
    elif a.ndim != 3:
        raise ValueError(f"expected a grey (h, w) or colour (h, w, 3) image, got shape {a.shape}")
    if a.shape[2] == 4:
        a = a[:, :, :3]
    if a.shape[2] not in (1, 3):
        raise ValueError(f"expected 1 or 3 channels, got {a.shape[2]}")
    return a.astype(np.float32, copy=False)


def in_bounds(p: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    lo, hi = bounds
    return np.all((p >= lo.astype(np.float32)) & (p <= hi.astype(np.float32)), axis=2)


def ellipse_ok(mask: np.ndarray, comp: np.ndarray, params: DotParameters) -> bool:
    """vpDot2's ellipsoid-shape test: :func:`ellipse_bad_share` within the bad-points percentage."""
    return ellipse_bad_share(mask, comp, params) <= params.bad_points_percentage


def ellipse_bad_share(mask: np.ndarray, comp: np.ndarray, params: DotParameters) -> float:
    """The share of samples failing vpDot2's ellipsoid-shape test of a region ``comp`` (bool)
    against the in-bounds ``mask`` of the same window: samples on the moment ellipse scaled by
    ``e`` (but at least a pixel inside its edge) must be in the mask, on the one scaled by
    ``2 - e`` (at least a pixel outside) out of it; samples off the window count as out."""
    e = params.ellipsoid_shape_precision
    if e <= 0:
        return 0.0
    m = cv2.moments(comp.view(np.uint8), binaryImage=True)
    if m["m00"] < 3:
        return 1.0
    cu, cv = m["m10"] / m["m00"], m["m01"] / m["m00"]
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"] + np.eye(2) / 12.0
    lam, vec = np.linalg.eigh(cov)
    axes = 2.0 * np.sqrt(np.maximum(lam, 1e-6))  # semi-axes of the uniform ellipse
    t = np.arange(params.shape_samples) * (2 * np.pi / params.shape_samples)
    unit = (vec @ (axes[:, None] * np.vstack([np.cos(t), np.sin(t)]))).T  # (n, 2), on the ellipse
    r = np.maximum(np.linalg.norm(unit, axis=1), 1e-9)
    h, w = mask.shape
    bad = 0
    for k, want in ((np.minimum(e, np.maximum(r - 1.0, 0.0) / r), True),
                    (np.maximum(2.0 - e, (r + 1.0) / r), False)):
        ui = np.rint(cu + unit[:, 0] * k).astype(int)
        vi = np.rint(cv + unit[:, 1] * k).astype(int)
        on = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        val = np.zeros(len(k), bool)
        val[on] = mask[vi[on], ui[on]]
        bad += int(np.count_nonzero(val != want))
    return bad / (2 * params.shape_samples)


def refusal(mask: np.ndarray, comp: np.ndarray, params: DotParameters,
            image_size: tuple[int, int]) -> str | None:
    """The acceptance test of a region, one for ``--init`` and ``--search``: None when the
    region ``comp`` (bool, full image) of the in-bounds ``mask`` is a dot, else why it is not.

    In order: at least ``min_pixels``; at most ``max_area_fraction`` of the image; not touching
    the border when ``refuse_border``; the ellipsoid-shape test (:func:`ellipse_ok`)."""
    W, H = image_size
    n = int(np.count_nonzero(comp))
    if n < params.min_pixels:
        return f"region of {n} px, smaller than a dot (min_pixels={params.min_pixels})"
    if n > params.max_area_fraction * W * H:
        return (f"the region covers {n} px, {100.0 * n / (W * H):.0f} % of the {W}x{H} image: not a dot "
                f"under the limit max_area_fraction={params.max_area_fraction:g} "
                f"(raise it with --max-area-fraction)")
    if params.refuse_border:
        ys, xs = np.nonzero(comp)
        if xs.min() <= 0 or ys.min() <= 0 or xs.max() >= W - 1 or ys.max() >= H - 1:
            return "the region touches the image border (refused: --refuse-border)"
    if not ellipse_ok(mask, comp, params):
        return (f"the region is not an ellipse (shape test, ellipsoid_shape_precision="
                f"{params.ellipsoid_shape_precision:g})")
    return None


def _median_channels(p: np.ndarray, sel: np.ndarray) -> np.ndarray:
    return np.median(p[sel], axis=0).astype(float)


def measure_dot(image: np.ndarray, comp: np.ndarray, origin: Sequence[int] = (0, 0),
                bounds: tuple[np.ndarray, np.ndarray] | None = None,
                others: np.ndarray | None = None, image_size: tuple[int, int] | None = None) -> Dot:
    """Sub-pixel centre and moments of the dot ``comp`` (see module docstring).

    Parameters
    ----------
    image : ndarray (h, w) or (h, w, C)
        The window (or full image) the region was found in.
    comp : bool ndarray (h, w)
        The dot's region within the grey-level bounds.
    origin : (u0, v0) of the window's top-left pixel in the full image.
    bounds : the grey-level bounds ``comp`` was found with (stored on the Dot).
    others : bool ndarray (h, w), optional
        Pixels of other in-bounds regions: kept out of the dot's band and weights.
    image_size : (W, H) of the full image, for the ``border`` flag (default: the window's).

    Raises
    ------
    FeatureLostError
        No contrast between the dot and its surround.
    """
    p = as_channels(image)
    h, w = comp.shape
    ys, xs = np.nonzero(comp)
    if len(xs) == 0:
        raise FeatureLostError("dot: empty region")
    x0, x1, y0, y1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
    m = 6  # band and dilation margin [px]
    xa, ya, xb, yb = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, w), min(y1 + m, h)
    ps, cs = p[ya:yb, xa:xb], comp[ya:yb, xa:xb]
    os_ = np.zeros_like(cs) if others is None else others[ya:yb, xa:xb] & ~cs
    c8 = cs.view(np.uint8)
    interior = cv2.erode(c8, _K3).view(bool)
    if np.count_nonzero(interior) < 5:
        interior = cs
    L = _median_channels(ps, interior)
    near = cv2.dilate(c8, _K5).view(bool)
    band = cv2.dilate(c8, np.ones((2 * m - 1, 2 * m - 1), np.uint8)).view(bool) & ~near & ~os_
    B = _median_channels(ps, band) if np.count_nonzero(band) >= 5 else _median_channels(ps, ~near)
    d = (L - B).astype(np.float32)
    dd = float(d @ d)
    if dd < 100.0:
        raise FeatureLostError(f"dot: no contrast between the dot ({L.round(0).tolist()}) and its "
                               f"surround ({B.round(0).tolist()})")
    cov = ((ps - B.astype(np.float32)) @ (d / dd)).astype(np.float32)
    np.clip(cov, 0.0, 1.0, out=cov)
    half = (cov > 0.5).view(np.uint8)
    n, lab = cv2.connectedComponents(half, connectivity=8)
    mine = np.unique(lab[cs & (half > 0)])
    mine = mine[mine > 0]
    own = np.isin(lab, mine) | cs
    # the mid-level region may reach into another bright (dark) region: keep it to the dot's box
    box = np.zeros_like(cs)
    box[max(y0 - ya - 2, 0):y1 - ya + 2, max(x0 - xa - 2, 0):x1 - xa + 2] = True
    own &= box
    foreign = ((lab > 0) & ~own) | os_
    support = cv2.dilate(own.view(np.uint8), _K5).view(bool) & ~foreign
    wts = cov * support
    # the interior counts whole: shading or a highlight inside a dot is no lack of coverage
    filled = own.view(np.uint8).copy()
    cnts, _ = cv2.findContours(filled, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(filled, cnts, -1, 1, thickness=cv2.FILLED)
    wts[cv2.erode(filled, _K5).view(bool)] = 1.0
    mo = cv2.moments(wts)
    if mo["m00"] <= 0:
        raise FeatureLostError("dot: no weight")
    ox, oy = int(origin[0]) + xa, int(origin[1]) + ya
    m00 = mo["m00"]
    cu, cv = mo["m10"] / m00 + ox, mo["m01"] / m00 + oy
    W, H = image_size if image_size is not None else (int(origin[0]) + w, int(origin[1]) + h)
    bu, bv = int(origin[0]) + x0, int(origin[1]) + y0
    flags = ("border",) if (bu <= 0 or bv <= 0 or bu + (x1 - x0) >= W or bv + (y1 - y0) >= H) else ()
    b = bounds if bounds is not None else (np.full(p.shape[2], np.nan), np.full(p.shape[2], np.nan))
    return Dot(float(cu), float(cv), float(m00), float(m00 * cu), float(m00 * cv),
               float(mo["mu20"]), float(mo["mu11"]), float(mo["mu02"]),
               (bu, bv, x1 - x0, y1 - y0), int(len(xs)), L, B, b, flags)


def size_ok(stat: Sequence[int], ref: tuple[int, int, int], s: float, shrink: bool = False) -> bool:
    """vpDot2's size test of a region's (width, height, pixels) against the reference; with
    ``shrink`` only growth is tested (a region found at a raised threshold is smaller)."""
    if s <= 0:
        return True
    w, h, a = stat
    w0, h0, a0 = ref
    if w + 1 > (w0 + 1) / s + 1 or h + 1 > (h0 + 1) / s + 1 or a > a0 / (s * s):
        return False
    return shrink or (s * w0 <= w + 1 and s * h0 <= h + 1 and s * s * a0 <= a)


def candidates(p: np.ndarray, bounds, params: DotParameters, ref: tuple[int, int, int] | None,
                shrink: bool = False):
    """Regions of the window ``p`` within ``bounds`` that pass the size (if ``ref``) and shape
    tests: list of (label, stats row, centroid), the label image and the in-bounds mask."""
    mask = in_bounds(p, bounds)
    n, lab, stats, cents = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    out = []
    for i in range(1, n):
        x, y, w, h, a = (int(t) for t in stats[i])
        if a < params.min_pixels:
            continue
        if ref is not None and not size_ok((w, h, a), ref, params.size_precision, shrink):
            continue
        comp = lab[y:y + h, x:x + w] == i
        sub = mask[max(y - 2 * h, 0):y + 3 * h, max(x - 2 * w, 0):x + 3 * w]
        comp_full = np.zeros_like(sub)
        oy, ox = y - max(y - 2 * h, 0), x - max(x - 2 * w, 0)
        comp_full[oy:oy + h, ox:ox + w] = comp
        if not ellipse_ok(sub, comp_full, params):
            continue
        out.append((i, (x, y, w, h, a), (float(cents[i][0]), float(cents[i][1]))))
    return out, lab, mask



def clip_area(area: Sequence[int] | None, size: tuple[int, int]) -> tuple[int, int, int, int]:
    W, H = size
    if area is None:
        return 0, 0, W, H
    u0, v0, aw, ah = (int(x) for x in area)
    if aw <= 0 or ah <= 0:
        raise ValueError(f"area {tuple(area)}: width and height must be positive")
    ua, va = max(u0, 0), max(v0, 0)
    ub, vb = min(u0 + aw, W), min(v0 + ah, H)
    if ub - ua < 3 or vb - va < 3:
        raise ValueError(f"area {tuple(area)} lies outside the {W}x{H} image")
    return ua, va, ub - ua, vb - va

