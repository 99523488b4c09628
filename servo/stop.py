"""The stop rules of :class:`lvs.servo.loop.ServoLoop`: one small block, one verdict per period.

Inputs per period: the percept (lost, coasting, hold; its smoothed features give the
measured image error, :func:`image_error_px`) and the task's result (validity, flags).
Output: a :class:`Verdict`, the stop reason (``""`` while the run goes on) and whether the
arm and cameras hold still or coast on the last command. The reasons, in the order they are tested:

``feature_lost``  a marker lost beyond what the smoother coasts (or never measured again
                  while the loop waits for it, ``resume_on_reappear``);
``joint_limit``   the task's guard clipped a joint at its limit;
``diverged``      the error exceeds both ``diverge_px`` and 3x its first value;
``converged``     the :class:`Convergence` criterion holds (default :class:`SettledError`);
``timeout``       the last period came (decided by the loop's clock).

Convergence is an object (``update(err, percept) -> bool``, ``reset()``) so that another
criterion replaces it without touching the rules: :class:`MeanBelow` (a threshold on the
smoothed error, for exact features) or :class:`SettledError` (the loop's default, robust to
feature noise).

Why a settled-error test. The servo drives the hand-target image difference
``d = I_hand - I_target`` to zero in the coordinates of :func:`servo_error` (per eye ``du``,
and unless planar the mean ``dv``). A fixed threshold on one frame's smoothed error (0.02 px)
is met by clean supersampled features but never under feature noise of 0.05-0.5 px (the
smoother, tuned for fast manoeuvres, passes most of that noise), although the hand is then
within a millimetre of the target most of the time. :class:`SettledError` asks instead
whether the error *has settled within what the features resolve*: over the last ``frames``
periods, for every coordinate ``c``::

    |mean_k d_smooth_c|  <  tol_px + z * sigma_c / sqrt(frames)        (the settled mean)
    |d_smooth_c[now]|    <  tol_px + z * sigma_c                       (this frame)
    sigma_c = std_k(d_raw_c[k] - d_raw_c[k-1]) / sqrt(2)

``sigma_c`` is the scatter of the measured (raw) difference, estimated from its first
differences so that the servo's own slow motion (a trend) does not count as noise; divided
by ``sqrt(frames)`` it is the standard error of the window's mean. Without noise ``sigma_c``
is the tracker's ~0.01 px jitter and the test is the old 0.02 px test held over the window;
with noise it widens by exactly as much as the window's mean is uncertain.

How the test and its window were chosen (``benchmarks/convergence.py`` replays each test on
the logged features of noisy episodes): docs/decisions.md.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = ["STOP_REASONS", "TOL_PX", "SETTLE_FRAMES", "image_error_px", "servo_error", "Convergence",
           "MeanBelow", "SettledError", "Verdict", "StopRules"]

_SQRT2 = math.sqrt(2.0)

STOP_REASONS = ("converged", "timeout", "feature_lost", "diverged", "joint_limit")

#: Default threshold of the settled error without noise [px] and window [periods] (2 s at 30 Hz).
TOL_PX, SETTLE_FRAMES = 0.02, 60


def image_error_px(I_px: np.ndarray, planar: bool = False) -> float:
    """Hand-target image error in the coordinates the servo drives to zero [px].

    ``max(|du^L|, |du^R|)`` and, unless planar, ``|(dv^L + dv^R)/2|``, with ``d = I_hand -
    I_target``: the pixel counterparts of gamma, theta and delta of eq (8). The vertical
    disparity ``dv^L - dv^R`` is not servoed by any 3-DOF law, and in the planar case (arm
    in its level plane, the paper's experiments) neither is the tilt row.

    Parameters
    ----------
    I_px : ndarray, shape (..., 2, 4)
        Rows hand and target, columns (u^L, u^R, v^L, v^R). NaN in a servoed coordinate, NaN
        out (planar: the v columns are not read).
    planar : bool

    Returns
    -------
    float, or ndarray of shape ``I_px.shape[:-2]`` for stacked periods (the same values).
    """
    if type(I_px) is np.ndarray and I_px.shape == (2, 4):  # one period's: by numbers
        e = [abs(x) for x in _differences(*I_px.tolist(), planar)]
        return math.nan if any(map(math.isnan, e)) else float(max(e))
    I_px = np.asarray(I_px, dtype=float)  # the same rule on arrays
    e = np.abs(_error_rows(I_px[..., 0, :], I_px[..., 1, :], planar))
    return np.max(e, axis=-1) if e.ndim > 1 else float(e.max())


class Convergence(Protocol):
    """A convergence criterion fed one measured image error per servoing period."""

    def reset(self) -> None:
        """Forget the errors seen so far."""

    def update(self, err_px: float, percept=None) -> bool:
        """Add this period's error [px] (and its percept: raw and smoothed features); True
        when the run has converged."""


@dataclass
class MeanBelow:
    """Converged when the error is below ``tol_px`` in this period and on average over the
    last ``hold_frames`` periods (the current one too). With the cameras turning the
    tracker's error swings by ~+-0.015 px as the markers cross the pixel grid, so that
    requiring every one of 10 frames below 0.02 px would be a coin flip."""

    tol_px: float = 0.02
    hold_frames: int = 10
    _recent: deque = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._recent = deque(maxlen=self.hold_frames)

    def reset(self, batch: int | None = None) -> None:
        """Forget the errors; ``batch``: B episodes, each its own window."""
        self._recent.clear()
        if batch is not None:  # each row's errors twice (columns i and i + hold): the window in
            n = self.hold_frames  # time order is one slice, summed as np.mean sums the deque
            self._buf, self._n = np.zeros((batch, 2 * n)), np.zeros(batch, dtype=int)

    def keep(self, rows) -> None:
        """Keep only the episodes ``rows`` of a batch."""
        self._buf, self._n = self._buf[rows], self._n[rows]

    def update(self, err_px: float, percept=None) -> bool:
        self._recent.append(err_px)
        return (len(self._recent) == self.hold_frames and float(np.mean(self._recent)) < self.tol_px
                and err_px < self.tol_px)

    def update_rows(self, err_px: np.ndarray, rows: np.ndarray, percept=None) -> np.ndarray:
        """:meth:`update` of the batch's episodes ``rows`` ((B,) bool) with their errors (B,);
        (B,) bool, False for the other rows (whose windows do not move)."""
        n, idx = self.hold_frames, np.flatnonzero(rows)
        i = self._n[idx] % n
        self._buf[idx, i] = self._buf[idx, i + n] = err_px[idx]
        self._n[idx] += 1
        full = idx[self._n[idx] >= n]
        out = np.zeros(len(rows), dtype=bool)
        if len(full):
            first = self._n[full] % n
            window = self._buf[full[:, None], first[:, None] + np.arange(n)]
            out[full] = (window.mean(axis=1) < self.tol_px) & (err_px[full] < self.tol_px)
        return out


def servo_error(I_px: np.ndarray, planar: bool = True) -> np.ndarray:
    """Signed hand-target image differences the servo drives to zero [px].

    Parameters
    ----------
    I_px : ndarray, shape (2, 4)
        Rows hand and target, columns (u^L, u^R, v^L, v^R).
    planar : bool
        Only ``(du^L, du^R)``; else also ``(dv^L + dv^R) / 2``.

    Returns
    -------
    ndarray, shape (2,) or (3,): NaN where a feature is NaN. ``max(abs(.))`` of it is
    :func:`image_error_px`.
    """
    return np.array(_differences(*np.asarray(I_px, dtype=float).tolist(), planar))


def _error_rows(hand: np.ndarray, target: np.ndarray, planar: bool) -> np.ndarray:
    """:func:`servo_error` of stacked periods or episodes, features last: ``hand`` and
    ``target`` (..., 4) -> (..., 2) or (..., 3), by the operations of :func:`_differences`."""
    d = hand - target
    if planar:
        return d[..., :2]
    return np.concatenate([d[..., :2], 0.5 * (d[..., 2:3] + d[..., 3:4])], axis=-1)


def _differences(hand, target, planar: bool) -> list:
    """:func:`servo_error` of one pair of feature rows, by numbers (a period of the single
    loop): ``du^L, du^R`` and unless planar ``(dv^L + dv^R) / 2``, ``d = hand - target``;
    :func:`_error_rows` is the same rule on arrays, by the same operations."""
    d = [hand[0] - target[0], hand[1] - target[1]]
    return d if planar else [*d, 0.5 * ((hand[2] - target[2]) + (hand[3] - target[3]))]


class SettledError:
    """Convergence test on a window of the servo error (see the module docstring).

    Parameters
    ----------
    tol_px : float
        Threshold on the settled error without noise [px].
    frames : int
        Window length [periods] (60 = 2 s at 30 Hz; docs/decisions.md).
    z : float
        Standard errors of allowance for the noise.
    planar : bool
        As in :func:`servo_error`.

    Attributes
    ----------
    tolerance_px : float
        The largest per-coordinate threshold of the mean in the last full window [px]
        (NaN before the window is full).
    settled_px : float
        ``max_c |mean d_smooth_c|`` of the last full window [px].
    frame_tolerance_px : float
        The largest per-coordinate threshold of one frame, ``tol_px + z sigma_c`` [px].
    """

    def __init__(self, tol_px: float = TOL_PX, frames: int = SETTLE_FRAMES, z: float = 3.0,
                 planar: bool = True) -> None:
        if frames < 3:
            raise ValueError(f"SettledError: frames={frames}; needs at least 3")
        self.tol_px, self.frames, self.z, self.planar = float(tol_px), int(frames), float(z), planar
        self.reset()

    def reset(self, batch: int | None = None) -> None:
        """Forget the window (after a restart, a resumption); ``batch``: :meth:`reset_batch`."""
        if batch is not None:
            return self.reset_batch(batch)
        # the errors of the last ``frames`` periods, raw and smoothed, each kept twice (rows i
        # and i + frames): the window in time order is always one contiguous slice
        width = 2 if self.planar else 3
        self._raw = np.zeros((2 * self.frames, width))
        self._smooth = np.zeros((2 * self.frames, width))
        self._n = 0  # periods added
        self.tolerance_px = self.settled_px = self.frame_tolerance_px = float("nan")

    def reset_batch(self, batch: int) -> None:
        """Forget the windows of a batch of ``batch`` episodes (:meth:`update_rows`); the
        attributes become (B,) arrays."""
        width, n = (2 if self.planar else 3), self.frames
        # time first, (2 frames, B, width): a window is one block whose sums over time run row
        # after row, as the single window's (frames, width) sums do
        self._braw, self._bsmooth = np.zeros((2 * n, batch, width)), np.zeros((2 * n, batch, width))
        self._bn = np.zeros(batch, dtype=int)
        self.tolerance_px, self.settled_px, self.frame_tolerance_px = (np.full(batch, np.nan)
                                                                      for _ in range(3))

    def keep(self, rows) -> None:
        """Keep only the episodes ``rows`` of a batch."""
        # np.take keeps the rings in C order: ``a[:, rows]`` puts time in the middle of memory,
        # where the window's sums over time run 5x slower (and it copies 8x slower)
        ids = np.flatnonzero(rows) if np.asarray(rows).dtype == bool else rows
        self._braw, self._bsmooth = (np.take(a, ids, axis=1) for a in (self._braw, self._bsmooth))
        self._bn = self._bn[rows]
        self.tolerance_px, self.settled_px, self.frame_tolerance_px = (
            a[rows] for a in (self.tolerance_px, self.settled_px, self.frame_tolerance_px))

    def update_rows(self, err_px: np.ndarray, rows: np.ndarray, percept) -> np.ndarray:
        """:meth:`update` of a batch's episodes ``rows`` ((B,) bool), ``percept.raw`` and
        ``.smooth`` (B, 2, 4): row by row the same numbers; (B,) bool, False off ``rows``."""
        n, idx = self.frames, np.flatnonzero(rows)
        out = np.zeros(len(rows), dtype=bool)
        if not len(idx):
            return out
        i = self._bn[idx] % n
        raw, smooth = percept.raw[idx], percept.smooth[idx]
        r = _error_rows(raw[:, 0], raw[:, 1], self.planar)
        sm = _error_rows(smooth[:, 0], smooth[:, 1], self.planar)
        self._braw[i, idx] = self._braw[i + n, idx] = r
        self._bsmooth[i, idx] = self._bsmooth[i + n, idx] = sm
        self._bn[idx] += 1
        full = idx[self._bn[idx] >= n]
        if not len(full):
            return out
        first = self._bn[full] % n
        if len(full) == len(rows) and (first == first[0]).all():  # in step: one block
            f0 = int(first[0])
            s, r = self._bsmooth[f0:f0 + n], self._braw[f0:f0 + n]
        else:  # each row's window, time first and contiguous
            t = first[None, :] + np.arange(n)[:, None]
            s = np.ascontiguousarray(self._bsmooth[t, full[None, :]])
            r = np.ascontiguousarray(self._braw[t, full[None, :]])
        mean = s.mean(axis=0)  # (F, width); NaN where the window has a NaN (features are finite or NaN)
        ok = np.isfinite(mean).all(-1)
        steps = r[1:] - r[:-1]  # (n - 1, F, width)
        with np.errstate(invalid="ignore"):
            sigma = np.std(steps, axis=0) / _SQRT2  # (F, width); NaN where a step is
        clean = np.isfinite(sigma).all(-1)
        for j in np.flatnonzero(ok & ~clean).tolist():  # a window with gaps: the periods it has
            st = steps[:, j][np.isfinite(steps[:, j]).all(axis=1)]
            sigma[j] = np.std(st, axis=0) / _SQRT2 if len(st) >= 2 else np.nan
        ok &= np.isfinite(sigma).all(-1)
        root_n = math.sqrt(self.frames)
        tol_mean = self.tol_px + self.z * sigma / root_n
        mean = np.abs(mean)
        f, k = full[ok], np.flatnonzero(ok)
        self.tolerance_px[f], self.settled_px[f] = tol_mean[k].max(-1), mean[k].max(-1)
        self.frame_tolerance_px[f] = self.tol_px + self.z * sigma[k].max(-1)
        last = s[-1, k]
        out[f] = ((mean[k] < tol_mean[k]).all(-1)
                  & (np.abs(last) < self.tol_px + self.z * sigma[k]).all(-1))
        return out

    def update(self, err_px: float, percept) -> bool:
        """Add one period's percept (``raw`` and ``smooth``, each shape (2, 4) [px]; ``err_px``
        is not used); True when converged."""
        i, n = self._n % self.frames, self.frames
        self._raw[i] = self._raw[i + n] = servo_error(percept.raw, self.planar)
        self._smooth[i] = self._smooth[i + n] = servo_error(percept.smooth, self.planar)
        self._n += 1
        if self._n < n:
            return False
        first = self._n % n  # the oldest period of the window
        s = self._smooth[first:first + n]
        if not np.isfinite(s).all():
            return False
        r = self._raw[first:first + n]
        steps = r[1:] - r[:-1]  # np.diff
        finite = np.isfinite(steps)
        if not finite.all():
            steps = steps[finite.all(axis=1)]
        if len(steps) < 2:
            return False
        sigma = (np.std(steps, axis=0) / _SQRT2).tolist()
        # per coordinate, by numbers (two or three of them): the thresholds and the tests
        root_n = math.sqrt(self.frames)
        tol_mean = [self.tol_px + self.z * sg / root_n for sg in sigma]
        mean = [abs(x) for x in s.mean(axis=0).tolist()]
        self.tolerance_px, self.settled_px = max(tol_mean), max(mean)
        self.frame_tolerance_px = self.tol_px + self.z * max(sigma)
        last = s[-1].tolist()
        return (all(a < b for a, b in zip(mean, tol_mean, strict=True))
                and all(abs(x) < self.tol_px + self.z * sg for x, sg in zip(last, sigma, strict=True)))


@dataclass(frozen=True)
class Verdict:
    """One period's decision.

    Attributes
    ----------
    stop : str
        ``""`` to go on, else one of :data:`STOP_REASONS` (``timeout`` only on the last period).
    text : str
        Why, for a human.
    hold : bool
        Arm and cameras hold still (zero commands) this period.
    coast : bool
        A marker is coasting: keep the last command measured features gave.
    """

    stop: str = ""
    text: str = ""
    hold: bool = False
    coast: bool = False


#: The verdict of a period that goes on (a frozen value, shared).
_GO_ON = Verdict()


class StopRules:
    """The stop rules (module docstring), with the state they keep between periods.

    Parameters
    ----------
    convergence : Convergence
    diverge_px : float
    latency_frames : int
        Periods after a (re)start during which an invalid task means the latency line is
        still filling (hold), not a loss.
    resume_on_reappear : bool
        A lost marker holds the arm still instead of stopping; the servo resumes when it is
        measured again.
    planar : bool
        The measured error of :func:`image_error_px` (divergence, :class:`MeanBelow`).
    """

    def __init__(self, convergence: Convergence, diverge_px: float = 60.0, latency_frames: int = 0,
                 resume_on_reappear: bool = False, planar: bool = True) -> None:
        self.convergence, self.diverge_px, self.planar = convergence, float(diverge_px), planar
        self.latency_frames, self.resume_on_reappear = int(latency_frames), bool(resume_on_reappear)
        self.reset()

    def reset(self, batch: int | None = None) -> None:
        """Start of a run (``batch``: of B episodes at once, each with its own state; events
        per episode in :attr:`events`)."""
        self.batch = batch
        if batch is not None:
            if self.resume_on_reappear:
                raise ValueError("StopRules: resume_on_reappear is for one episode, not a batch")
            self.convergence.reset(batch)
            self._first = np.full(batch, np.nan)
            self._holding_rows = np.zeros(batch, dtype=bool)
            self.events = [[] for _ in range(batch)]
            self._ids = np.arange(batch)  # the episodes the rows are, as rows are dropped
            self.fill_until, self.waiting = self.latency_frames, ""
            return
        self.convergence.reset()
        self.first_err: float | None = None
        self.fill_until = self.latency_frames  # the delay line holds real features from here on
        self.waiting = ""     # loss message while holding for the marker to reappear
        self._holding = False  # holding on inconsistent estimates
        self.events: list[tuple[float, str]] = []

    def wait_for(self, k: int, t: float, lost: str) -> bool:
        """Before the law: with ``resume_on_reappear``, a loss starts (or continues) a wait and
        a measurement ends it. True while waiting: the loop restarts the lost tracks and
        empties its latency line. (A batch never waits: :meth:`reset` refuses it.)"""
        if self.batch is not None:
            return False
        if lost and self.resume_on_reappear:
            if not self.waiting:
                self.events.append((round(t, 6), f"loop: {lost}; holding still until it reappears"))
            self.waiting = lost
            return True
        if self.waiting:
            self.events.append((round(t, 6), "loop: marker measured again; resuming"))
            self.waiting, self.fill_until = "", k + self.latency_frames
            self.convergence.reset()  # convergence is judged on frames after the resumption
        return False

    def keep(self, rows) -> None:
        """Keep only the episodes ``rows`` of a batch (the others have stopped)."""
        self.convergence.keep(rows)
        self._first, self._holding_rows = self._first[rows], self._holding_rows[rows]
        self._ids = self._ids[rows]

    def judge(self, k: int, last: bool, t: float, percept, result) -> Verdict:
        """The verdict of period ``k`` (``last``: the final period of the clock) on its percept
        and the task's :class:`lvs.servo.task.TaskResult`; a batch's verdict has (B,) fields
        (:meth:`_judge_batch`)."""
        if self.batch is not None:
            return self._judge_batch(k, last, t, percept, result)
        err = image_error_px(percept.smooth, self.planar)
        if self.first_err is None and math.isfinite(err):
            self.first_err = err
        v = self._judge(k, last, t, percept, result, err)
        self._holding = v.hold and bool(percept.hold)
        return v

    def _judge(self, k, last, t, p, result, err) -> Verdict:
        if p.lost and not self.resume_on_reappear:
            return Verdict("feature_lost", p.lost)
        if self.waiting:
            return Verdict("feature_lost", f"{self.waiting} (never measured again)", hold=True) if last \
                else Verdict(hold=True)
        if p.hold:
            if not self._holding:
                self.events.append((round(t, 6), f"loop: {p.hold}"))
            return Verdict(hold=True)
        if p.coasting:
            return Verdict(coast=True)
        if not result.valid:
            return Verdict("feature_lost", result.reason) if k >= self.fill_until else Verdict(hold=True)
        if "joint_limit" in result.flags:
            return Verdict("joint_limit", "a joint reached its limit")
        if self.first_err is not None and err > max(self.diverge_px, 3 * self.first_err):
            return Verdict("diverged", f"image error grew to {err:.1f} px")
        return Verdict("converged") if self.convergence.update(err, p) else _GO_ON

    def _judge_batch(self, k: int, last: bool, t: float, p, result) -> Verdict:
        """:meth:`judge` of a batch, row by row the same tests in the same order; the verdict's
        ``stop`` and ``text`` are (B,) text arrays, ``hold`` and ``coast`` (B,) bool."""
        err = image_error_px(p.smooth, self.planar)
        B = len(err)
        start = np.isnan(self._first) & np.isfinite(err)
        self._first[start] = err[start]
        stop, text = np.full(B, "", dtype=object), np.full(B, "", dtype=object)
        hold, coast = np.zeros(B, dtype=bool), np.zeros(B, dtype=bool)
        open_ = np.ones(B, dtype=bool)  # rows no test has decided yet

        def decide(mask, reason="", why="", holds=False, coasts=False):
            mask = mask & open_
            stop[mask], text[mask] = reason, why if isinstance(why, str) else why[mask]
            hold[mask], coast[mask] = holds, coasts
            open_[mask] = False

        decide(_rows(p.lost, B) != "", "feature_lost", _rows(p.lost, B))
        held = (_rows(p.hold, B) != "") & open_
        for i in np.flatnonzero(held & ~self._holding_rows).tolist():
            self.events[self._ids[i]].append((round(t, 6), f"loop: {_rows(p.hold, B)[i]}"))
        decide(held, holds=True)
        decide(_rows(p.coasting, B) != "", coasts=True)
        if k >= self.fill_until:
            decide(~result.valid, "feature_lost", result.reason)
        else:
            decide(~result.valid, holds=True)
        decide(result.flags["joint_limit"], "joint_limit", "a joint reached its limit")
        with np.errstate(invalid="ignore"):
            grew = np.isfinite(self._first) & (err > np.maximum(self.diverge_px, 3 * self._first))
        decide(grew, "diverged", np.array([f"image error grew to {x:.1f} px" for x in err.tolist()],
                                          dtype=object) if (grew & open_).any() else "")
        decide(self.convergence.update_rows(err, open_.copy(), p), "converged")
        self._holding_rows = hold & (_rows(p.hold, B) != "")
        return Verdict(stop, text, hold, coast)


def _rows(text, B: int) -> np.ndarray:
    """A percept's text field as (B,) text: one string for every row, or one per row."""
    return np.full(B, text, dtype=object) if isinstance(text, str) else np.asarray(text, dtype=object)
