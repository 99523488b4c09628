"""Grey-level (and colour) dots in the manner of ViSP's vpDot2, for real camera frames.

A *dot* is a connected region whose pixels lie within grey-level bounds ``[I_min, I_max]``
learned from the dot itself. From a grey level ``I`` of the dot and the grey-level
precision ``p`` (clamped to [0.05, 1]), with ``gamma = 1.5`` (vpDot2's formula)::

    I_min = 255 ((I/255)^(1/gamma) - (1 - p))^gamma,   I_max = 255 ((I/255)^(1/gamma) + (1 - p))^gamma

(each clipped to 0..255). On a colour image the bounds are per channel and a pixel must lie
within all three. Both polarities work: a light dot on a dark board and a dark dot on white
paper are the same thing to the bounds.

Validity, with vpDot2's meanings of the parameters (:class:`DotParameters`):

- *size precision* ``s``: from one frame to the next the dot's width and height stay within
  ``(s w, w / s)`` and its area within ``(s^2 A, A / s^2)`` (0 turns the test off);
- *ellipsoid shape precision* ``e``: the ellipse of the region's second moments, shrunk to
  ``e`` times its semi-axes, must lie inside the bounds and, grown to ``2 - e`` times, outside
  them (sampled at ``n`` points each; 0 turns the test off);
- *bad-points percentage*: the share of those samples allowed to fail.

The sub-pixel centre is not the binary region's centroid: as in :mod:`lvs.vision.blob`, each
pixel ``p`` near the dot gets a coverage ``c = (p - B).(L - B) / |L - B|^2`` clipped to
[0, 1], ``L`` the median of the dot's interior, ``B`` the median of a band around it, and
the centre is the first moment of ``c`` over the mid-level region ``c > 0.5`` grown by 2 px
(other regions excluded; its interior, eroded by 2 px, counts 1 whatever its shading, so a
highlight on a dark dot does not pull the centre). It is exact for anti-aliased dots and
unbiased under a symmetric blur. The moments vpDot2 exposes are those of these weights:
``m00`` (the area, px^2), ``m10``, ``m01`` and the central ``mu20, mu11, mu02`` (ViSP's j is
our u, its i our v).

Tracking (:class:`DotTracker`): a filterpy constant-velocity smoother
(:class:`lvs.vision.smoother.FeatureSmoother`) predicts the next centre; the window around it is
``window_factor`` dot sizes wide (grown twice, x2 each, when nothing valid is there); the
valid candidate nearest the prediction wins. When the region at the prediction has grown
beyond the size test (a dot touching a brighter background at a low threshold), the precision
is tightened step by step, which raises the threshold until the dot stands alone again. A
candidate is taken when it passes the smoother's gate (chi-square, with a floor of a third of
the dot's size: about 1.4 dot sizes from the prediction) or lies within that radius of the
last centre (a hand-held board stops dead or jerks back, which no constant velocity
predicts; the smoother then restarts there); a neighbouring dot 3 sizes away does not. With
nothing plausible the dot coasts on the prediction (flag ``coasted``, up to ``max_coast``
frames), then :class:`FeatureLostError`.

Pixel convention: (u, v), u right, v down, pixel centres at integers; ``bbox = (u, v, w, h)``.

Size: over 500 lines because the dot's bounds, its two validity tests, its measurement, the
search in an area and the tracker share one set of parameters and the private helpers
(``_candidates``, ``_ellipse_ok``, ``_size_ok``, ``_clip_area``); split in two, each half
would import the other's privates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from lvs.vision.blob import FeatureLostError
from lvs.vision.smoother import FeatureSmoother

__all__ = ["GAMMA", "grey_level_bounds", "DotParameters", "Dot", "DotTracker", "measure_dot",
           "search_dots_in_area", "find_dots", "FeatureLostError"]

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
    """

    grey_level_precision: float = 0.80
    size_precision: float = 0.65
    ellipsoid_shape_precision: float = 0.65
    bad_points_percentage: float = 0.10
    window_factor: float = 5.0
    min_pixels: int = 6
    min_search_pixels: int = 20
    shape_samples: int = 32

    def __post_init__(self) -> None:
        for name in ("grey_level_precision", "size_precision", "ellipsoid_shape_precision",
                     "bad_points_percentage"):
            x = getattr(self, name)
            if not 0.0 <= x <= 1.0:
                raise ValueError(f"{name} must be within 0..1, got {x}")
        if self.grey_level_precision <= 0:
            raise ValueError("grey_level_precision must be > 0")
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


def _as_channels(image: np.ndarray) -> np.ndarray:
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


def _in_bounds(p: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    lo, hi = bounds
    return np.all((p >= lo.astype(np.float32)) & (p <= hi.astype(np.float32)), axis=2)


def _ellipse_ok(mask: np.ndarray, comp: np.ndarray, params: DotParameters) -> bool:
    """vpDot2's ellipsoid-shape test of a region ``comp`` (bool) against the in-bounds ``mask``
    of the same window: samples on the moment ellipse scaled by ``e`` (but at least a pixel
    inside its edge) must be in the mask, on the one scaled by ``2 - e`` (at least a pixel
    outside) out of it, up to the bad-points percentage; samples off the window count as out."""
    e = params.ellipsoid_shape_precision
    if e <= 0:
        return True
    m = cv2.moments(comp.view(np.uint8), binaryImage=True)
    if m["m00"] < 3:
        return False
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
    return bad <= params.bad_points_percentage * 2 * params.shape_samples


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
    p = _as_channels(image)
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


def _size_ok(stat: Sequence[int], ref: tuple[int, int, int], s: float, shrink: bool = False) -> bool:
    """vpDot2's size test of a region's (width, height, pixels) against the reference; with
    ``shrink`` only growth is tested (a region found at a raised threshold is smaller)."""
    if s <= 0:
        return True
    w, h, a = stat
    w0, h0, a0 = ref
    if w + 1 > (w0 + 1) / s + 1 or h + 1 > (h0 + 1) / s + 1 or a > a0 / (s * s):
        return False
    return shrink or (s * w0 <= w + 1 and s * h0 <= h + 1 and s * s * a0 <= a)


def _candidates(p: np.ndarray, bounds, params: DotParameters, ref: tuple[int, int, int] | None,
                shrink: bool = False):
    """Regions of the window ``p`` within ``bounds`` that pass the size (if ``ref``) and shape
    tests: list of (label, stats row, centroid), the label image and the in-bounds mask."""
    mask = _in_bounds(p, bounds)
    n, lab, stats, cents = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    out = []
    for i in range(1, n):
        x, y, w, h, a = (int(t) for t in stats[i])
        if a < params.min_pixels:
            continue
        if ref is not None and not _size_ok((w, h, a), ref, params.size_precision, shrink):
            continue
        comp = lab[y:y + h, x:x + w] == i
        sub = mask[max(y - 2 * h, 0):y + 3 * h, max(x - 2 * w, 0):x + 3 * w]
        comp_full = np.zeros_like(sub)
        oy, ox = y - max(y - 2 * h, 0), x - max(x - 2 * w, 0)
        comp_full[oy:oy + h, ox:ox + w] = comp
        if not _ellipse_ok(sub, comp_full, params):
            continue
        out.append((i, (x, y, w, h, a), (float(cents[i][0]), float(cents[i][1]))))
    return out, lab, mask


def search_dots_in_area(image: np.ndarray, reference: Dot, area: Sequence[int] | None = None,
                        params: DotParameters = DotParameters()) -> list[Dot]:
    """Every dot like ``reference`` in ``area`` (vpDot2's ``searchDotsInArea``).

    Like: within the reference's grey-level bounds, width, height and area within the size
    precision of the reference's, passing the ellipsoid-shape test.

    Parameters
    ----------
    area : (u, v, width, height) [px], optional; default the whole image.

    Returns
    -------
    list of Dot, in raster order of their top-left pixel (v, then u).
    """
    p = _as_channels(image)
    H, W = p.shape[:2]
    u0, v0, aw, ah = _clip_area(area, (W, H))
    win = p[v0:v0 + ah, u0:u0 + aw]
    ref = (reference.width, reference.height, reference.n_pixels)
    cands, lab, mask = _candidates(win, reference.bounds, params, ref)
    dots = []
    for i, _, _ in cands:
        comp = lab == i
        try:
            dots.append(measure_dot(win, comp, (u0, v0), reference.bounds, mask & ~comp, (W, H)))
        except FeatureLostError:
            continue
    dots.sort(key=lambda d: (d.bbox[1], d.bbox[0]))
    return dots


def _clip_area(area: Sequence[int] | None, size: tuple[int, int]) -> tuple[int, int, int, int]:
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


def find_dots(image: np.ndarray, area: Sequence[int] | None = None,
              params: DotParameters = DotParameters()) -> list[Dot]:
    """Every dot of the most common kind in ``area``, with no reference given.

    Candidates are the regions darker and lighter than Otsu's threshold of the area that pass
    the ellipsoid-shape test and do not touch the area's edge; the kind is the candidate with
    the most others of its polarity within the size precision of its area; each of those is
    then measured with the grey-level bounds learned from its own interior (vpDot2's formula),
    as an init at it would.

    Returns
    -------
    list of Dot, in raster order (v, then u).
    """
    p = _as_channels(image)
    H, W = p.shape[:2]
    u0, v0, aw, ah = _clip_area(area, (W, H))
    win = p[v0:v0 + ah, u0:u0 + aw]
    grey = win.mean(axis=2)
    g8 = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    t, _ = cv2.threshold(g8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    found = []  # (polarity, stats, seed (x, y))
    for pol, lo, hi in ((0, -1.0, t), (1, t + 0.5, 256.0)):
        bounds = (np.array([lo]), np.array([hi]))
        cands, lab, _ = _candidates(grey[:, :, None], bounds, params, None)
        for i, (x, y, w, h, a), _ in cands:
            if x <= 0 or y <= 0 or x + w >= aw or y + h >= ah or a < params.min_search_pixels:
                continue
            comp = np.pad((lab[y:y + h, x:x + w] == i).view(np.uint8), 1)
            dist = cv2.distanceTransform(comp, cv2.DIST_L2, 3)[1:-1, 1:-1]
            yi, xi = np.unravel_index(int(np.argmax(dist)), dist.shape)  # the deepest pixel
            found.append((pol, (x, y, w, h, a), (x + int(xi), y + int(yi))))
    if not found:
        return []
    # the kinds: per polarity, runs of areas whose consecutive ratio stays within 1 / s (a
    # grid seen in perspective spans more than one size precision from end to end)
    gap = 1.0 / params.size_precision if params.size_precision > 0 else math.inf
    kinds = []
    for pol in (0, 1):
        run = []
        for f in sorted((f for f in found if f[0] == pol), key=lambda f: f[1][4]):
            if run and f[1][4] > gap * run[-1][1][4]:
                kinds.append(run)
                run = []
            run.append(f)
        if run:
            kinds.append(run)
    kind = max(kinds, key=lambda k: (len(k), sum(f[1][4] for f in k)))
    dots = []
    for f in kind:
        try:
            dots.append(DotTracker(params, smooth=False).init(image, (u0 + f[2][0], v0 + f[2][1])))
        except FeatureLostError:
            continue
    dots.sort(key=lambda d: (d.bbox[1], d.bbox[0]))
    return dots


class DotTracker:
    """Track one grey-level (or colour) dot across frames (vpDot2's init / track).

    Parameters
    ----------
    params : DotParameters
    smooth : bool
        Predict and gate with a filterpy constant-velocity smoother (default); otherwise the
        window is centred on the last centre.
    sigma_a : float
        The smoother's acceleration noise [px/frame^2] (a hand-held board: a few px/frame^2).
    max_coast : int
        Frames coasted through (gated measurements) before the dot is declared lost.

    State: ``last`` (the last measured :class:`Dot`), the bounds, the reference size, the smoother.
    """

    def __init__(self, params: DotParameters = DotParameters(), *, smooth: bool = True,
                 sigma_a: float = 1.0, max_coast: int = 3) -> None:
        self.params = params
        self.smooth = smooth
        self.sigma_a = sigma_a
        self.max_coast = max_coast
        self.last: Dot | None = None
        self.smoother: FeatureSmoother | None = None

    # ----- init ---------------------------------------------------------------------------
    def init(self, image: np.ndarray, uv: Sequence[float]) -> Dot:
        """Start on the dot under pixel ``uv`` = (u, v): bounds from that pixel's grey level
        (vpDot2's formula), the region holding it, then bounds from the region's own level.

        Raises
        ------
        FeatureLostError
            No dot-like region there (a pixel of a large or non-elliptic region).
        ValueError
            ``uv`` outside the image.
        """
        p = _as_channels(image)
        H, W = p.shape[:2]
        u, v = (int(round(float(x))) for x in uv)
        if not (0 <= u < W and 0 <= v < H):
            raise ValueError(f"init point ({uv[0]}, {uv[1]}) lies outside the {W}x{H} image")
        bounds = grey_level_bounds(p[v, u], self.params.grey_level_precision)
        dot = None
        for _ in range(2):  # the pixel's bounds, then the dot's own level's
            mask = _in_bounds(p, bounds)
            if not mask[v, u]:
                break
            n, lab = cv2.connectedComponents(mask.view(np.uint8), connectivity=8)
            comp = lab == lab[v, u]
            ys, xs = np.nonzero(comp)
            if len(xs) < self.params.min_pixels:
                raise FeatureLostError(f"init at ({u}, {v}): region of {len(xs)} px, too small for a dot")
            if len(xs) > 0.25 * W * H:
                raise FeatureLostError(f"init at ({u}, {v}): the region within grey levels "
                                       f"{bounds[0].round(0).tolist()}..{bounds[1].round(0).tolist()} "
                                       f"covers {len(xs)} px, not a dot")
            if not _ellipse_ok(mask, comp, self.params):
                raise FeatureLostError(f"init at ({u}, {v}): the region is not an ellipse (shape test)")
            dot = measure_dot(p, comp, (0, 0), bounds, mask & ~comp, (W, H))
            bounds = grey_level_bounds(dot.level, self.params.grey_level_precision)
        if dot is None:
            raise FeatureLostError(f"init at ({u}, {v}): no dot there")
        self._start(dot, bounds)
        return self.last

    def _start(self, dot: Dot, bounds) -> None:
        self.bounds = bounds
        self.last = dot
        self._ref = (dot.width, dot.height, dot.n_pixels)
        if self.smooth:
            size = max(dot.width, dot.height)
            self.smoother = FeatureSmoother(n=2, sigma_z=0.2, sigma_a=self.sigma_a,
                                            gate_floor=size / 3.0, max_coast=self.max_coast,
                                            v0_sigma=float(size))
            self.smoother.update(dot.center)

    # ----- one frame ----------------------------------------------------------------------
    def predict(self) -> np.ndarray:
        """Predicted centre (u, v) [px] of the next frame."""
        if self.last is None:
            raise FeatureLostError("dot tracker not initialised: call init() first")
        if self.smoother is not None:
            return self.smoother.predict_next()
        return self.last.center

    def window(self, grow: float = 1.0, size: tuple[int, int] | None = None) -> tuple[int, int, int, int]:
        """The search window ``(u0, v0, width, height)`` [px] around :meth:`predict`."""
        c = self.predict()
        side = int(math.ceil(max(max(self._ref[0], self._ref[1]) * self.params.window_factor * grow, 24)))
        u0, v0 = int(round(c[0] - side / 2)), int(round(c[1] - side / 2))
        if size is None:
            return u0, v0, side, side
        try:
            return _clip_area((u0, v0, side, side), size)
        except ValueError:
            raise FeatureLostError(f"the dot's predicted window {(u0, v0, side, side)} "
                                   "left the image") from None

    def track(self, image: np.ndarray) -> Dot:
        """Find the dot in the next frame.

        Returns
        -------
        Dot; flagged ``coasted`` (centre = the prediction) when nothing plausible was found
        (up to ``max_coast`` frames in a row).

        Raises
        ------
        FeatureLostError
            No valid dot in the window grown to 4x, or coasting beyond ``max_coast`` frames.
        """
        if self.last is None:
            raise FeatureLostError("dot tracker not initialised: call init() first")
        p = _as_channels(image)
        H, W = p.shape[:2]
        pred = self.predict()
        found = None
        for grow in (1.0, 2.0, 4.0):
            u0, v0, ww, wh = self.window(grow, (W, H))
            win = p[v0:v0 + wh, u0:u0 + ww]
            found = self._find(win, (u0, v0), pred, (W, H))
            if found is not None:
                break
        if found is None:
            why = (f"no dot like the last one ({self._ref[2]} px) within the gate, in "
                   f"{4 * self.params.window_factor:.0f} dot sizes of ({pred[0]:.1f}, {pred[1]:.1f})")
            if self.smoother is None or self.smoother.missed >= self.max_coast:
                raise FeatureLostError(why)
            c = self.smoother.update(None)  # coast on the prediction
            return replace(self.last, u=float(c[0]), v=float(c[1]), flags=self.last.flags + ("coasted",))
        dot, tightened = found
        if self.smoother is not None:
            if self.smoother.gate_distance(dot.center) > self.smoother.gate:
                self.smoother.reset()  # a stop or a jerk back: restart from rest at the dot
            self.smoother.update(dot.center)
        self.last = dot
        if not tightened:  # the reference size stays that at the dot's own precision
            self._ref = (dot.width, dot.height, dot.n_pixels)
        self.bounds = grey_level_bounds(dot.level, self.params.grey_level_precision)
        return dot

    def _plausible(self, z: np.ndarray) -> bool:
        """Within the smoother's gate of the prediction, or within the gate's radius without
        the prediction's uncertainty (``sqrt(gate) * gate_floor``, about 1.4 dot sizes) of the
        last centre: a hand-held board also stops dead or jerks back, which no constant velocity
        predicts."""
        if self.smoother is None:
            return True
        sm = self.smoother
        if sm.gate_distance(z) <= sm.gate:
            return True
        return bool(np.hypot(*(np.asarray(z) - self.last.center)) <= math.sqrt(sm.gate) * sm.gate_floor)

    def _find(self, win: np.ndarray, origin, pred, size):
        """The valid dot nearest ``pred`` in ``win``, tightening the precision when the region at
        the prediction has merged with something larger; None if there is none."""
        prec = self.params.grey_level_precision
        for tightened in (False, True, True, True):
            bounds = grey_level_bounds(self.last.level, prec)
            cands, lab, mask = _candidates(win, bounds, self.params, self._ref, shrink=tightened)
            pu, pv = pred[0] - origin[0], pred[1] - origin[1]
            for i, _, _ in sorted(cands, key=lambda c: math.hypot(c[2][0] - pu, c[2][1] - pv)):
                comp = lab == i
                try:
                    dot = measure_dot(win, comp, origin, bounds, mask & ~comp, size)
                except FeatureLostError:
                    continue
                if self._plausible(dot.center):
                    return dot, tightened
                break  # the nearest valid region is beyond the gate: a neighbour, not this dot
            prec = 0.5 * (1.0 + prec)  # narrower bounds: a higher threshold for a light dot
        return None
