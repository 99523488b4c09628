"""Dots tracked through image sequences and videos, and what ``lvs track`` writes of them.

Inputs (:func:`expand_inputs`, :func:`read_frames`): image files, globs (``'img/*.png'``), a
ViSP-style printf pattern (``image.%04d.png``: every existing number, in order, from the
first), or video files (``.mp4 .avi .mov .mkv .webm .mpg``, read by OpenCV's
``VideoCapture``).

Trackers, one per dot and alike to the loop (:class:`SequenceTracker`): grey-level dots
(:class:`lvs.vision.dot.DotTracker`, bounds learned at init) or coloured markers
(:class:`ColourDotTracker`, a :class:`lvs.vision.blob.BlobTracker` started at a pixel). Dots are
numbered from 0 in the order given (``--init``) or found (``--search``, raster order).

Outputs, each written frame by frame so that an interrupted run keeps what it tracked:
:class:`CsvLog` (``frame,dot,u,v,area,flags``, empty ``u, v`` for a lost dot; with a camera
also ``x,y``, normalised), and :class:`Overlay` (each frame with each dot's centre as a red
disc, its search window in green and its number; a video or a folder of PNGs).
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
from lvs.vision.dot import DotParameters, DotTracker, find_dots
from lvs.vision.overlay import FrameSink

__all__ = ["VIDEO_EXTENSIONS", "expand_inputs", "read_frames", "ColourDotTracker", "DotRecord",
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
    """

    def __init__(self, init: Sequence[Sequence[float]] = (), search: bool = False,
                 area: Sequence[int] | None = None, color: str | Sequence[float] | None = None,
                 params: DotParameters | None = None, camera: CameraParameters | None = None) -> None:
        if bool(init) == bool(search):
            raise ValueError("give either init points or search")
        if search and color is not None:
            raise ValueError("--search finds grey-level dots: use it with --gray, or give the "
                             "coloured markers' positions with --init U,V")
        self.init_points = [tuple(float(x) for x in p) for p in init]
        self.search, self.area, self.color, self.camera = search, area, color, camera
        self.params = params if params is not None else DotParameters()
        self.trackers: list = []
        self.lost: dict[int, str] = {}
        self.frame = -1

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
            dots = find_dots(image, self.area, self.params)
            if not dots:
                raise FeatureLostError(f"{name}: --search found no dot")
            self.trackers = []
            for d in dots:
                tr = DotTracker(self.params)
                tr.init(image, (round(d.u), round(d.v)))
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
        return [self._record(j, d, None) for j, d in enumerate(firsts)]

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
        return recs, newly


class CsvLog:
    """``frame,dot,u,v,area,flags`` (and ``x,y`` with a camera), one row per frame and dot,
    flushed per frame; flags joined by ``|``."""

    def __init__(self, path: str, camera: bool = False) -> None:
        self.f = open(path, "w", newline="")
        self.w = csv.writer(self.f)
        self.camera = camera
        self.w.writerow(["frame", "dot", "u", "v", "area", "flags"] + (["x", "y"] if camera else []))

    def write(self, frame: int, recs: Sequence[DotRecord]) -> None:
        for r in recs:
            row = [frame, r.dot, "" if r.u is None else f"{r.u:.4f}", "" if r.v is None else f"{r.v:.4f}",
                   "" if r.area is None else f"{r.area:.2f}", "|".join(r.flags)]
            if self.camera:
                row += ["", ""] if r.xy is None else [f"{r.xy[0]:.7f}", f"{r.xy[1]:.7f}"]
            self.w.writerow(row)
        self.f.flush()

    def close(self) -> None:
        self.f.close()


class Overlay:
    """Frames with each dot drawn: centre (a red disc of radius 3.5 px at the sub-pixel
    centre, :data:`CENTRE_BGR`, in a black ring), window (green rectangle) and number
    (yellow); written to a
    video (``OUT.mp4``, ``.avi``, ...; MPEG-4 at ``fps``) or to a folder of PNGs
    (``OUT/frame_000000.png``...), through :class:`lvs.vision.overlay.FrameSink`."""

    def __init__(self, path: str, fps: float = 25.0) -> None:
        video = _is_video(path)
        self.sink = FrameSink(video=path if video else None, frames_dir=None if video else path, fps=fps)

    def write(self, image: np.ndarray, recs: Sequence[DotRecord]) -> None:
        img = np.asarray(image)
        bgr = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        for r in recs:  # every window first: no line crosses a centre drawn after
            if r.window is not None:
                u0, v0, w, h = r.window
                cv2.rectangle(bgr, (u0, v0), (u0 + w - 1, v0 + h - 1), (0, 255, 0), 1)
        for r in recs:
            if r.u is None:
                continue
            s = 16  # 4 fractional bits: the disc is drawn at the sub-pixel centre
            centre = (int(round(r.u * s)), int(round(r.v * s)))
            cv2.circle(bgr, centre, int(5.5 * s), (0, 0, 0), -1, cv2.LINE_AA, 4)  # a plain surround
            cv2.circle(bgr, centre, int(3.5 * s), CENTRE_BGR, -1, cv2.LINE_AA, 4)
            cv2.putText(bgr, str(r.dot), (int(r.u) + 9, int(r.v) - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        (0, 255, 255), 1, cv2.LINE_AA)
        self.sink.write(bgr)

    def close(self) -> None:
        self.sink.close()
