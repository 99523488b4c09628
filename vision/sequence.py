"""Dots tracked through image sequences and videos, and what ``lvs track`` writes of them.

Inputs (:func:`expand_inputs`, :func:`read_frames`): image files, globs (``'img/*.png'``), a
ViSP-style printf pattern (``image.%04d.png``: every existing number, in order, from the
first), or video files (``.mp4 .avi .mov .mkv .webm .mpg``, read by OpenCV's
``VideoCapture``).

Trackers, one per dot and alike to the loop (:class:`SequenceTracker`): grey-level dots
(:class:`lvs.vision.dot.DotTracker`, bounds learned at init) or coloured markers
(:class:`ColourDotTracker`, a :class:`lvs.vision.blob.BlobTracker` started at a pixel). Dots are
numbered from 0 in the order given (``--init``) or found (``--search``, raster order).

A rigid pattern (``pattern="rigid"``): with four or more dots measured in a frame, each dot's
centre is compared with where the others put it, through a homography (five or more dots;
an affine map for four) from the first frame's centres fitted by RANSAC; a dot more than
``pattern_tol_px`` off it is flagged ``pattern``.

Outputs, each written frame by frame so that an interrupted run keeps what it tracked:
:class:`CsvLog` (``frame,dot,u,v,area,flags``, flags ``;``-joined, empty ``u, v`` for a lost
dot; with a camera also ``x,y``, normalised; the file is created with its first row, so a
run that fails before any leaves none), and :class:`Overlay` (each frame with each dot's
centre as a thin circle and a 1-px cross, its window thin, its number offset with a leader
line, and a magnified inset per dot below the frame; a video or a folder of PNGs).
"""

from __future__ import annotations

import csv
import glob
import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from lvs.model.camera import CameraParameters
from lvs.vision.blob import BlobTracker, FeatureLostError, ImageReadError
from lvs.vision.dot import DotParameters, DotTracker, find_dots, grey_level_bounds
from lvs.vision.overlay import FrameSink

__all__ = ["VIDEO_EXTENSIONS", "expand_inputs", "read_frames", "read_one_channel", "ColourDotTracker",
           "DotRecord",
           "SequenceTracker", "CsvLog", "Overlay", "DotLostError", "CENTRE_BGR"]

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".mpg", ".mpeg", ".m4v")
CENTRE_BGR = (0, 0, 255)
"""Colour of the centre marker an :class:`Overlay` draws (pure red, BGR)."""


class DotLostError(FeatureLostError):
    """A dot was lost: ``dot`` (its number), ``frame`` (index from 0), ``image`` (its name)."""

    def __init__(self, dot: int, frame: int, image: str, why: str) -> None:
        super().__init__(f"dot {dot} lost at frame {frame} ({image}): {why}")
        self.dot, self.frame, self.image = dot, frame, image


def _is_video(path: str) -> bool:
    return os.path.splitext(path)[1].lower() in VIDEO_EXTENSIONS


def _looks_like_video(path: str) -> bool:
    """The file starts as a video container does: ISO MP4/MOV (``ftyp``), AVI (``RIFF``),
    Matroska/WebM, MPEG program or elementary stream, Ogg, FLV, GIF."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
    except OSError:
        return True  # let the reader report it
    return (head[4:8] in (b"ftyp", b"moov", b"mdat", b"free", b"wide") or head[:4] in
            (b"RIFF", b"\x1a\x45\xdf\xa3", b"\x00\x00\x01\xba", b"\x00\x00\x01\xb3", b"OggS")
            or head[:3] in (b"FLV", b"GIF"))


def _printf_files(pattern: str) -> list[str]:
    """Existing files of a printf pattern with one integer field, by number, from the first
    up to the first gap (ViSP's ``vpVideoReader``)."""
    m = re.search(r"%(0?\d*)d", pattern)
    if m is None:
        return []
    head, tail = pattern[:m.start()], pattern[m.end():]
    numbers = []
    for f in glob.glob(glob.escape(head) + "*" + glob.escape(tail)):
        mid = f[len(head):len(f) - len(tail)] if tail else f[len(head):]
        if mid.isdigit() and (pattern % int(mid)) == f:
            numbers.append(int(mid))
    numbers.sort()
    run = numbers[:1]
    for k in numbers[1:]:
        if k != run[-1] + 1:
            break
        run.append(k)
    return [pattern % k for k in run]


def expand_inputs(inputs: Sequence[str]) -> list[str]:
    """Image files, globs, printf patterns and videos -> the list of files, in order.

    Raises
    ------
    ImageReadError
        An input matches no file.
    """
    out: list[str] = []
    for item in inputs:
        if "%" in item and re.search(r"%0?\d*d", item):
            files = _printf_files(item)
        elif any(c in item for c in "*?["):
            files = sorted(glob.glob(item))
        else:
            if os.path.isdir(item):
                raise ImageReadError(f"{item}: is a directory; give image files, a glob, a pattern "
                                     "such as image.%04d.png, or a video")
            files = [item] if os.path.isfile(item) else []
        if not files:
            raise ImageReadError(f"{item}: no such file (give image files, a glob, a pattern such as "
                                 "image.%04d.png, or a video)")
        out.extend(files)
    return out


def read_frames(files: Sequence[str], grey: bool) -> Iterator[tuple[str, np.ndarray]]:
    """``(name, image)`` per frame: grey (h, w) uint8 or RGB (h, w, 3) uint8; a video's frames
    are named ``VIDEO#k``.

    Raises
    ------
    ImageReadError
        A file is not a readable image or video.
    """
    for path in files:
        if _is_video(path):
            if not _looks_like_video(path):  # before FFmpeg, which would print its own line
                raise ImageReadError(f"{path}: not a readable video (no video container inside)")
            cap = cv2.VideoCapture(path)
            if not cap.isOpened():
                raise ImageReadError(f"{path}: not a readable video")
            k = 0
            try:
                while True:
                    ok, bgr = cap.read()
                    if not ok:
                        break
                    yield f"{path}#{k}", (cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if grey
                                          else cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                    k += 1
            finally:
                cap.release()
            if k == 0:
                raise ImageReadError(f"{path}: no frame could be decoded")
            continue
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
        if img is None:
            raise ImageReadError(f"{path}: not a readable image (PNG, JPEG, PGM) or video")
        yield path, img if grey else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_one_channel(path: str) -> np.ndarray | None:
    """The image of ``path`` if it is a one-channel (grey) file, else None (a colour image, or
    no readable image)."""
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED) if os.path.isfile(path) else None
    return img if img is not None and img.ndim == 2 else None


class ColourDotTracker:
    """A coloured marker (:class:`lvs.vision.blob.BlobTracker`) started at a pixel, with the
    interface of :class:`lvs.vision.dot.DotTracker` (``init``, ``track``, ``window``)."""

    def __init__(self, color: str | Sequence[float]) -> None:
        self.tracker = BlobTracker(color)

    def init(self, image: np.ndarray, uv: Sequence[float]):
        """The blob of the colour under ``uv`` (within its bounding box grown by 2 px).

        Raises
        ------
        FeatureLostError
            No blob of the colour there.
        """
        blob = self.tracker.track(image, predicted=np.asarray(uv, dtype=float))
        u0, v0, w, h = blob.bbox
        if not (u0 - 2 <= uv[0] <= u0 + w + 1 and v0 - 2 <= uv[1] <= v0 + h + 1):
            self.tracker.reset()
            rgb = tuple(int(c) for c in self.tracker.color)
            raise FeatureLostError(f"no blob of colour {rgb} at ({uv[0]:g}, {uv[1]:g}); the nearest "
                                   f"is at ({blob.u:.1f}, {blob.v:.1f})")
        return blob

    def track(self, image: np.ndarray):
        return self.tracker.track(image)

    def window(self, grow: float = 1.0, size: tuple[int, int] | None = None) -> tuple[int, int, int, int]:
        return self.tracker.window()


@dataclass
class DotRecord:
    """One dot in one frame: ``u, v`` [px] (None when lost), ``area`` [px^2], ``flags``,
    ``window`` (u0, v0, w, h) searched, or None."""

    dot: int
    u: float | None
    v: float | None
    area: float | None
    flags: tuple[str, ...] = ()
    window: tuple[int, int, int, int] | None = None
    xy: tuple[float, float] | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        d = {"dot": self.dot, "u": self.u, "v": self.v, "area": self.area, "flags": list(self.flags)}
        if self.xy is not None:
            d["x"], d["y"] = self.xy
        return d


class SequenceTracker:
    """Several dots through a sequence: :meth:`start` on the first frame, :meth:`step` on each next.

    Parameters
    ----------
    init : sequence of (u, v), optional
        One dot per point, numbered in that order.
    search : bool
        Every dot of the first frame (:func:`lvs.vision.dot.find_dots`), in ``area`` if given.
    area : (u, v, width, height), optional
    color : colour spec, optional
        Coloured markers (:class:`ColourDotTracker`) instead of grey-level dots.
    params : DotParameters, optional (default ``DotParameters()``)
    camera : CameraParameters, optional
        Adds the normalised ``(x, y)`` of every centre (:meth:`CameraParameters.pixel_to_meter`).
    expect : int, optional
        With ``search``: keep the ``expect`` best dots (:func:`lvs.vision.dot.find_dots`).
    pattern : None or "rigid"
        The dots move as one rigid plane: flag ``pattern`` on a dot that leaves it (see module).
    pattern_tol_px : float
        Largest distance [px] of a centre from the pattern's map of it.

    Attributes
    ----------
    dropped : list of ((u, v), reason)
        The search's candidates that were no dots, and why.
    """

    def __init__(self, init: Sequence[Sequence[float]] = (), search: bool = False,
                 area: Sequence[int] | None = None, color: str | Sequence[float] | None = None,
                 params: DotParameters | None = None, camera: CameraParameters | None = None,
                 expect: int | None = None, pattern: str | None = None,
                 pattern_tol_px: float = 1.0) -> None:
        if bool(init) == bool(search):
            raise ValueError("give either init points or search")
        if pattern not in (None, "rigid"):
            raise ValueError(f"pattern {pattern!r}: the only pattern is 'rigid'")
        if pattern == "rigid" and len(init) + 4 * bool(search) < 4:
            raise ValueError("--pattern rigid needs four or more dots")
        if search and color is not None:
            raise ValueError("--search finds grey-level dots: use it with --gray, or give the "
                             "coloured markers' positions with --init U,V")
        self.init_points = [tuple(float(x) for x in p) for p in init]
        self.search, self.area, self.color, self.camera = search, area, color, camera
        self.params = params if params is not None else DotParameters()
        self.expect, self.pattern, self.pattern_tol_px = expect, pattern, float(pattern_tol_px)
        self.trackers: list = []
        self.lost: dict[int, str] = {}
        self.dropped: list = []
        self.frame = -1
        self._ref_centres: np.ndarray | None = None

    def _record(self, j: int, obj, window) -> DotRecord:
        xy = None
        if self.camera is not None:
            xy = tuple(float(t) for t in self.camera.pixel_to_meter(np.array([obj.u, obj.v])))
        return DotRecord(j, float(obj.u), float(obj.v), float(obj.area), tuple(obj.flags), window, xy)

    def start(self, image: np.ndarray, name: str = "frame 0") -> list[DotRecord]:
        """Find the dots in the first frame.

        Raises
        ------
        FeatureLostError
            An init point holds no dot, or the search found none.
        """
        self.frame = 0
        if self.search:
            self.dropped = []
            dots = find_dots(image, self.area, self.params, expect=self.expect, dropped=self.dropped)
            if not dots:
                raise FeatureLostError(f"{name}: --search found no dot ({len(self.dropped)} candidates "
                                       "dropped; --verbose lists them)")
            self.trackers = []
            for d in dots:  # started from the search's own dot: no second init that could differ
                tr = DotTracker(self.params)
                tr._start(d, grey_level_bounds(d.level, self.params.grey_level_precision))
                self.trackers.append(tr)
            firsts = [tr.last for tr in self.trackers]
        else:
            self.trackers, firsts = [], []
            for j, p in enumerate(self.init_points):
                tr = ColourDotTracker(self.color) if self.color is not None else DotTracker(self.params)
                try:
                    firsts.append(tr.init(image, p))
                except FeatureLostError as exc:
                    raise FeatureLostError(f"dot {j}: --init {p[0]:g},{p[1]:g} in {name}: {exc}") from None
                self.trackers.append(tr)
        self._ref_centres = np.array([[d.u, d.v] for d in firsts])
        return [self._record(j, d, None) for j, d in enumerate(firsts)]

    def _pattern_flags(self, recs: list[DotRecord]) -> None:
        """Flag ``pattern`` on each measured dot more than ``pattern_tol_px`` from where the
        rigid map of the first frame's centres onto this frame's puts it."""
        ok = [i for i, r in enumerate(recs) if r.u is not None and not {"jump", "coasted"} & set(r.flags)]
        if len(ok) < 4:
            return
        src = self._ref_centres[ok].astype(np.float64)
        dst = np.array([[recs[i].u, recs[i].v] for i in ok])
        tol = self.pattern_tol_px
        if len(ok) >= 5:
            M, _ = cv2.findHomography(src, dst, cv2.RANSAC, tol)
            mapped = None if M is None else cv2.perspectiveTransform(src[:, None], M)[:, 0]
        else:
            A, _ = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=tol)
            mapped = None if A is None else src @ A[:, :2].T + A[:, 2]
        if mapped is None:
            return
        for i, d in zip(ok, np.hypot(*(dst - mapped).T), strict=True):
            if d > tol:
                recs[i].flags = recs[i].flags + ("pattern",)

    def step(self, image: np.ndarray, name: str) -> tuple[list[DotRecord], list[DotLostError]]:
        """Track every live dot in the next frame; a dot lost now is reported once and then
        stays lost (its records have ``u = v = None``)."""
        self.frame += 1
        H, W = image.shape[:2]
        recs, newly = [], []
        for j, tr in enumerate(self.trackers):
            if j in self.lost:
                recs.append(DotRecord(j, None, None, None, ("lost",)))
                continue
            try:
                win = tr.window(1.0, (W, H))
            except FeatureLostError:
                win = None
            try:
                recs.append(self._record(j, tr.track(image), win))
            except FeatureLostError as exc:
                err = DotLostError(j, self.frame, name, str(exc))
                self.lost[j] = str(err)
                newly.append(err)
                recs.append(DotRecord(j, None, None, None, ("lost",), win))
        if self.pattern == "rigid":
            self._pattern_flags(recs)
        return recs, newly


class CsvLog:
    """``frame,dot,u,v,area,flags`` (and ``x,y`` with a camera), one row per frame and dot,
    flushed per frame; flags joined by ``;``. The file is created with the first rows: a run
    that fails before any leaves no file."""

    def __init__(self, path: str, camera: bool = False) -> None:
        self.path, self.camera = path, camera
        self.f = self.w = None

    def write(self, frame: int, recs: Sequence[DotRecord]) -> None:
        if self.f is None:
            self.f = open(self.path, "w", newline="")
            self.w = csv.writer(self.f)
            self.w.writerow(["frame", "dot", "u", "v", "area", "flags"] + (["x", "y"] if self.camera else []))
        for r in recs:
            row = [frame, r.dot, "" if r.u is None else f"{r.u:.4f}", "" if r.v is None else f"{r.v:.4f}",
                   "" if r.area is None else f"{r.area:.2f}", ";".join(r.flags)]
            if self.camera:
                row += ["", ""] if r.xy is None else [f"{r.xy[0]:.7f}", f"{r.xy[1]:.7f}"]
            self.w.writerow(row)
        self.f.flush()

    def close(self) -> None:
        if self.f is not None:
            self.f.close()


class Overlay:
    """Frames with each dot drawn so that its centre can be judged: a thin hollow circle
    (the dot's equivalent radius + 2 px) and a 1-px cross at the sub-pixel centre in
    :data:`CENTRE_BGR`, the window as a thin dim rectangle, the number in a white box beside
    the circle, where it hides no dot and no other number, with a leader line to the circle;
    below the frame, one inset per dot, magnified :data:`INSET_PX` / side times, with the same
    circle and cross. Written to a video (``OUT.mp4``, ``.avi``, ...; MPEG-4 at ``fps``) or to
    a folder of PNGs
    (``OUT/frame_000000.png``...), through :class:`lvs.vision.overlay.FrameSink`."""

    INSET_PX = 96

    def __init__(self, path: str, fps: float = 25.0) -> None:
        video = _is_video(path)
        self.sink = FrameSink(video=path if video else None, frames_dir=None if video else path, fps=fps)

    @staticmethod
    def _mark(img: np.ndarray, u: float, v: float, r: float, scale: float = 1.0) -> None:
        s = 16  # 4 fractional bits: drawn at the sub-pixel centre
        cu, cv = u * scale, v * scale
        c = (int(round(cu * s)), int(round(cv * s)))
        cv2.circle(img, c, int(round(r * scale * s)), CENTRE_BGR, 1, cv2.LINE_AA, 4)
        arm = max(3.0, 0.5 * r * scale)
        for d in ((arm, 0.0), (0.0, arm)):
            a = (int(round((cu - d[0]) * s)), int(round((cv - d[1]) * s)))
            b = (int(round((cu + d[0]) * s)), int(round((cv + d[1]) * s)))
            cv2.line(img, a, b, CENTRE_BGR, 1, cv2.LINE_AA, 4)

    def write(self, image: np.ndarray, recs: Sequence[DotRecord]) -> None:
        img = np.asarray(image)
        bgr = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        src = bgr.copy()
        H, W = bgr.shape[:2]
        for r in recs:  # every window first and thin: no line crosses a centre drawn after
            if r.window is not None:
                u0, v0, w, h = r.window
                cv2.rectangle(bgr, (u0, v0), (u0 + w - 1, v0 + h - 1), (0, 140, 0), 1)
        radius = {}
        for r in recs:
            if r.u is not None:
                radius[r.dot] = float(np.sqrt(max(r.area or 0.0, 1.0) / np.pi)) + 2.0
                self._mark(bgr, r.u, r.v, radius[r.dot])
        placed: list[tuple[int, int, int, int]] = []  # label boxes (x0, y0, x1, y1)
        marks = [(r.u, r.v, radius[r.dot]) for r in recs if r.u is not None]
        for r in recs:  # labels last, offset from their circle with a leader line, where they hide
            if r.u is None:  # no dot's circle and no other label (the first free of 8 directions)
                continue
            rr = radius[r.dot]
            (tw, th), _ = cv2.getTextSize(str(r.dot), cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
            best = None
            for ang in (-45, -135, 45, 135, -90, 90, 0, 180):
                dx, dy = np.cos(np.radians(ang)), np.sin(np.radians(ang))
                a = (int(round(r.u + rr * dx)), int(round(r.v + rr * dy)))
                cx, cy = r.u + (rr + 10) * dx, r.v + (rr + 10) * dy  # the box's centre
                x = int(np.clip(round(cx - tw / 2), 1, W - tw - 2))
                y = int(np.clip(round(cy + th / 2), th + 2, H - 3))
                box = (x - 1, y - th - 2, x + tw + 1, y + 2)
                hit = any(box[0] - mr <= mu <= box[2] + mr and box[1] - mr <= mv <= box[3] + mr
                          for mu, mv, mr in marks) or any(
                    box[0] <= q[2] and q[0] <= box[2] and box[1] <= q[3] and q[1] <= box[3] for q in placed)
                if best is None or not hit:
                    best = (a, x, y, box)
                if not hit:
                    break
            a, x, y, box = best
            placed.append(box)
            cv2.line(bgr, a, (int(np.clip(a[0], box[0], box[2])), int(np.clip(a[1], box[1], box[3]))),
                     (255, 255, 255), 1, cv2.LINE_AA)
            cv2.rectangle(bgr, box[:2], box[2:], (255, 255, 255), -1)
            cv2.putText(bgr, str(r.dot), (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        n = self.INSET_PX
        per_row = max(1, W // (n + 4))
        rows = -(-len(recs) // per_row)
        strip = np.full((rows * (n + 4), W, 3), 255, np.uint8)
        for k, r in enumerate(recs):
            y0, x0 = (k // per_row) * (n + 4) + 2, (k % per_row) * (n + 4) + 2
            if r.u is None:
                cv2.putText(strip, f"{r.dot}: lost", (x0 + 4, y0 + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                            (0, 0, 0), 1, cv2.LINE_AA)
                continue
            side = int(np.clip(2 * round(1.6 * radius[r.dot]), 12, n))  # the crop, px
            mag = n / side
            cu0, cv0 = int(round(r.u)) - side // 2, int(round(r.v)) - side // 2
            crop = np.zeros((side, side, 3), np.uint8)
            ua, va, ub, vb = max(cu0, 0), max(cv0, 0), min(cu0 + side, W), min(cv0 + side, H)
            if ub > ua and vb > va:
                crop[va - cv0:vb - cv0, ua - cu0:ub - cu0] = src[va:vb, ua:ub]
            big = cv2.resize(crop, (n, n), interpolation=cv2.INTER_NEAREST)
            # pixel centres at integers: crop pixel i covers [i - 0.5, i + 0.5) -> big [i mag, (i + 1) mag)
            self._mark(big, (r.u - cu0 + 0.5) - 0.5 / mag, (r.v - cv0 + 0.5) - 0.5 / mag, radius[r.dot], mag)
            strip[y0:y0 + n, x0:x0 + n] = big
            cv2.putText(strip, f"{r.dot} x{mag:.0f}", (x0 + 3, y0 + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                        (255, 255, 255), 1, cv2.LINE_AA)
        self.sink.write(np.vstack([bgr, strip]))

    def close(self) -> None:
        self.sink.close()
