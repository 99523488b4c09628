"""The perception block shared by recording and servoing: readout, tracker, smoother.

``StereoPerception.step(plant)`` is one period's vision: capture what the tracker needs
(full frames or windows, :meth:`lvs.plant.interface.HandEyePlant.capture`), track hand and
target in both images, pass the raw features through the corruption given at
construction (noise and faults of a servo experiment), and smooth them. It lives here,
below ``servo``, because ``lvs record`` needs exactly the same eyes as ``lvs servo``: what
is logged for calibration is what the servo will see. :class:`PointPerception` is the
same block for a plant whose cameras report marker centres (no images, no tracker).

Ports of a perception block (:class:`Perception`): input the plant; output a
:class:`Percept`. What else it reads is given at construction: the corruption (noise and
faults) and the head state ``(alpha, head, E)`` for the ring's centre. Two commands from
whoever drives the plant: :meth:`expect_motion` (a new motion starts: velocities unknown,
windows sized for it) and :meth:`restart_lost` (the next measurement of a lost marker starts
a new track). When it reports ``hold`` (its estimates are inconsistent and the arm and
cameras must hold still) it holds its own smoothers too.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from lvs.plant.interface import HandEyePlant, capabilities_of
from lvs.runtime.readout import (
    MIN_WINDOW_PX,
    FullFrames,
    Readout,
    Windows,
    grey_to_rgb,
    read_rects,
    timed_capture,
)
from lvs.vision.segment import FeatureLostError
from lvs.vision.smoother import FeatureSmoother

if TYPE_CHECKING:
    from lvs.vision.stereo import StereoTracker

__all__ = ["Percept", "Perception", "StereoPerception", "PointPerception", "servo_smoother", "tracker_for",
           "readout_for",
           "TUNED_DT"]

#: A window holds the blob and this many standard deviations of the smoother's predicted
#: position on either side. While the velocity is unknown (the first frame of a track, the
#: start of a commanded motion, :meth:`StereoPerception.expect_motion`) that is a large window,
#: 30 px on either side at ``v0_sigma`` = 30 px/frame, so a hand that starts fast is still in
#: it; in steady state the margin stays inside the blob-sized window (docs/decisions.md).
WINDOW_SIGMAS = 1.0

#: (2, 4) features of no marker: what a period's outputs start from.
_NAN_FEATURES = np.full((2, 4), np.nan)


@dataclass
class Percept:
    """One period's output of :class:`StereoPerception`.

    Attributes
    ----------
    raw : ndarray, shape (2, 4)
        Rows hand, target; columns (u^L, u^R, v^L, v^R) [px] as tracked (after the
        corruption hook); NaN where lost or where the tracker flags the centre unreliable
        in either eye (a partly hidden blob measured by its plain centroid).
    smooth : ndarray, shape (2, 4)
        Smoothed features [px]; NaN for a marker that was never acquired or is lost.
    lost : str
        "" while both are tracked (or coasted); else the loss message.
    coasting : str
        Names of the markers whose output this period is a prediction (missed or rejected
        measurement), e.g. "hand"; "" when every tracked marker was measured.
    hold : str
        "" when hand and target estimates are consistent; else why not: one marker's track
        restarted on a lasting jump (a camera jerk moves every feature at once) while the
        other is still coasting on its old prediction, so their difference -- the servo
        error -- is meaningless until the coasting one is measured again.
    marker_state : ndarray, shape (2,), int
        Hand, target: 0 measured, 1 coasting, 2 lost or not acquired
        (:data:`lvs.runtime.log.MARKER_STATES`).
    blob_state : ndarray, shape (2, 2), int
        [marker, eye]: 0 found, 1 partial, 2 ambiguous, 3 not found
        (:data:`lvs.runtime.log.BLOB_STATES`).
    window_px : ndarray, shape (2, 2, 5)
        [marker, eye]: ``(u0, v0, w, h, k)`` of the image the tracker read; NaN if none.
    predicted : ndarray, shape (2, 4)
        The smoothers' prediction for this period, made before its measurement [px]; NaN
        without a track.
    images : dict, optional
        What the readout rendered (``tracker.update``'s keyword arguments): for an observer.
    """

    raw: np.ndarray
    smooth: np.ndarray
    lost: str
    coasting: str = ""
    hold: str = ""
    marker_state: np.ndarray = field(default_factory=lambda: np.full(2, -1))
    blob_state: np.ndarray = field(default_factory=lambda: np.full((2, 2), -1))
    window_px: np.ndarray = field(default_factory=lambda: np.full((2, 2, 5), np.nan))
    predicted: np.ndarray = field(default_factory=lambda: np.full((2, 4), np.nan))
    images: dict = field(default_factory=dict, repr=False)


#: The period the smoother's tuning was first stated in [s] (the paper's 30 Hz cameras).
TUNED_DT = 1.0 / 30.0


def servo_smoother(period_s: float = 1 / 30, width_px: int = 320) -> FeatureSmoother:
    """The smoother tuned for the loop's own features, in seconds and in image widths.

    ``period_s`` is the plant's period, ``width_px`` the image width: the features' motion in
    pixels scales with it, so every pixel figure below is per 320 px of width (at 4096 px,
    12.8 times as many; at 320 px and 1/30 s the numbers are those the smoother always had).
    Supersampled windows measure a marker to ~0.01-0.05 px (``sigma_z = 0.05``); the servo
    and the gaze accelerate the image features by up to a few px/frame^2 (2700 px/s^2: 3 px
    per frame^2 at 30 Hz) after starting from rest at up to ~20 px/frame (``v0`` = 900 px/s),
    so the filter lags by well under a frame. A one-frame jump well beyond the gate floor
    (2 px) is rejected and coasted over; two consecutive rejected measurements that agree
    restart the track on them (``reacquire = 2``), so a lasting jump never drags the estimate
    into a loss. It coasts through up to 1/3 s (10 frames at 30 Hz) without a measurement:
    the hand passing over the target ring is hidden by the ring's tube for a few frames in
    clean runs, and a short fault must still be bridged if it falls next to that
    (docs/decisions.md); a longer loss is declared lost. The measurement noise is estimated
    from the innovations over 1 s (:class:`FeatureSmoother`, ``noise_frames``): a camera's
    noise of up to a pixel widens ``R``, the gate and the windows with it, instead of
    being extrapolated by a filter that believes 0.05 px. It takes over from ``sigma_z``
    above 0.25 px: noise-free runs estimate at most 0.22 px (plain pixels, k = 1; 0.17 px
    under a camera turn), so they keep ``sigma_z`` (docs/decisions.md, issue 26).
    """
    s = width_px / 320
    return FeatureSmoother.per_second(period_s, sigma_z=0.05 * s, accel=2700.0 * s, v0=900.0 * s,
                                      gate_floor=2.0 * s, coast_s=1 / 3, noise_s=1.0,
                                      noise_threshold=0.25 * s, reacquire=2)


def tracker_for(camera, markers=None, window_factor: float = 3.0) -> StereoTracker:
    """The stereo tracker that looks for ``markers`` (:class:`lvs.model.markers.Markers`; default
    the simulator's): each marker's colour and shape, and the background when it is given.

    Grey-level markers (one bright, one dark: a monochrome camera) are tracked in the
    pseudo-colour image of :func:`lvs.runtime.readout.grey_to_rgb` (grey g -> (g, 255 - g, 0)):
    a bright marker is its red end, a dark one its green end; the tracker's ``channels`` is 1,
    which the readout converts for. Two bright (or two dark) markers cannot be told apart.
    """
    from lvs.vision.stereo import StereoTracker  # import cost: the tracker's numba kernels (0.2 s)

    if markers is None:
        return StereoTracker(camera, window_factor=window_factor)
    if markers.gray:
        if markers.hand.gray == markers.target.gray:
            raise ValueError(f"grey-level markers: hand and target are both {markers.hand.gray}; the "
                             "tracker tells them apart by brightness: make one bright, one dark")
        ends = {"bright": (255.0, 0.0, 0.0), "dark": (0.0, 255.0, 0.0)}
        bg = None if markers.background is None else grey_to_rgb(np.array([[markers.background[0]]]))[0, 0]
        tracker = StereoTracker(camera, hand=ends[markers.hand.gray], target=ends[markers.target.gray],
                                hand_shape=markers.hand.shape, target_shape=markers.target.shape,
                                background=bg, window_factor=window_factor, unmix=False)
        tracker.channels = 1
        return tracker
    return StereoTracker(camera, hand=markers.hand.color, target=markers.target.color,
                         hand_shape=markers.hand.shape, target_shape=markers.target.shape,
                         background=markers.background, window_factor=window_factor)


def readout_for(plant: HandEyePlant, readout: Readout, given: bool = False) -> Readout:
    """``readout`` as the plant's cameras can do it (:func:`lvs.plant.interface.capabilities_of`):
    full frames for a camera without windows, ``k = 1`` for one without supersampling.

    Raises
    ------
    ValueError
        ``given`` (``--render`` or ``--supersample`` on the command line) and the cameras cannot
        read that way: the option would do nothing.
    """
    caps = capabilities_of(plant)
    out = readout
    if not caps.windows:
        out = FullFrames()
    elif not caps.supersample and isinstance(readout, Windows) and readout.k != 1:
        out = Windows(1)
    if given and out != readout:
        asked = "--render windows" + (f" --supersample {readout.k}" if isinstance(readout, Windows) else "")
        why = ("have no windows: they read full frames" if not caps.windows
               else "do not supersample: they read plain pixels (k = 1)")
        raise ValueError(f"{asked}: the plant's cameras {why}; drop the option")
    return out


class Perception(Protocol):
    """The ports of a perception block, as :class:`lvs.servo.loop.ServoLoop` uses them.

    Attributes
    ----------
    time_s : dict of str to float
        Wall time spent so far per stage (``readout``, ``track``, ``smooth``) [s].
    """

    time_s: dict[str, float]

    def step(self, plant: HandEyePlant) -> Percept:
        """Perceive one period."""

    def expect_motion(self) -> None:
        """Command: a new motion starts now; the features' velocities are unknown again."""

    def restart_lost(self) -> None:
        """Command: the next measurement of a lost marker starts a new track."""


#: ``corrupt(k, raw) -> raw`` on the raw (2, 4) features of period ``k``: noise and faults.
Corruption = Callable[[int, np.ndarray], np.ndarray]


class StereoPerception:
    """Readout, stereo tracker and one smoother per marker, one :meth:`step` per period.

    Parameters
    ----------
    readout : FullFrames or Windows
    tracker : lvs.vision.stereo.StereoTracker
    smoothers : pair of lvs.vision.smoother.FeatureSmoother, optional
        Hand and target; default :func:`servo_smoother` each, for ``period_s`` and the
        tracker camera's width.
    markers : sequence of str
        Markers whose loss counts (``("hand",)`` when recording without a target).
    corrupt : callable, optional
        ``corrupt(k, raw) -> raw``: noise and faults applied to the raw (2, 4) features
        (e.g. :class:`lvs.runtime.faults.FeatureCorruption`); default none.
    head_state : callable, optional
        ``() -> (alpha, head, E)`` or None, read every period: the measured camera angles,
        baseline centre and half baseline that refine the ring's centre
        (:class:`lvs.vision.stereo.StereoTracker`); default none (line of sight).
    period_s : float
        The plant's period [s], which the default smoothers are tuned in (default 1/30).
    """

    def __init__(self, readout: Readout, tracker: StereoTracker,
                 smoothers: Sequence[FeatureSmoother] | None = None,
                 markers: Sequence[str] = ("hand", "target"),
                 corrupt: Corruption | None = None,
                 head_state: Callable[[], tuple | None] | None = None,
                 period_s: float = TUNED_DT) -> None:
        self.readout, self.tracker, self.head_state = readout, tracker, head_state
        self.smoothers = (list(smoothers) if smoothers is not None
                          else [servo_smoother(period_s, tracker.camera.width) for _ in range(2)])
        self.markers = tuple(markers)
        self._corrupt = corrupt
        self.k = 0
        self._restarts = [sm.reacquired for sm in self.smoothers]
        self.time_s = {"readout": 0.0, "track": 0.0, "smooth": 0.0, "capture": 0.0}
        self._restart_k: list[int | None] = [None, None]

    def restart_lost(self) -> None:
        """Reset the smoother of every marker whose track is lost, so that its next
        measurement starts a new track (the loop's ``resume_on_reappear``)."""
        for sm in self.smoothers:
            if sm.lost:
                sm.reset()

    def step(self, plant: HandEyePlant) -> Percept:
        """Perceive one period.

        Adds the wall time of its three stages to :attr:`time_s` (``readout``, the rendering
        included; ``track``; ``smooth``: the corruption, the smoothing and the smoothers'
        prediction, made first because the windows are sized by it) [s].
        """
        head_state = self.head_state() if self.head_state else None  # the encoders, before the capture
        t0 = time.perf_counter()
        for sm in self.smoothers:
            sm.predict()
        t1 = time.perf_counter()
        frames = self.readout.capture(plant, self.tracker, self._window_sides(), self.markers, self.time_s)
        t2 = time.perf_counter()
        feats = self.tracker.update(**frames, head_state=head_state)
        t3 = time.perf_counter()
        self.time_s["readout"] += t2 - t1
        self.time_s["track"] += t3 - t2
        self.time_s["smooth"] += t1 - t0
        raw = feats.I_px.copy()
        if not feats.reliable.all():  # a centre the tracker flags unreliable (a partly
            raw[~feats.reliable.all(axis=1)] = np.nan  # hidden blob's plain centroid): none
        blob_state = [3, 3, 3, 3]  # [marker, eye], flattened
        for (marker, eye), b in feats.blobs.items():
            if b is not None:
                blob_state[2 * (marker == "target") + (eye == "right")] = 2 if b.ambiguous else int(b.partial)
        self._errors = feats.errors
        return self._smooth(raw, time.perf_counter(), blob_state=np.array(blob_state).reshape(2, 2),
                            window_px=read_rects(frames, getattr(self.readout, "k", 1), *plant.image_size),
                            images=frames)

    def _why(self, name: str) -> str:
        """Why ``name`` has no first measurement: the tracker's own reasons, naming the eye."""
        errors = getattr(self, "_errors", {})
        why = [f"{eye} eye: {errors[(name, eye)]}" for eye in ("left", "right") if (name, eye) in errors]
        if not why:
            return "smoother: no measurement to start the track from"
        text = "; ".join(why)
        t = getattr(self.tracker, "trackers", {}).get((name, "left"))
        if t is None or getattr(self.tracker, "channels", 3) == 1:
            return text
        colour = str(tuple(int(round(c)) for c in t.color))
        sought = "" if colour in text else f"looking for a {t.shape} of colour {colour}; "
        return f"{text} ({sought}if the plant's markers look otherwise, say how with --markers FILE.json)"

    def _window_sides(self) -> dict[tuple[str, str], int]:
        """Smallest window side per (marker, eye) [px]: the blob plus :data:`WINDOW_SIGMAS`
        standard deviations of the smoother's predicted position (the prior ``P^-`` of
        :meth:`FeatureSmoother.predict`, made before) on either side."""
        sides = {}
        for name, sm in zip(("hand", "target"), self.smoothers, strict=True):
            if not sm.initialised or sm.lost:
                continue
            var = sm.position_variance()  # (uL, uR, vL, vR) [px^2]
            for e, eye in enumerate(("left", "right")):
                last = self.tracker.trackers[(name, eye)].last
                if last is None:
                    continue
                sigma = math.sqrt(max(var[e], var[2 + e]))
                blob = max(last.bbox[2], last.bbox[3])
                sides[(name, eye)] = max(MIN_WINDOW_PX, math.ceil(blob + 2 * WINDOW_SIGMAS * sigma))
        return sides

    def expect_motion(self) -> None:
        """Command: the arm or the cameras start a new motion now (e.g. from rest), so the
        features' velocities are unknown again: their uncertainty goes back to the
        smoothers' initial ``v0_sigma`` and the next windows are sized for it."""
        for sm in self.smoothers:
            if sm.initialised and not sm.lost:
                sm.forget_velocity()

    def _smooth(self, raw: np.ndarray, t_start: float, **outputs) -> Percept:
        """Corrupt and smooth the raw (2, 4) features of this period; ``outputs``: the
        percept's other fields."""
        if self._corrupt is not None:
            raw = self._corrupt(self.k, raw)
        self.k += 1
        smooth = _NAN_FEATURES.copy()
        predicted = _NAN_FEATURES.copy()
        lost = ""
        rows = raw.tolist()
        for i, (name, sm) in enumerate(zip(("hand", "target"), self.smoothers, strict=True)):
            if name not in self.markers:
                continue
            if sm.initialised and not sm.lost:
                predicted[i] = sm.predict_next()
            z = raw[i] if all(map(math.isfinite, rows[i])) else None
            started = sm.initialised
            try:
                smooth[i] = sm.update(z)
            except FeatureLostError as exc:
                lost = lost or f"{name}: {self._why(name) if not started else exc}"
            if sm.reacquired != self._restarts[i]:
                self._restarts[i], self._restart_k[i] = sm.reacquired, self.k
        states = [2 if not sm.initialised or sm.lost else int(sm.coasting) for sm in self.smoothers]
        coasting = " and ".join(name for name, state in zip(("hand", "target"), states, strict=True)
                                if state == 1 and name in self.markers)
        state = np.array(states)
        hold = self._hold_reason()
        if hold:  # the arm and cameras hold still until it clears
            self._hold()
        self.time_s["smooth"] += time.perf_counter() - t_start
        return Percept(raw, smooth, lost, coasting, hold, state, predicted=predicted, **outputs)

    def _hold(self) -> None:
        """The arm and cameras hold still while the estimates are inconsistent (``hold``), so
        every feature stands still in the images from now on and the smoothers coast without
        velocity (:meth:`FeatureSmoother.hold`)."""
        for sm in self.smoothers:
            if sm.initialised and not sm.lost:
                sm.hold()

    def _hold_reason(self) -> str:
        """Non-empty while one track restarted on a jump after the other began coasting."""
        names = ("hand", "target")
        for i, j in ((0, 1), (1, 0)):
            other = self.smoothers[j]
            if names[j] not in self.markers or self._restart_k[i] is None or not other.coasting:
                continue
            coasting_since = self.k - other.missed + 1
            if self._restart_k[i] >= coasting_since:
                return (f"{names[i]} track restarted on a jump while {names[j]} is coasting: "
                        "holding still until it is measured again")
        return ""


class PointPerception:
    """Perception for a plant whose cameras report the marker centres (:attr:`Frame.points`).

    No images, no tracker and no smoother: the raw features are the reported centres,
    corrupted as given, and also the output; a marker not reported (NaN) is lost at once.
    Same ports as :class:`StereoPerception`.

    Parameters
    ----------
    corrupt : callable, optional
        ``corrupt(k, raw) -> raw`` (noise, faults).
    markers : sequence of str
    """

    def __init__(self, corrupt: Corruption | None = None,
                 markers: Sequence[str] = ("hand", "target")) -> None:
        self._corrupt, self.markers = corrupt, tuple(markers)
        self.k = 0
        self.time_s = {"readout": 0.0, "track": 0.0, "smooth": 0.0, "capture": 0.0}

    def step(self, plant: HandEyePlant) -> Percept:
        """The reported centres of this period as (2, 4) raw = smoothed features; of a batched
        plant (``plant.batch`` = B, each centre (B,)), (B, 2, 4) and ``lost`` a (B,) text array."""
        t0 = time.perf_counter()
        frames = [timed_capture(plant, self.time_s, side).points for side in ("left", "right")]
        batch = getattr(plant, "batch", None)
        shape = () if batch is None else (batch,)
        raw = np.full(shape + (2, 4), np.nan)
        for m, name in enumerate(("hand", "target")):
            for e, pts in enumerate(frames):
                if pts is not None and name in pts:
                    raw[..., m, e], raw[..., m, 2 + e] = pts[name]
        if self._corrupt is not None:
            raw = self._corrupt(self.k, raw)
        self.k += 1
        self.time_s["readout"] += time.perf_counter() - t0
        if batch is not None:
            return Percept(raw, raw.copy(), self._lost_rows(raw))
        lost = " and ".join(f"{name}: not seen" for m, name in enumerate(("hand", "target"))
                            if name in self.markers and not np.isfinite(raw[m]).all())
        return Percept(raw, raw.copy(), lost)

    def _lost_rows(self, raw: np.ndarray) -> np.ndarray:
        """Per episode of a batch, the text of :meth:`step`'s ``lost``, (B,)."""
        lost = np.full(len(raw), "", dtype=object)
        for m, name in enumerate(("hand", "target")):
            gone = ~np.isfinite(raw[:, m]).all(-1) if name in self.markers else np.zeros(len(raw), bool)
            if gone.any():
                lost[gone] = [f"{x} and {name}: not seen" if x else f"{name}: not seen" for x in lost[gone]]
        return lost

    def expect_motion(self) -> None:
        """Nothing to expect: the centres are reported wherever they are."""

    def restart_lost(self) -> None:
        """Nothing to restart."""
