"""Grey-level (and colour) dots in the manner of ViSP's vpDot2 in real camera frames: search and track.

What a dot is, its bounds, its validity tests and its sub-pixel centre are
:mod:`lvs.vision.dotmeasure` (re-exported here). This module finds dots: every dot like a given
one in an area (:func:`search_dots_in_area`, vpDot2's ``searchDotsInArea``), every dot of the
most common kind with none given (:func:`find_dots`), and one dot frame to frame
(:class:`DotTracker`).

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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import cv2
import numpy as np

from lvs.vision.dotmeasure import (
    Dot,
    DotParameters,
    as_channels,
    candidates,
    clip_area,
    ellipse_bad_share,
    grey_level_bounds,
    in_bounds,
    measure_dot,
    refusal,
)
from lvs.vision.segment import FeatureLostError
from lvs.vision.smoother import FeatureSmoother

__all__ = ["grey_level_bounds", "DotParameters", "Dot", "DotTracker", "measure_dot",
           "search_dots_in_area", "find_dots", "FeatureLostError"]

_DEFAULTS = DotParameters()  # vpDot2's defaults (frozen: one instance serves every call)


def search_dots_in_area(image: np.ndarray, reference: Dot, area: Sequence[int] | None = None,
                        params: DotParameters = _DEFAULTS) -> list[Dot]:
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
    p = as_channels(image)
    H, W = p.shape[:2]
    u0, v0, aw, ah = clip_area(area, (W, H))
    win = p[v0:v0 + ah, u0:u0 + aw]
    ref = (reference.width, reference.height, reference.n_pixels)
    cands, lab, mask = candidates(win, reference.bounds, params, ref)
    dots = []
    for i, _, _ in cands:
        comp = lab == i
        try:
            dots.append(measure_dot(win, comp, (u0, v0), reference.bounds, mask & ~comp, (W, H)))
        except FeatureLostError:
            continue
    dots.sort(key=lambda d: (d.bbox[1], d.bbox[0]))
    return dots


def find_dots(image: np.ndarray, area: Sequence[int] | None = None,
              params: DotParameters = _DEFAULTS, *, expect: int | None = None,
              same_kind: bool = False, dropped: list | None = None) -> list[Dot]:
    """Every dot in ``area``, with no reference given.

    Candidates are the regions darker and lighter than Otsu's threshold of the area, of at
    least ``min_search_pixels``, that do not touch the area's edge (a region cut by it is not
    whole). Each is started as :meth:`DotTracker.init` at its deepest pixel would be: the same
    acceptance test (:func:`lvs.vision.dotmeasure.refusal`) keeps it or drops it, with its
    reason. With ``same_kind`` only the most common kind of the accepted dots is kept (per
    polarity, runs of areas whose consecutive ratio stays within ``1 / s``; the run with the
    most dots), as a grid's dots are; otherwise every accepted dot. With ``expect`` the
    ``expect`` best are kept (fewest bad shape-test samples, then strongest contrast).

    Parameters
    ----------
    dropped : list, optional
        Filled with ``((u, v), reason)`` per dropped candidate (its deepest pixel).

    Returns
    -------
    list of Dot, in raster order (v, then u).
    """
    p = as_channels(image)
    H, W = p.shape[:2]
    u0, v0, aw, ah = clip_area(area, (W, H))
    win = p[v0:v0 + ah, u0:u0 + aw]
    grey = win.mean(axis=2)
    g8 = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    t, _ = cv2.threshold(g8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    drop = dropped if dropped is not None else []
    loose = replace(params, ellipsoid_shape_precision=0.0)  # the shape is judged once, at init
    whole = (u0, v0, aw, ah) == (0, 0, W, H)
    found = []  # (polarity, dot, bad shape-test share)
    seen: set = set()
    for pol, lo, hi in ((0, -1.0, t), (1, t + 0.5, 256.0)):
        bounds = (np.array([lo]), np.array([hi]))
        cands, lab, _ = candidates(grey[:, :, None], bounds, loose, None)
        for i, (x, y, w, h, a), _ in cands:
            if a < params.min_search_pixels:
                continue
            comp = np.pad((lab[y:y + h, x:x + w] == i).view(np.uint8), 1)
            dist = cv2.distanceTransform(comp, cv2.DIST_L2, 3)[1:-1, 1:-1]
            yi, xi = np.unravel_index(int(np.argmax(dist)), dist.shape)  # the deepest pixel
            seed = (u0 + x + int(xi), v0 + y + int(yi))
            if not whole and (x <= 0 or y <= 0 or x + w >= aw or y + h >= ah):
                drop.append((seed, "touches the search area's edge (not whole)"))
                continue
            tr = DotTracker(params, smooth=False)
            try:
                dot = tr.init(image, seed)
            except FeatureLostError as exc:
                drop.append((seed, str(exc).split(": ", 1)[-1]))
                continue
            if dot.bbox in seen:  # two seeds of one dot
                continue
            seen.add(dot.bbox)
            found.append((pol, dot, tr.shape_bad))
    if same_kind and found:
        gap = 1.0 / params.size_precision if params.size_precision > 0 else math.inf
        kinds = []
        for pol in (0, 1):
            run: list = []
            for f in sorted((f for f in found if f[0] == pol), key=lambda f: f[1].n_pixels):
                if run and f[1].n_pixels > gap * run[-1][1].n_pixels:
                    kinds.append(run)
                    run = []
                run.append(f)
            if run:
                kinds.append(run)
        kind = max(kinds, key=lambda k: (len(k), sum(f[1].n_pixels for f in k)))
        for f in found:
            if not any(f is g for g in kind):
                drop.append(((round(f[1].u), round(f[1].v)), "a dot of another kind (size or polarity)"))
        found = kind
    if expect is not None and len(found) > expect:
        ranked = sorted(found, key=lambda f: (f[2], -float(np.abs(f[1].level - f[1].background).max())))
        for f in ranked[expect:]:
            drop.append(((round(f[1].u), round(f[1].v)), f"not among the {expect} best (--expect)"))
        found = ranked[:expect]
    dots = [f[1] for f in found]
    dots.sort(key=lambda d: (d.bbox[1], d.bbox[0]))
    return dots


class DotTracker:
    """Track one grey-level (or colour) dot across frames (vpDot2's init / track).

    Parameters
    ----------
    params : DotParameters
    smooth : bool
        Predict and gate with a filterpy constant-velocity smoother (default); otherwise the
        window is centred on the last centre and every valid candidate is taken.
    sigma_a : float
        The smoother's acceleration noise [px/frame^2] (a hand-held board: a few px/frame^2).
    gate_px : float
        The gate's least floor [px]: the floor ``max(gate_px, size / 10)`` (``size`` the dot's
        larger bbox side) is added to the prediction's standard deviation in the gate, so the
        gate's radius is at least about 4.3 floors. Mostly pixels of motion: a small dot's
        gate does not grow with it (15 px dots: 1.5 px, a radius of ~7 px, where the old floor
        of a third of the size gave ~21 px); a blob of hundreds of pixels, whose centre
        wanders with its cut and its shape, gets a tenth of its size.
    max_coast : int
        Frames flagged ``jump`` or ``coasted`` in a row before the dot is declared lost.
    reacquire_px : float
        Two rejected measurements in a row whose step agrees with the predicted step within
        this [px] are the dot itself, shifted at once (a dropped video frame, a jerk): the
        track restarts on the second, flagged ``reacquired``. A blob that stands still where
        a moving dot was does not agree.

    State: ``last`` (the last measured :class:`Dot`), the bounds, the reference size, the smoother.
    """

    def __init__(self, params: DotParameters = _DEFAULTS, *, smooth: bool = True,
                 sigma_a: float = 1.0, gate_px: float = 1.5, max_coast: int = 3,
                 reacquire_px: float = 1.0) -> None:
        self.params = params
        self.smooth = smooth
        self.sigma_a = sigma_a
        self.gate_px = gate_px
        self.max_coast = max_coast
        self.reacquire_px = reacquire_px
        self.last: Dot | None = None
        self.smoother: FeatureSmoother | None = None
        self.shape_bad = 0.0
        self._rejected: list[np.ndarray] = []
        self._jump_S: np.ndarray | None = None  # the gate's S frozen at a jump's first frame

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
        p = as_channels(image)
        H, W = p.shape[:2]
        u, v = (int(round(float(x))) for x in uv)
        if not (0 <= u < W and 0 <= v < H):
            raise ValueError(f"init point ({uv[0]}, {uv[1]}) lies outside the {W}x{H} image")
        bounds = grey_level_bounds(p[v, u], self.params.grey_level_precision)
        dot = None
        for _ in range(2):  # the pixel's bounds, then the dot's own level's
            mask = in_bounds(p, bounds)
            if not mask[v, u]:
                break
            n, lab = cv2.connectedComponents(mask.view(np.uint8), connectivity=8)
            comp = lab == lab[v, u]
            why = refusal(mask, comp, self.params, (W, H))
            if why is not None:
                raise FeatureLostError(f"init at ({u}, {v}): {why}")
            self.shape_bad = ellipse_bad_share(mask, comp, self.params)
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
                                            gate_floor=max(self.gate_px, size / 10.0),
                                            max_coast=self.max_coast, v0_sigma=float(size))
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
            return clip_area((u0, v0, side, side), size)
        except ValueError:
            raise FeatureLostError(f"the dot's predicted window {(u0, v0, side, side)} "
                                   "left the image") from None

    def track(self, image: np.ndarray) -> Dot:
        """Find the dot in the next frame.

        Returns
        -------
        Dot; flagged ``jump`` (the valid candidate nearest the prediction lies outside the
        gate: it is not taken, the centre is the prediction) or ``coasted`` (no valid
        candidate; the centre is the prediction), up to ``max_coast`` frames in a row;
        ``reacquired`` (see ``reacquire_px``); ``border`` (touches the image edge).

        Raises
        ------
        FeatureLostError
            More than ``max_coast`` frames in a row flagged ``jump`` or ``coasted`` (the dot is
            lost; :class:`lvs.vision.sequence.DotLostError` says so).
        """
        if self.last is None:
            raise FeatureLostError("dot tracker not initialised: call init() first")
        p = as_channels(image)
        H, W = p.shape[:2]
        pred = self.predict()
        found = None
        for grow in (1.0, 2.0, 4.0):
            u0, v0, ww, wh = self.window(grow, (W, H))
            win = p[v0:v0 + wh, u0:u0 + ww]
            found = self._find(win, (u0, v0), pred, (W, H))
            if found is not None:
                break
        flag = ""
        if found is None:
            flag = "coasted"
            why = (f"no dot like the last one ({self._ref[2]} px) in "
                   f"{4 * self.params.window_factor:.0f} dot sizes of ({pred[0]:.1f}, {pred[1]:.1f})")
        elif not self._plausible(found[0].center):
            z = found[0].center
            if self._rejected and self._consistent(self._rejected[-1], z, pred):
                self.smoother.reset()
                self.smoother.update(self._rejected[-1])
                self.smoother.update(z)  # restarts with the run's velocity
                self._rejected, self._jump_S = [], None
                return self._take(found, ("reacquired",))
            self._rejected.append(z)
            if self._jump_S is None:  # the gate stays this frame's while the jump lasts
                self._jump_S = self._gate_S()
            flag = "jump"
            why = (f"the nearest dot, at ({z[0]:.1f}, {z[1]:.1f}), is {np.hypot(*(z - pred)):.1f} px from "
                   f"the prediction ({pred[0]:.1f}, {pred[1]:.1f}), outside the gate (jump)")
        if flag:
            if found is None:
                self._rejected = []  # (the frozen gate stays: the jump has not ended)
            if self.smoother is None or self.smoother.missed >= self.max_coast:
                n = 1 if self.smoother is None else self.smoother.missed + 1
                raise FeatureLostError(f"{n} frame(s) in a row flagged jump or coasted, more than "
                                       f"max_coast={self.max_coast}; the last: {why}")
            c = self.smoother.update(None)  # coast on the prediction
            return replace(self.last, u=float(c[0]), v=float(c[1]), flags=(flag,))
        self._rejected = []
        if self.smoother is not None:
            if self.smoother.gate_distance(found[0].center) > self.smoother.gate:
                self.smoother.reset()  # a stop or a jerk back: restart from rest at the dot
            self.smoother.update(found[0].center)
        return self._take(found, ())

    def _gate_S(self) -> np.ndarray:
        """The gate's ``S`` of the coming frame: the predicted position's covariance, plus
        ``R`` and the floor (see :meth:`lvs.vision.smoother.FeatureSmoother.gate_distance`)."""
        sm = self.smoother
        P = sm.kf.P if sm._predicted else sm.kf.F @ sm.kf.P @ sm.kf.F.T + sm.kf.Q
        return P[:2, :2] + sm.kf.R + sm.gate_floor ** 2 * np.eye(2)

    def _take(self, found, extra: tuple[str, ...]) -> Dot:
        self._jump_S = None
        dot, tightened = found
        if extra:
            dot = replace(dot, flags=dot.flags + extra)
        self.last = dot
        if not tightened:  # the reference size stays that at the dot's own precision
            self._ref = (dot.width, dot.height, dot.n_pixels)
        self.bounds = grey_level_bounds(dot.level, self.params.grey_level_precision)
        return dot

    def _consistent(self, z_prev: np.ndarray, z: np.ndarray, pred: np.ndarray) -> bool:
        """The step between two rejected measurements agrees with the predicted step (the
        smoother's velocity) within ``reacquire_px``."""
        v = self.smoother.kf.x[2:, 0] if self.smoother is not None else np.zeros(2)
        return bool(np.hypot(*((z - z_prev) - v)) <= self.reacquire_px)

    def _plausible(self, z: np.ndarray) -> bool:
        """Within the smoother's gate of the prediction, or within the gate's radius without
        the prediction's uncertainty (``sqrt(gate) * gate_floor``) of the last centre: a
        hand-held board also stops dead or jerks back, which no constant velocity predicts.
        While a jump lasts the gate keeps the size it had at its first frame: coasting widens
        the prediction's uncertainty, which must not let the blob that caused the jump in."""
        if self.smoother is None:
            return True
        sm = self.smoother
        if self._jump_S is not None:
            y = np.asarray(z, dtype=float) - self.predict()
            if float(y @ np.linalg.solve(self._jump_S, y)) <= sm.gate:
                return True
        elif sm.gate_distance(z) <= sm.gate:
            return True
        return bool(np.hypot(*(np.asarray(z) - self.last.center)) <= math.sqrt(sm.gate) * sm.gate_floor)

    def _find(self, win: np.ndarray, origin, pred, size):
        """The valid dot nearest ``pred`` in ``win``, tightening the precision when the region at
        the prediction has merged with something larger: the first within the gate, else the
        nearest found (outside it; the caller flags it), else None."""
        prec = self.params.grey_level_precision
        outside = None
        for tightened in (False, True, True, True):
            bounds = grey_level_bounds(self.last.level, prec)
            cands, lab, mask = candidates(win, bounds, self.params, self._ref, shrink=tightened)
            pu, pv = pred[0] - origin[0], pred[1] - origin[1]
            for i, _, _ in sorted(cands, key=lambda c: math.hypot(c[2][0] - pu, c[2][1] - pv)):
                comp = lab == i
                try:
                    dot = measure_dot(win, comp, origin, bounds, mask & ~comp, size)
                except FeatureLostError:
                    continue
                if self.params.refuse_border and "border" in dot.flags:
                    continue
                if self._plausible(dot.center):
                    return dot, tightened
                if outside is None:
                    outside = (dot, tightened)
                break  # the nearest valid region is beyond the gate: try a higher threshold
            prec = 0.5 * (1.0 + prec)  # narrower bounds: a higher threshold for a light dot
        return outside
