"""How the cameras are read each period: full frames, or supersampled windows around the markers.

A readout's ``capture(plant, tracker, min_sides, markers, clock)`` returns the keyword arguments
of :meth:`lvs.vision.stereo.StereoTracker.update`; :func:`read_rects` says what was read. Every
frame is checked against what the plant declares (:func:`checked_image`: size, dtype, channels)
and a window is used where the camera says it is (:attr:`lvs.plant.interface.Frame.origin`,
which may differ from the one asked for: a camera whose windows start on 8-px boundaries, a
window clipped at the border). Only the markers asked for are looked for (a recording without
a target captures nothing for it). The wall time inside ``plant.capture`` is added to
``clock["capture"]`` (the stage timing of any plant). This
module imports neither the tracker nor the smoother, so the command line reads its defaults
(:data:`SUPERSAMPLE`, :data:`WINDOW_FACTOR`) without loading them.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from lvs.plant.interface import HandEyePlant

if TYPE_CHECKING:
    from lvs.vision.stereo import StereoTracker

__all__ = ["Readout", "FullFrames", "Windows", "READOUTS", "read_rects", "WINDOW_FACTOR", "MIN_WINDOW_PX",
           "SUPERSAMPLE", "CaptureError", "checked_image", "timed_capture", "grey_to_rgb"]

#: Side of the tracker's windows in units of the blob's size, for recording and servoing: a
#: window's pixels do not depend on its size, so any window that holds the blob gives the
#: same features, and a smaller one renders in less time (docs/decisions.md).
WINDOW_FACTOR = 1.5

#: Smallest side of a tracking window [px] (that of :meth:`lvs.vision.blob.BlobTracker.window`).
MIN_WINDOW_PX = 24

#: The plant's window renderer draws at most this many samples a side (``k * w``, ``k * h``):
#: a window is cut to ``MAX_WINDOW_SAMPLES // k`` px a side about its centre.
MAX_WINDOW_SAMPLES = 4096

#: Default ``k`` of the supersampled windows, for recording and servoing: the smallest that
#: lets turning cameras meet the convergence test (docs/decisions.md).
SUPERSAMPLE = 4


class CaptureError(ValueError):
    """A camera returned an image that is not what its plant declares (one line, names the eye)."""


def checked_image(frame, side: str, size: tuple[int, int], window=None, channels: int = 3):
    """``frame.image`` and its origin, checked: an image (RGB (h, w, 3) or (h, w) for one
    channel, uint8 or float32), the full ``size`` (width, height) [px] without a window, within
    the image with one. One channel is returned as :func:`grey_to_rgb`'s pseudo-colour.

    Raises
    ------
    CaptureError
        With a line that names the eye and what is wrong.
    """
    img = frame.image
    if img is None:
        raise CaptureError(f"{side} camera: no image (a camera that reports marker centres declares "
                           "camera_capabilities images=False)")
    img = np.asarray(img)
    shape_ok = img.ndim == 3 and img.shape[2] == 3 if channels == 3 else img.ndim == 2
    if not shape_ok:
        raise CaptureError(f"{side} camera: image of shape {img.shape}; expected "
                           + ("(h, w, 3) RGB" if channels == 3 else "(h, w) grey"))
    if img.dtype not in (np.uint8, np.float32):
        raise CaptureError(f"{side} camera: image of dtype {img.dtype}; expected uint8 or float32")
    W, H = size
    u0, v0 = (int(frame.origin[0]), int(frame.origin[1]))
    h, w = img.shape[:2]
    if window is None and (u0, v0, w, h) != (0, 0, W, H):
        raise CaptureError(f"{side} camera: a {w}x{h} image at {(u0, v0)}; the plant declares "
                           f"image_size {W}x{H}")
    if u0 < 0 or v0 < 0 or u0 + w > W or v0 + h > H or w < 1 or h < 1:
        raise CaptureError(f"{side} camera: a {w}x{h} window at {(u0, v0)} outside its {W}x{H} image")
    return (grey_to_rgb(img) if channels == 1 else img), (u0, v0)


def grey_to_rgb(img: np.ndarray) -> np.ndarray:
    """One grey channel (h, w) -> the pseudo-colour image (h, w, 3) float32 the colour tracker
    reads grey-level markers in: ``(g, 255 - g, 0)`` (bright towards red, dark towards green)."""
    g = np.asarray(img, dtype=np.float32)
    out = np.zeros(g.shape + (3,), np.float32)
    out[..., 0], out[..., 1] = g, 255.0 - g
    return out


def timed_capture(plant: HandEyePlant, clock: dict | None, side: str, window=None, k: int = 1):
    """``plant.capture(side, window, k)``, its wall time added to ``clock["capture"]`` [s]."""
    t0 = time.perf_counter()
    frame = plant.capture(side) if window is None else plant.capture(side, window, k)
    if clock is not None:
        clock["capture"] = clock.get("capture", 0.0) + time.perf_counter() - t0
    return frame


class Readout(Protocol):
    """How the cameras are read each period (full frames or windows)."""

    name: str

    def capture(self, plant: HandEyePlant, tracker: StereoTracker,
                min_sides: Mapping[tuple[str, str], int] | None = None,
                markers: Sequence[str] = ("hand", "target"), clock: dict | None = None) -> dict:
        """Capture what the tracker needs for ``markers``; return keyword arguments of
        ``tracker.update``. ``min_sides``: smallest window side per (marker, eye) [px]
        (windows only); ``clock``: gets the capture time."""


@dataclass(frozen=True)
class FullFrames:
    """Read both whole images every period (TinyRenderer's all-or-nothing pixels)."""

    name: str = "full"

    def capture(self, plant: HandEyePlant, tracker: StereoTracker, min_sides=None,
                markers=("hand", "target"), clock=None) -> dict:
        size, ch = plant.image_size, getattr(tracker, "channels", 3)
        return {eye: checked_image(timed_capture(plant, clock, eye), eye, size, channels=ch)[0]
                for eye in ("left", "right")}


@dataclass(frozen=True)
class Windows:
    """Read only windows around the predicted markers, supersampled ``k x k``.

    The simulator renders each window through an off-axis sub-frustum of the same camera and
    box-filters it down to pixel size, so that its pixels integrate light like a real
    camera's (``k = 1``: the plain crop of the full frame). Windows of one eye that overlap
    (hand and target near convergence) are captured once, as their bounding box. Where
    the tracker has no track it asks for the whole image, captured once per eye as a window
    that covers it at ``k = 1``: drawn by the plant's window renderer like every other
    window (the simulator's compiled renderer draws it faster than TinyRenderer's full frame,
    with the same pixels but for silhouette edges).
    """

    k: int = SUPERSAMPLE
    name: str = "windows"

    def capture(self, plant: HandEyePlant, tracker: StereoTracker, min_sides=None,
                markers=("hand", "target"), clock=None) -> dict:
        size = W, H = plant.image_size
        ch = getattr(tracker, "channels", 3)
        full: dict[str, np.ndarray] = {}
        by_eye: dict[str, list] = {}
        windows: dict = {}
        min_sides = min_sides or {}
        for key, t in tracker.trackers.items():
            marker, eye = key
            if marker not in markers:
                continue
            rect = t.window(None, min_side=min_sides.get(key, MIN_WINDOW_PX))
            if not (rect[2] >= W and rect[3] >= H):
                rect = _capped(rect, MAX_WINDOW_SAMPLES // self.k, W, H)
            if rect[2] >= W and rect[3] >= H:  # no track: whole image, once per eye
                if eye not in full:
                    frame = timed_capture(plant, clock, eye, (0, 0, W, H), 1)
                    img, origin = checked_image(frame, eye, size, (0, 0, W, H), ch)
                    if origin == (0, 0) and img.shape[:2] == (H, W):
                        full[eye] = img
                    else:
                        for m in markers:
                            windows[(m, eye)] = (img, origin)
            else:
                by_eye.setdefault(eye, []).append((marker, rect))
        for eye, items in by_eye.items():
            for group in _overlapping(items, MAX_WINDOW_SAMPLES // self.k):
                if len(group) == 1:
                    u0, v0, w, h = group[0][1]
                else:  # their bounding box
                    u0, v0 = min(r[0] for _, r in group), min(r[1] for _, r in group)
                    w = max(r[0] + r[2] for _, r in group) - u0
                    h = max(r[1] + r[3] for _, r in group) - v0
                frame = timed_capture(plant, clock, eye, (u0, v0, w, h), self.k)
                img, origin = checked_image(frame, eye, size, (u0, v0, w, h), ch)
                for marker, _ in group:
                    windows[(marker, eye)] = (img, origin)
        return {"left": full.get("left"), "right": full.get("right"), "windows": windows}


def _capped(rect, side: int, W: int, H: int) -> tuple[int, int, int, int]:
    """``rect`` (u0, v0, w, h) cut to at most ``side`` px a side about its centre, inside the
    W x H image (the window renderer draws at most :data:`MAX_WINDOW_SAMPLES` a side)."""
    u0, v0, w, h = rect
    if w <= side and h <= side:
        return rect
    w2, h2 = min(w, side), min(h, side)
    u = int(min(max(round(u0 + (w - w2) / 2), 0), max(W - w2, 0)))
    v = int(min(max(round(v0 + (h - h2) / 2), 0), max(H - h2, 0)))
    return u, v, w2, h2


def _overlapping(items: list, side: int = MAX_WINDOW_SAMPLES) -> list[list]:
    """Group (marker, rect) pairs of one eye whose rectangles overlap (at most two here):
    overlapping windows are rendered once, as their bounding box (if it fits ``side``)."""
    if len(items) == 2:
        (_, a), (_, b) = items
        if a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]:
            bw = max(a[0] + a[2], b[0] + b[2]) - min(a[0], b[0])
            bh = max(a[1] + a[3], b[1] + b[3]) - min(a[1], b[1])
            if bw <= side and bh <= side:
                return [items]
    return [[it] for it in items]


#: read_rects's entry where the tracker got no image.
_NAN_RECT = (np.nan,) * 5

#: Command-line names of the readouts.
READOUTS = {"full": lambda k: FullFrames(), "windows": lambda k: Windows(k)}


def read_rects(images: dict, k: int, width: int, height: int) -> np.ndarray:
    """``(u0, v0, w, h, k)`` per [marker, eye] of what the tracker read, shape (2, 2, 5).

    ``images`` are a readout's ``capture`` result: a window entry wins over the eye's full
    frame (read at k = 1); NaN where the tracker got no image.
    """
    windows = images.get("windows") or {}
    rows = []
    for marker in ("hand", "target"):
        for eye in ("left", "right"):
            if (marker, eye) in windows:
                img, (u0, v0) = windows[(marker, eye)]
                rows.append((u0, v0, img.shape[1], img.shape[0], k))
            else:
                rows.append(_NAN_RECT if images.get(eye) is None else (0, 0, width, height, 1))
    return np.array(rows, dtype=float).reshape(2, 2, 5)
