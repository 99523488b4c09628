"""What a controller may use of a hand-eye system, and, apart, what only evaluation may read.

:class:`HandEyePlant` is the whole of what :class:`lvs.servo.loop.ServoLoop`, the perception
block (:mod:`lvs.runtime.perception`), ``lvs record`` and the episodes use of a plant: a
real stereo head with an arm, another simulator or a replayed run implements it and runs
the same loop. Per control period the loop reads the encoders, captures both cameras (full
frames or windows around the pixels it asks for), commands joint and camera velocities and
calls :meth:`HandEyePlant.step_frame`, which returns at the start of the next period.

:class:`GroundTruth` is separate and optional (a real robot has none): hand and target
positions, their exact projections and the true angles. The loop logs them for evaluation
when ``isinstance(plant, GroundTruth)``, and runs without them otherwise (NaN in the log).

Implementations in the package: :class:`lvs.plant.sim.HandEyeSim` (PyBullet, rendered images)
and :class:`lvs.plant.kinematic.KinematicPlant` (no rendering: its cameras report the marker
centres, eq (1)-(4)); :class:`lvs.plant.pacing.Paced` wraps any plant to run at wall-clock rate.
``examples/opencv_plant.py`` is one written outside the package (OpenCV drawings). The
protocols are ``runtime_checkable``: ``isinstance`` checks that the methods exist.

What a plant may declare about itself (read with :func:`capabilities_of`; absent means the
default): ``camera_capabilities`` (:class:`CameraCapabilities`: windows or full frames only,
supersampled or plain pixels, images or marker centres, channels), ``geometry`` (its
:class:`lvs.model.geometry.Geometry`: arm, head, joint limits, image size) and ``markers``
(:class:`lvs.model.markers.Markers`, what its cameras see). Whatever it declares is what a run
uses; a run whose options contradict it is refused before its first period
(:func:`lvs.servo.episode.run_episode`).

:class:`NeckPlant` is optional too: a head whose base turns about the vertical axis through
the baseline's centre (the paper's Fig 1, neck angle zeta) adds a neck encoder and a neck
velocity command. A plant without them runs the same loop with the neck still (zeta = 0).
Pans and neck are held within ``Geometry.pan_limit`` and ``Geometry.neck_limit`` by the
plant (:func:`rate_within_limits`).

Conventions (those of the whole project): joints ``(j0, j1, j2)`` [rad] as in eq (1);
camera angles ``(alpha_L, alpha_R, alpha_D)`` [rad]; sides ``"left"``, ``"right"``; pixels
``(u, v)`` with u right, v down, pixel centres at integers; points in Sigma_0 [m].
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Frame", "CameraCapabilities", "DEFAULT_CAPABILITIES", "capabilities_of",
           "HandEyePlant", "NeckPlant", "GroundTruth", "RENDER_CLOCK", "clocked", "stereo_px",
           "rate_within", "rate_within_limits", "rate_within_array", "clip_number", "missing_members",
           "check_interface"]

#: Rendering done in this process so far by simulated cameras: calls, wall and CPU seconds
#: (read by the loop and ``lvs bench`` to split a period into drawing and the rest).
RENDER_CLOCK = {"calls": 0, "wall_s": 0.0, "cpu_s": 0.0}


def clocked(render: Callable) -> Callable:
    """``render`` with each call, its wall and its CPU seconds added to :data:`RENDER_CLOCK`."""
    @functools.wraps(render)
    def timed(*args):
        t0, c0 = time.perf_counter(), time.process_time()
        out = render(*args)
        RENDER_CLOCK["calls"] += 1
        RENDER_CLOCK["wall_s"] += time.perf_counter() - t0
        RENDER_CLOCK["cpu_s"] += time.process_time() - c0
        return out
    return timed


@dataclass(frozen=True)
class Frame:
    """One camera's capture: a full image, a window of it, or the marker centres it reports.

    Attributes
    ----------
    t : float
        Capture time on the plant's clock [s] (:attr:`HandEyePlant.time` when exposed).
    image : ndarray, shape (h, w, 3) or (h, w), or None
        RGB 0..255 as uint8 or float32 (a supersampled window), shape (h, w, 3); one channel
        (h, w) for grey-level markers; None for a camera that reports marker centres only
        (``points``).
    origin : (int, int)
        ``(u0, v0)`` of the image's top-left pixel in the full image ((0, 0) for a full frame).
        A camera may return another window than the one asked for (its windows start on an
        8-px boundary; a window clipped at the image border): ``origin`` and the image's shape
        say which pixels it holds, and that is what perception uses.
    points : mapping marker -> (u, v) [px], or None
        Marker centres as a smart camera (an LED tracker, the kinematic model) reports them:
        ``{"hand": (u, v), "target": (u, v)}``, NaN where the marker is not seen.
    """

    t: float
    image: np.ndarray | None = None
    origin: tuple[int, int] = (0, 0)
    points: Mapping[str, tuple[float, float]] | None = None


@dataclass(frozen=True)
class CameraCapabilities:
    """What a plant's cameras can do (a plant's optional ``camera_capabilities``).

    Attributes
    ----------
    windows : bool
        The camera reads a window ``(u0, v0, w, h)`` (a region of interest); False: full frames
        only, and perception reads full frames.
    supersample : bool
        The camera honours ``k`` (a simulated camera integrating ``k x k`` samples a pixel);
        False: plain pixels (``k`` ignored), and perception asks for ``k = 1``.
    images : bool
        False for a smart camera that reports marker centres only (:attr:`Frame.points`).
    channels : {3, 1}
        RGB, or one grey channel (grey-level markers).
    """

    windows: bool = True
    supersample: bool = True
    images: bool = True
    channels: int = 3


#: What a plant that declares nothing is assumed to have (the simulator's cameras).
DEFAULT_CAPABILITIES = CameraCapabilities()


def capabilities_of(plant) -> CameraCapabilities:
    """The plant's :class:`CameraCapabilities` (``plant.camera_capabilities``, else the default)."""
    caps = getattr(plant, "camera_capabilities", None)
    return caps if isinstance(caps, CameraCapabilities) else DEFAULT_CAPABILITIES


@runtime_checkable
class HandEyePlant(Protocol):
    """A 3-DOF arm with a pan-tilt stereo head, as a controller sees it.

    Attributes
    ----------
    FRAME_DT : float
        Control period [s] (1/30 s for the paper's cameras).
    time : float
        Plant clock at the current period [s] (0 at the start of an episode).
    image_size : (int, int)
        ``(width, height)`` of each camera's full image [px].

    Optional (see module): ``camera_capabilities`` (:class:`CameraCapabilities`), ``geometry``
    (:class:`lvs.model.geometry.Geometry`), ``markers`` (:class:`lvs.model.markers.Markers`).
    """

    FRAME_DT: float
    time: float

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` of each camera's full image [px], the same for both cameras."""

    def step_frame(self) -> None:
        """Apply the held commands for one period and return at the start of the next: a
        simulator advances :attr:`time` by :attr:`FRAME_DT`, a real robot waits for its
        cameras' next frame. Returns nothing."""

    # ----- encoders ----------------------------------------------------------------------
    def joint_angles(self) -> np.ndarray:
        """Joint encoder readings ``(j0, j1, j2)`` [rad] of eq (1), float array of shape (3,)."""

    def joint_velocities(self) -> np.ndarray:
        """Measured joint velocities ``(j0', j1', j2')`` [rad/s], float array of shape (3,)."""

    def camera_angles(self) -> np.ndarray | None:
        """Camera encoder readings ``(alpha_L, alpha_R, alpha_D)`` [rad], float array of shape
        (3,); None when the head has no encoders (the readings may also be wrong: only C-VS
        uses them)."""

    # ----- commands ----------------------------------------------------------------------
    def set_joint_velocities(self, u) -> None:
        """Joint velocity command ``u = (j0', j1', j2')`` [rad/s], array_like of shape (3,),
        held until the next call. The plant stops a joint at its limit."""

    def set_camera_velocities(self, w) -> None:
        """Camera velocity command ``(alpha_L', alpha_R', alpha_D')`` [rad/s], array_like of
        shape (3,), held until the next call; the plant holds the pans within its pan limit
        (:func:`rate_within_limits`)."""

    # ----- cameras -----------------------------------------------------------------------
    def capture(self, side: str, window: tuple[int, int, int, int] | None = None,
                k: int = 1) -> Frame:
        """Read the ``side`` camera (``"left"`` or ``"right"``) now.

        Parameters
        ----------
        side : {"left", "right"}
        window : (u0, v0, w, h) of int [px], optional
            Read only the pixels ``u0..u0+w-1``, ``v0..v0+h-1`` (a region of interest, as real
            cameras read one); None reads the full image.
        k : int
            Samples per pixel side a simulated camera may integrate over (a real camera's
            pixels integrate light anyway and ignore it).

        Returns
        -------
        Frame
            ``t`` the capture time [s]; ``image`` the RGB pixels, shape (h, w, 3) (the full
            image's (height, width, 3) without a window) and ``origin`` ``(u0, v0)``; or
            ``points``, the marker centres, for a camera that reports no image.
        """


def missing_members(plant) -> list[str]:
    """The members of :class:`HandEyePlant` that ``plant`` lacks (empty: it is one), so that a
    plant written from the interface is refused before its first period, naming them, rather
    than failing on the first missing one mid-run."""
    names = [n for n in HandEyePlant.__dict__
             if not n.startswith("_") and n not in ("FRAME_DT", "time")] + ["FRAME_DT", "time"]
    return [n for n in dict.fromkeys(names) if not hasattr(plant, n)]


def check_interface(plant, resolution, option: str = "--resolution ") -> None:
    """Refuse, before the first period, a plant that lacks members of :class:`HandEyePlant` or
    whose cameras are not of ``resolution`` (w, h); ``option`` is how the user sets the
    resolution, named in the message.

    Raises
    ------
    ValueError
        One line: what the plant lacks, or its image size against the options'.
    """
    lacks = missing_members(plant)
    if lacks:
        raise ValueError(f"the plant {type(plant).__name__} lacks {', '.join(lacks)} of "
                         "lvs.plant.interface.HandEyePlant (README: the plant interface)")
    w, h = (int(x) for x in plant.image_size)
    if (w, h) != tuple(int(x) for x in resolution):
        raise ValueError(f"the plant's cameras are {w}x{h}, the options say {resolution[0]}x"
                         f"{resolution[1]}: give {option}{w}x{h}")


@runtime_checkable
class NeckPlant(Protocol):
    """A head with a neck joint zeta (vertical axis through the baseline's centre; a positive
    zeta turns both optical axes to +x, as a positive pan does). Optional: see module."""

    def neck_angle(self) -> float:
        """Neck encoder reading zeta [rad], a float."""

    def set_neck_velocity(self, w: float) -> None:
        """Neck velocity command zeta' [rad/s], a float held until the next call; the plant
        holds zeta within its neck limit (:func:`rate_within_limits`)."""


def rate_within_limits(w, angle, limit: float, dt: float) -> np.ndarray:
    """Rates ``w`` cut so that ``angle + w dt`` stays within ``-limit .. +limit``: what a plant
    applies to a pan or neck command over one period (a joint at its limit stops there).

    Parameters
    ----------
    w, angle : array_like, same shape
        Commanded rates [rad/s] and the angles now [rad].
    limit : float
        Symmetric limit [rad].
    dt : float
        Period [s].

    Returns
    -------
    ndarray, shape of ``w``
        ``clip(w, (-limit - angle)/dt, (limit - angle)/dt)``, and never pushing further out
        an angle already past its limit.
    """
    w, angle = np.asarray(w, dtype=float), np.asarray(angle, dtype=float)
    return np.array([rate_within(wi, ai, -limit, limit, dt)
                     for wi, ai in zip(w.ravel().tolist(), angle.ravel().tolist(), strict=True)]
                    ).reshape(w.shape)


def rate_within(w: float, q: float, lower: float, upper: float, dt: float) -> float:
    """One rate ``w`` [rad/s] cut so that ``q + w dt`` stays within ``lower .. upper`` [rad],
    by numbers: ``clip(w, min((lower - q)/dt, 0), max((upper - q)/dt, 0))`` (never pushing
    further out a ``q`` already past a limit; np.clip's rule, :func:`clip_number`). The rule of
    :func:`rate_within_limits` and of the servo task's joint-limit guard."""
    return clip_number(w, min((lower - q) / dt, 0.0), max((upper - q) / dt, 0.0))


def rate_within_array(w: np.ndarray, q: np.ndarray, lower, upper, dt: float) -> np.ndarray:
    """:func:`rate_within` on arrays (broadcast), entry by entry the same numbers: python's
    ``min(a, 0.0)`` and ``max(b, 0.0)`` and :func:`clip_number`'s NaN and tie rules, written
    with ``np.where`` (a batch of episodes' pans, or joints for the task's guard)."""
    a, b = (lower - q) / dt, (upper - q) / dt
    lo, hi = np.where(0.0 < a, 0.0, a), np.where(0.0 > b, 0.0, b)
    w = np.where((w != w) | (w > lo), w, lo)
    return np.where((w != w) | (w < hi), w, hi)


def clip_number(x: float, lo: float, hi: float) -> float:
    """``np.clip(x, lo, hi)`` of one number, by np.clip's own rule (NaN stays NaN; at a tie
    the bound): ``min(max(x, lo), hi)`` without an array call."""
    x = x if (x != x or x > lo) else lo
    return x if (x != x or x < hi) else hi


@runtime_checkable
class GroundTruth(Protocol):
    """What only evaluation may read: the true state of a simulated (or measured) plant."""

    def hand_position(self) -> np.ndarray:
        """Centre of the hand marker (the hand point of eq (1)) in Sigma_0 [m], shape (3,)."""

    def target_position(self) -> np.ndarray | None:
        """Centre of the target in Sigma_0 [m], shape (3,); None when there is none."""

    def project(self, side: str, P) -> np.ndarray:
        """Exact pixel ``(u, v)`` [px] of Sigma_0 points ``P`` [m], shape (..., 3), in the
        ``side`` image: shape (..., 2), also outside the image."""

    def true_joint_angles(self) -> np.ndarray:
        """True joint angles ``(j0, j1, j2)`` [rad], shape (3,) (what the encoders would read
        without error)."""

    def true_camera_angles(self) -> np.ndarray:
        """True camera angles ``(alpha_L, alpha_R, alpha_D)`` [rad], shape (3,)."""


def stereo_px(truth: GroundTruth, P) -> np.ndarray:
    """Exact stereo features ``(u^L, u^R, v^L, v^R)`` [px] of a Sigma_0 point (4,), NaN if None;
    of a batch of points (..., 3), (..., 4)."""
    if P is None:
        return np.full(4, np.nan)
    I = np.empty(np.shape(P)[:-1] + (4,))
    I[..., 0::2], I[..., 1::2] = truth.project("left", P), truth.project("right", P)  # (uL, vL), (uR, vR)
    return I
