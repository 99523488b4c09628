"""What the tracker saw, drawn: both eyes side by side with the tracker's state, and a sink
that writes the pictures as an MP4 (OpenCV's ``VideoWriter``, mp4v) or as PNG files.

One picture per control period (:func:`draw`), from an :class:`OverlayFrame`::

    +----------------------------------------------------------------+
    | frame, time, servoed error, marker states, the latest event    |  header
    +-------------------------------+--------------------------------+
    |  left image x scale           |  right image x scale           |  eyes
    |  window rectangles, marks     |                                |
    +---------------+---------------+----------------+---------------+
    | hand, left    | target, left  | hand, right    | target, right |  insets: the image
    +---------------+---------------+----------------+---------------+  each tracker read

Marks, in the images' pixel coordinates (u right, v down, pixel centres at integers):
the measurement is a filled disc of :data:`MEASURED_BGR` (pure magenta, which no scene
object has, so that a test can find it), the smoother's output a cyan cross, its
prediction a yellow ring, the ground truth a black x. A window's rectangle is coloured by
its marker's state (:data:`STATE_BGR`). Inset pixels are nearest-neighbour magnified copies
of the window the tracker read, its float values rounded to 0..255.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

__all__ = ["OverlayFrame", "draw", "FrameSink", "layout", "MEASURED_BGR", "STATE_BGR",
           "OverlayError"]

MEASURED_BGR = (255, 0, 255)
SMOOTH_BGR = (255, 255, 0)
PREDICTED_BGR = (0, 200, 255)
TRUTH_BGR = (0, 0, 0)
#: Window outline by marker state: measured, coasting, lost, ambiguous.
STATE_BGR = {"measured": (200, 90, 0), "coasting": (0, 140, 255), "lost": (0, 0, 230),
             "ambiguous": (160, 0, 160)}
EVENT_BGR = (0, 0, 200)
HEADER_PX, INSET_PX, EYE_MIN_PX = 44, 200, 480
_SHIFT = 4  # cv2 sub-pixel drawing: coordinates in 1/16 px
_MARKERS, _EYES = ("hand", "target"), ("left", "right")


class OverlayError(OSError):
    """The video or frame files cannot be written."""


@dataclass
class OverlayFrame:
    """Everything drawn for one period (pixel features ordered ``(u^L, u^R, v^L, v^R)``).

    Attributes
    ----------
    k : int; t : float [s]
    images : (left, right), each (H, W, 3) uint8 RGB: the whole view of each eye
    windows : dict (marker, eye) -> (image (h, w, 3) 0..255, (u0, v0), k)
        What each tracker read this period (a supersampled window, or the whole image).
    measured, smooth, predicted, truth : (2, 4) [px]; rows hand, target; NaN = none
    states : (str, str) hand and target: "measured", "coasting", "lost" or "ambiguous"
    error_px, error_true_px : float, the servoed image error, measured and true
    events : list of (t_s, text) that happened up to this period
    """

    k: int
    t: float
    images: tuple
    windows: dict
    measured: np.ndarray
    smooth: np.ndarray
    predicted: np.ndarray
    truth: np.ndarray
    states: tuple
    error_px: float = float("nan")
    error_true_px: float = float("nan")
    events: list = field(default_factory=list)


def layout(width: int, height: int) -> tuple[int, tuple[int, int]]:
    """Integer magnification of the eyes and the picture size (width, height) for images of
    ``width x height`` (each eye at least :data:`EYE_MIN_PX` wide; both sides even)."""
    scale = max(1, -(-EYE_MIN_PX // width))
    return scale, (2 * width * scale, HEADER_PX + height * scale + INSET_PX)


def _pt(u: float, v: float, scale: int, x0: int, y0: int) -> tuple[int, int]:
    """Image pixel (u, v) -> fixed-point point of the picture (pixel centres stay centres)."""
    f = 1 << _SHIFT
    return (int(round((x0 + (u + 0.5) * scale - 0.5) * f)), int(round((y0 + (v + 0.5) * scale - 0.5) * f)))


def _marks(img, fr: OverlayFrame, m: int, e: int, scale: int, x0: int, y0: int) -> None:
    """Prediction, truth, smoother output and measurement of marker m in eye e."""
    def at(a):
        u, v = a[m, e], a[m, 2 + e]
        return None if not (np.isfinite(u) and np.isfinite(v)) else _pt(u, v, scale, x0, y0)
    r = scale + 1
    if (p := at(fr.predicted)) is not None:
        cv2.circle(img, p, (r + 3) << _SHIFT, PREDICTED_BGR, 1, cv2.LINE_AA, _SHIFT)
    if (p := at(fr.truth)) is not None:
        d = (r + 2) << _SHIFT
        cv2.line(img, (p[0] - d, p[1] - d), (p[0] + d, p[1] + d), TRUTH_BGR, 1, cv2.LINE_AA, _SHIFT)
        cv2.line(img, (p[0] - d, p[1] + d), (p[0] + d, p[1] - d), TRUTH_BGR, 1, cv2.LINE_AA, _SHIFT)
    if (p := at(fr.smooth)) is not None:
        d = (r + 4) << _SHIFT
        cv2.line(img, (p[0] - d, p[1]), (p[0] + d, p[1]), SMOOTH_BGR, 1, cv2.LINE_AA, _SHIFT)
        cv2.line(img, (p[0], p[1] - d), (p[0], p[1] + d), SMOOTH_BGR, 1, cv2.LINE_AA, _SHIFT)
    if (p := at(fr.measured)) is not None:
        cv2.circle(img, p, r << _SHIFT, MEASURED_BGR, -1, cv2.LINE_AA, _SHIFT)


def _text(img, text: str, org: tuple[int, int], colour=(0, 0, 0), size: float = 0.45) -> None:
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, size, (255, 255, 255), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, size, colour, 1, cv2.LINE_AA)


def _inset(img, fr: OverlayFrame, m: int, e: int, box: tuple[int, int, int, int]) -> None:
    """The image the (marker m, eye e) tracker read, magnified into ``box`` (x, y, w, h)."""
    x, y, bw, bh = box
    cv2.rectangle(img, (x, y), (x + bw - 1, y + bh - 1), (210, 210, 210), 1)
    label = f"{_MARKERS[m]}, {_EYES[e]}"
    entry = fr.windows.get((_MARKERS[m], _EYES[e]))
    if entry is None:
        _text(img, f"{label}: no image read", (x + 6, y + 18), STATE_BGR["lost"])
        return
    win, (u0, v0), k = entry
    win = np.asarray(win)
    size = f"{win.shape[1]}x{win.shape[0]} px at k={k}"
    cap_w, cap_h = (bw - 8) // 3, (bh - 26) // 3  # magnified at least 3 times: crop a larger one
    if win.shape[1] > cap_w or win.shape[0] > cap_h:
        c = next((a[m, [e, 2 + e]] for a in (fr.smooth, fr.predicted, fr.measured)
                  if np.isfinite(a[m, [e, 2 + e]]).all()), (u0 + win.shape[1] / 2, v0 + win.shape[0] / 2))
        cu = int(np.clip(round(c[0] - u0 - cap_w / 2), 0, max(0, win.shape[1] - cap_w)))
        cv = int(np.clip(round(c[1] - v0 - cap_h / 2), 0, max(0, win.shape[0] - cap_h)))
        win, u0, v0 = win[cv:cv + cap_h, cu:cu + cap_w], u0 + cu, v0 + cv
        size += ", cropped"
    h, w = win.shape[:2]
    mag = max(1, min((bw - 8) // w, (bh - 26) // h))
    pix = np.clip(np.rint(np.asarray(win, dtype=np.float32)), 0, 255).astype(np.uint8)
    big = cv2.resize(np.ascontiguousarray(pix[..., ::-1]), (w * mag, h * mag),
                     interpolation=cv2.INTER_NEAREST)
    ox, oy = x + (bw - w * mag) // 2, y + 22
    _marks(big, fr, m, e, mag, -int(u0) * mag, -int(v0) * mag)  # clipped to the inset
    img[oy:oy + h * mag, ox:ox + w * mag] = big
    _text(img, f"{label}: {size}, x{mag}", (x + 6, y + 16),
          STATE_BGR.get(fr.states[m], (0, 0, 0)), 0.4)


def draw(fr: OverlayFrame) -> np.ndarray:
    """The picture of one period, BGR uint8 of :func:`layout`'s size."""
    H, W = fr.images[0].shape[:2]
    scale, (pw, ph) = layout(W, H)
    img = np.full((ph, pw, 3), 255, np.uint8)
    for e in range(2):
        x0 = e * W * scale
        eye = np.ascontiguousarray(np.asarray(fr.images[e])[..., :3][..., ::-1])
        img[HEADER_PX:HEADER_PX + H * scale, x0:x0 + W * scale] = cv2.resize(
            eye, (W * scale, H * scale), interpolation=cv2.INTER_NEAREST)
        for m in sorted(range(2), key=lambda i: fr.states[i] == "measured", reverse=True):
            entry = fr.windows.get((_MARKERS[m], _EYES[e]))  # a troubled marker's outline on top
            if entry is not None and entry[0].shape[:2] != (H, W):
                _, (u0, v0), _ = entry
                h, w = entry[0].shape[:2]
                cv2.rectangle(img, (x0 + int(u0) * scale, HEADER_PX + int(v0) * scale),
                              (x0 + int(u0 + w) * scale - 1, HEADER_PX + int(v0 + h) * scale - 1),
                              STATE_BGR.get(fr.states[m], (0, 0, 0)), 1)
            _marks(img, fr, m, e, scale, x0, HEADER_PX)
        _text(img, _EYES[e], (x0 + 6, HEADER_PX + 18))
        if e:
            cv2.line(img, (x0, HEADER_PX), (x0, HEADER_PX + H * scale), (0, 0, 0), 1)
    states = ", ".join(f"{n} {s}" for n, s in zip(_MARKERS, fr.states, strict=True))

    def px(x):
        return f"{x:.3g}" if np.isfinite(x) else "n/a"
    _text(img, f"frame {fr.k}  t = {fr.t:.3f} s  error {px(fr.error_px)} px (true "
          f"{px(fr.error_true_px)})  {states}", (6, 17), (0, 0, 0), 0.5)
    x = pw - 330  # the key of the marks
    for i, (label, colour) in enumerate((("measured", MEASURED_BGR), ("smoothed", SMOOTH_BGR),
                                         ("predicted", PREDICTED_BGR), ("truth", TRUTH_BGR))):
        cv2.circle(img, (x + 82 * i, 34), 4, colour, -1 if i == 0 else 2, cv2.LINE_AA)
        _text(img, label, (x + 82 * i + 8, 38), (0, 0, 0), 0.4)
    recent = [(t, w) for t, w in fr.events if t <= fr.t + 1e-9]
    if recent:
        t_e, what = recent[-1]
        fresh = fr.t - t_e < 1.0
        _text(img, f"{'NOW ' if fr.t - t_e < 1e-6 else ''}t = {t_e:.2f} s {what}", (6, 37),
              EVENT_BGR if fresh else (120, 120, 120), 0.45)
    bw = pw // 4
    for i, (e, m) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        _inset(img, fr, m, e, (i * bw, HEADER_PX + H * scale, bw, INSET_PX))
    return img


class FrameSink:
    """Write pictures as an MP4 (mp4v, ``fps`` frames a second) and/or numbered PNG files.

    Parameters
    ----------
    video : path, optional
        ``OUT.mp4``; its folder is created.
    frames_dir : path, optional
        Folder for ``frame_000000.png``, ... (created).
    fps : float
    """

    def __init__(self, video: str | os.PathLike | None = None,
                 frames_dir: str | os.PathLike | None = None, fps: float = 30.0) -> None:
        self.video, self.frames_dir, self.fps = video, frames_dir, fps
        self._writer = None
        self.written = 0
        if frames_dir is not None:
            Path(frames_dir).mkdir(parents=True, exist_ok=True)
        if video is not None:
            Path(video).parent.mkdir(parents=True, exist_ok=True)

    def write(self, picture: np.ndarray, k: int | None = None) -> None:
        """Append one BGR picture (every one the same size); ``k`` names its PNG."""
        if self.video is not None:
            if self._writer is None:
                h, w = picture.shape[:2]
                self._writer = cv2.VideoWriter(os.fspath(self.video), cv2.VideoWriter_fourcc(*"mp4v"),
                                               self.fps, (w, h))
                if not self._writer.isOpened():
                    raise OverlayError(f"{self.video}: OpenCV cannot write an mp4v video there")
            self._writer.write(picture)
        if self.frames_dir is not None:
            name = Path(self.frames_dir) / f"frame_{self.written if k is None else k:06d}.png"
            if not cv2.imwrite(os.fspath(name), picture):
                raise OverlayError(f"{name}: cannot write the PNG")
        self.written += 1

    def close(self) -> None:
        """Finish the video file (idempotent)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
