"""A colour blob tracker in the spirit of ViSP's vpDot2: one marker colour, frame to frame.

Each frame the tracker segments the marker colour in a window (:mod:`lvs.vision.segment`: the
coverage ``s`` and colour residual ``r`` of each pixel; the mask ``s > 0.5 level``, ``r < 0.6``),
and its connected components are the candidates; the chosen blob's centre is the first moment of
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

Each blob's pass (background, score, mask, components, choice, weights, moments, edge tests)
is one compiled call (:func:`lvs.vision._compiled.track_blob`); tests/_blob_reference.py holds
the same pass in numpy and OpenCV, the reference that tests/test_tracker_compiled.py compares
it with.

Coordinates are full-image pixels (u, v), u right, v down, pixel centres at integers;
``bbox = (u_min, v_min, width, height)``. ViSP's vpImagePoint is (i, j) = (v, u).

Shape models (the tracked centre is the image of the marker's 3-D centre, :mod:`lvs.vision.centres`):
``shape="sphere"``: :func:`lvs.vision.centres.sphere_center` (from the blob's moments), or
:func:`lvs.vision.centres.sphere_center_arcs` where an occluder touches it; ``shape="ring"``: the
pole of the vanishing line with respect to its edges, from :func:`lvs.vision.centres.ring_conics`
(moments of the hole and the filled disc) when the ring is whole, else from
:func:`lvs.vision.centres.ring_center` (edge points along rays that miss the occluder).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from lvs.model.camera import CameraParameters
from lvs.vision import _compiled
from lvs.vision.centres import (
    _BOX_VARIANCE,
    _RAY_STEP,
    _intrinsics,
    _ray_table,
    _remap_grid32,
    _vanishing_line,
    conic_from_moments,
    ring_center,
    sphere_center_arcs,
    sphere_center_from_conic,
)
from lvs.vision.segment import FeatureLostError, _rgb32, _score_vector

__all__ = ["FeatureLostError", "Blob", "BlobTracker", "MARKER_COLORS", "parse_color", "read_image",
           "ImageReadError", "track_image"]

MARKER_COLORS = {"hand": (255.0, 0.0, 0.0), "target": (0.0, 255.0, 0.0)}
"""The plant's flat marker colours (RGB): hand sphere pure red, target ring pure green."""

_NO_K = np.eye(3)  # the compiled pass's intrinsics argument for a tracker without a camera (shape "disc")
_NO_K.flags.writeable = False
_NO_B = np.zeros(3, np.float32)  # ... and its background and score vector arguments when they are not known
_NO_B.flags.writeable = False
_R2_MAX = np.float32(0.36)  # the mask's largest squared colour residual (r < 0.6)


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
        Centre model: coverage centroid; the sphere's or the ring's (:mod:`lvs.vision.centres`;
        pass the ring normal to :meth:`track`).
    camera : CameraParameters, required for "sphere" and "ring".
    foreign_tol : float
        Colour residual above which a pixel next to the blob counts as an occluder.
    unmix : sequence of colours
        Other marker colours whose mixtures with the background must score no coverage
        (the hand's red anti-aliased edge inside the ring's hole is no ring).
    achromatic : bool
        Also project out the grey axis from the coverage: greys (the arm, shading of a white
        background) score 0 and a shaded marker scores its brightness. Either way a pixel
        whose colour is mostly grey is never the marker (grey rejection, :mod:`lvs.vision.segment`): a grey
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

        The mean of the poles of :func:`lvs.vision.centres.ring_conics`' two edges when they agree
        within ``pole_tol_px`` (``pole_tol_binary_px`` on all-or-nothing pixels, whose quantisation
        alone scatters them by up to 0.4 px at 320x240): a hidden sector biases the two edges
        apart. Otherwise :func:`lvs.vision.centres.ring_center`, which drops the rays through the
        hidden sector. Conics, poles, agreement test and rays are one compiled call
        (:func:`lvs.vision._compiled.ring_pole`).
        """
        wts, o, foreign, c, _, comp = self._last_weights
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
        return ring_center(wts, o, c, self.camera, normal, foreign)[0]  # a compiled fit refused

    def _search(self, region: np.ndarray, origin: tuple[int, int], pred: np.ndarray | None,
                validate: bool, window_edge: bool, normal: Sequence[float] | None) -> Blob:
        """The blob in ``region`` (top-left pixel at ``origin``) nearest ``pred``: the background,
        score, mask, components, candidates, choice, weights, moments, edge tests and the sphere's
        centre in one compiled call (:func:`lvs.vision._compiled.track_blob`), then
        :meth:`_conclude`. The score vectors of the last background are kept
        (:func:`lvs.vision.segment._score_vector` of a new one, and the call again)."""
        p = _rgb32(region)
        grey = not self.achromatic  # a mostly grey pixel is never the marker (lvs.vision.segment)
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
            where = ("image" if tuple(origin) == (0, 0) and (p.shape[1], p.shape[0]) == (W, H)
                     else f"region at {origin}")
            raise FeatureLostError(f"no blob {what} {tuple(int(c) for c in self.color)} in the "
                                   f"{p.shape[1]}x{p.shape[0]} {where}")
        self.level = level
        if status == 2:
            raise FeatureLostError("blob has no weight")
        mu = np.array([[muu, muv], [muv, mvv]])
        blob = self._conclude(origin, o, lab_s, group, group_box, comp, wts, foreign, n_foreign, m00,
                              (cu, cv), mu, border, cut, normal, sphere_uv)
        return dataclasses.replace(blob, ambiguous=True) if ambiguous else blob

    def _whole_sphere(self, sphere_uv, c, mu) -> tuple[float, float]:
        """The centre of an unhidden sphere's image: the compiled conic's, else the moments'."""
        if math.isfinite(sphere_uv[0]) and math.isfinite(sphere_uv[1]):
            return sphere_uv
        return sphere_center_from_conic(conic_from_moments(c, mu), self.camera)

    def _conclude(self, origin, o, lab_s, group, group_box, comp, wts, foreign, n_foreign, m00, c, mu,
                  border, cut, normal, sphere_uv) -> Blob:
        """The blob from its weights and edge tests: flags, shape model, the reference size.
        ``sphere_uv``: :func:`lvs.vision.centres.sphere_center` of the moments, computed in the
        compiled pass, NaN where its conic was not finite."""
        area_px, bw, bh, x0, y0 = group_box
        self._cut = bool(cut)
        partial = bool(border or cut or n_foreign >= 2)
        whole = not border and not cut
        self._last_weights = (wts, o, foreign, c, whole, comp)
        centre, method = c, "centroid"
        if self.shape == "sphere" and whole:
            if n_foreign < 2:
                centre, method = self._whole_sphere(sphere_uv, c, mu), "sphere"
            else:
                try:
                    pieces = [lab_s == j for j in group]
                    centre, _ = sphere_center_arcs(wts, o, pieces, self.camera, foreign)
                    method = "sphere-arcs"
                except FeatureLostError:  # too little outline beside no foreign pixel
                    if _apart(foreign, comp):
                        # a gap of background all round (a small hand inside the ring, plain
                        # pixels): nothing hides the outline, the whole blob's conic holds
                        centre, method, partial = self._whole_sphere(sphere_uv, c, mu), "sphere", False
                    # else the centroid, flagged partial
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


def _apart(foreign: np.ndarray, comp: np.ndarray, touching: int = 2) -> bool:
    """At most ``touching`` foreign pixels touch the component (4-neighbours): a gap of
    background lies between the blob and whatever else is near, so it hides none of the blob's
    outline (a pixel or two of the blob's antialiased edge may reach across a one-pixel gap; an
    occluder crossing the blob borders it along its whole width)."""
    near = comp.copy()
    near[1:] |= comp[:-1]
    near[:-1] |= comp[1:]
    near[:, 1:] |= comp[:, :-1]
    near[:, :-1] |= comp[:, 1:]
    return int(np.count_nonzero(foreign & near)) <= touching


def read_image(path: str) -> np.ndarray:
    """Read a PNG/JPEG file as an RGB uint8 array (h, w, 3).

    Raises
    ------
    ImageReadError
        The file is missing or not a readable image.
    """
    import os
    if os.path.isdir(path):
        raise ImageReadError(f"{path}: is a directory; give an image file")
    if not os.path.isfile(path):
        raise ImageReadError(f"{path}: no such file")
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise ImageReadError(f"{path}: not a readable image (PNG or JPEG expected)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def track_image(path: str, color: str | Sequence[float] = "hand") -> Blob:
    """Detect one blob of ``color`` in an image file (the largest): used by ``lvs track``."""
    return BlobTracker(color).track(read_image(path))
