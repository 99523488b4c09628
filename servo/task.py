"""The servo task, in ViSP's manner: error, gain, control law, saturation, joint-limit guard.

One control period (30 Hz): the loop hands a :class:`Measurement` to
:meth:`ServoTask.compute_control_law`, which asks its law (:class:`lvs.servo.laws.LinearVS`
or :class:`lvs.servo.laws.ConventionalVS`) for the error ``e`` and the unit-gain command
``u1 = law.control(m, 1.0)`` (every law is linear in its gain), evaluates the gain on
``||u1||_inf`` (ViSP evaluates it on the infinity norm of the commanded step), forms
``u = lambda * u1``, saturates it keeping its direction and clips any joint that would pass
its limit within one frame.

Non-finite inputs (a feature lost, an angle reading absent where the law needs it) and
non-finite or singular law outputs never become a command: the task returns a
:class:`TaskResult` with **zero joint velocities**, ``valid`` False and the reason named
(flag ``"invalid_input"``). It does not raise, so the loop keeps its clock and the stop rules
decide (``feature_lost``) from the result. Laws themselves raise :class:`ServoInputError`;
the task is the one place that turns it into a zero command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from lvs.plant.interface import rate_within, rate_within_array

__all__ = ["all_finite", "Measurement", "ServoError", "ServoInputError", "AdaptiveGain", "adaptive_gain",
           "saturate", "saturate_rows", "joint_limit_guard", "ServoTask", "TaskResult", "Law", "LAMBDA"]

#: The servo gain lambda [1/s] of the laws (eq 7, 8, 14), the one default of ``ServoTask``,
#: ``EpisodeSpec``, ``lvs servo --gain`` and the Sec 4 basin simulation.
LAMBDA = 1.5


class ServoError(RuntimeError):
    """Base of the servo package's errors."""


class ServoInputError(ServoError):
    """A period's input cannot give a command (non-finite feature, missing reading, singular
    Jacobian). The task answers it with a zero command."""


@dataclass(frozen=True)
class Measurement:
    """What the loop hands every law in one control period.

    Attributes
    ----------
    I_hand_px, I_target_px : ndarray, shape (4,)
        Stereo point features of hand and target in pixels, ordered as eq (8)'s
        ``I = (X^L, X^R, Y^L, Y^R)``, i.e. ``(u^L, u^R, v^L, v^R)`` (u right, v down, pixel
        centres at integers). NaN where the tracker has nothing.
    camera_angles : ndarray, shape (3,)
        Camera angle readings ``(alpha_L, alpha_R, alpha_D)`` [rad] as the encoders report
        them (pan left, pan right, common tilt); NaN if not measured. Only C-VS and the
        neck's gaze (:class:`lvs.servo.gaze.NeckGaze`) read them.
    joints : ndarray, shape (3,)
        Joint angle readings ``(j0, j1, j2)`` [rad] as the encoders report them. Only C-VS
        (robot Jacobian) and the task's joint-limit guard read them.
    """

    I_hand_px: np.ndarray
    I_target_px: np.ndarray
    camera_angles: np.ndarray
    joints: np.ndarray
    # what the law and the gaze of one period both derive from it, derived once (this
    # period's measurement only): features_finite, and lvs.servo.laws.normalised's
    _finite: bool | None = field(default=None, init=False, repr=False, compare=False)
    _normalised: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, n in _SIZES:
            a = getattr(self, name)
            if type(a) is np.ndarray and a.ndim == 2 and a.shape[1] == n and a.dtype == _FLOAT:
                continue  # a batch of B episodes' readings, (B, n)
            if type(a) is not np.ndarray or a.shape != (n,) or a.dtype != _FLOAT:  # else as it is
                a = np.asarray(a, dtype=float).reshape(-1)
                if a.shape != (n,):
                    raise ValueError(f"Measurement.{name} must have {n} entries, got shape {a.shape}")
                object.__setattr__(self, name, a)

    @property
    def batch(self) -> int | None:
        """B for a batch of episodes' readings (every field with a leading axis), else None."""
        return None if self.I_hand_px.ndim == 1 else len(self.I_hand_px)

    def row(self, i: int) -> Measurement:
        """Episode ``i``'s readings of a batch, as a single measurement."""
        return Measurement(self.I_hand_px[i], self.I_target_px[i], self.camera_angles[i], self.joints[i])

    @property
    def features_finite(self):
        """True if both hand and target features are finite numbers (a batch: (B,) bool)."""
        if self._finite is None:
            if self.batch is not None:
                ok = np.isfinite(self.I_hand_px).all(-1) & np.isfinite(self.I_target_px).all(-1)
                object.__setattr__(self, "_finite", ok)
            else:
                object.__setattr__(self, "_finite", all(map(math.isfinite, self.I_hand_px.tolist()))
                                   and all(map(math.isfinite, self.I_target_px.tolist())))
        return self._finite


_SIZES = (("I_hand_px", 4), ("I_target_px", 4), ("camera_angles", 3), ("joints", 3))
_FLOAT = np.dtype(float)


class Law(Protocol):
    """What a control law offers the task (both laws of :mod:`lvs.servo.laws` follow it)."""

    error_size: int  # entries of e
    def error(self, m: Measurement) -> np.ndarray:
        """The task error e of this period."""

    def control(self, m: Measurement, lambda_: float, e: np.ndarray | None = None) -> np.ndarray:
        """Joint velocities (3,) [rad/s] for gain ``lambda_``, linear in ``lambda_``;
        ``e``: this period's :meth:`error` if already computed."""

    def reset(self) -> None:
        """Forget any state kept between periods."""


def all_finite(a: np.ndarray) -> bool:
    """Every entry of ``a`` is finite: ``np.isfinite(a).all()``, by numbers (a few entries,
    every period)."""
    if type(a) is not np.ndarray or a.ndim != 1 or a.dtype.kind != "f":
        a = np.asarray(a, dtype=float).ravel()
    return all(map(math.isfinite, a.tolist()))


def adaptive_gain(x: float, l0: float, linf: float, dl0: float) -> float:
    """ViSP's adaptive gain ``lambda(x) = (l0 - linf) exp(-(dl0/(l0 - linf)) x) + linf``.

    ``lambda(0) = l0``, ``lambda(inf) = linf``, ``lambda'(0) = -dl0``.
    """
    if l0 == linf:
        return float(l0)
    return float((l0 - linf) * math.exp(-(dl0 / (l0 - linf)) * x) + linf)


@dataclass(frozen=True)
class AdaptiveGain:
    """Gain that is ``l0`` for a small step and falls to ``linf`` for a large one.

    Parameters
    ----------
    l0 : float
        Gain at zero [1/s].
    linf : float
        Gain at infinity [1/s].
    dl0 : float
        Magnitude of the slope at zero (``lambda'(0) = -dl0``).
    """

    l0: float = 1.666
    linf: float = 0.1666
    dl0: float = 1.666

    def __post_init__(self) -> None:
        if not (self.l0 > 0 and self.linf > 0 and self.dl0 >= 0):
            raise ValueError(f"AdaptiveGain needs l0 > 0, linf > 0, dl0 >= 0; got "
                             f"{self.l0}, {self.linf}, {self.dl0}")

    def __call__(self, x: float) -> float:
        """Gain for a commanded step of infinity norm ``x``."""
        return adaptive_gain(x, self.l0, self.linf, self.dl0)


def saturate(v: np.ndarray, vmax: np.ndarray | float | None) -> tuple[np.ndarray, bool]:
    """Scale the whole vector so that ``|v_i| <= vmax_i``, keeping its direction.

    Factor ``min(1, min_i vmax_i / |v_i|)`` (ViSP's velocity saturation).

    Returns
    -------
    v_sat : ndarray, same shape as ``v``
    saturated : bool
        True if the vector was scaled down.
    """
    v = np.asarray(v, dtype=float)
    if vmax is None:
        return v, False
    out, saturated = _saturated(v.ravel().tolist(), vmax)
    return (np.array(out).reshape(v.shape), True) if saturated else (v, False)


def _saturated(v: list[float], vmax: np.ndarray | float) -> tuple[list[float], bool]:
    """:func:`saturate` by numbers: ``v`` the command's entries, ``vmax`` one limit for all or
    one per entry; the entries times ``k = min_i vmax_i / |v_i|`` when ``k < 1``."""
    if isinstance(vmax, (float, int)):
        limits = [float(vmax)] * len(v)
    else:
        limits = np.broadcast_to(np.asarray(vmax, dtype=float), (len(v),)).tolist()
    k = min((m / abs(x) for x, m in zip(v, limits, strict=True) if abs(x) > 0), default=math.inf)
    return ([x * k for x in v], True) if k < 1.0 else (v, False)


def saturate_rows(v: np.ndarray, vmax) -> tuple[np.ndarray, np.ndarray]:
    """:func:`saturate` of a batch of vectors (B, n), row by row the same numbers: each row
    times ``k = min_i vmax_i / |v_i|`` (over its non-zero entries) when ``k < 1``. Returns the
    rows and which were scaled, (B,) bool."""
    if vmax is None:
        return v, np.zeros(len(v), dtype=bool)
    a = np.abs(v)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(a > 0, np.asarray(vmax, dtype=float) / a, math.inf).min(axis=-1)
        scaled = k < 1.0
        return np.where(scaled[:, None], v * k[:, None], v), scaled


def joint_limit_guard(u: np.ndarray, j: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      dt: float) -> tuple[np.ndarray, bool]:
    """Never drive a joint through its limit within the next frame.

    A component moving *outward* (``u_i > 0`` towards ``upper_i``, ``u_i < 0`` towards
    ``lower_i``) is clipped so that ``j_i + u_i dt`` stays inside ``[lower_i, upper_i]``;
    at or beyond the limit it becomes zero. Inward motion is never touched. The other
    components are left as they are, so the direction changes when the guard acts.

    Parameters
    ----------
    u : ndarray, shape (3,)
        Joint velocities [rad/s].
    j : ndarray, shape (3,)
        Measured joint angles [rad].
    lower, upper : array_like, shape (3,)
        Joint limits [rad] (``Geometry.joint_lower``, ``Geometry.joint_upper``).
    dt : float
        Control period [s].

    Returns
    -------
    u_guarded : ndarray, shape (3,)
    acted : bool
    """
    u = np.asarray(u, dtype=float).tolist()
    out = _guard(u, np.asarray(j, dtype=float).tolist(), np.asarray(lower, dtype=float).tolist(),
                 np.asarray(upper, dtype=float).tolist(), dt)
    return np.array(out), out != u


def _guard(u: list[float], j: list[float], lower: list[float], upper: list[float],
           dt: float) -> list[float]:
    """:func:`joint_limit_guard` on lists of numbers, number by number
    (:func:`lvs.plant.interface.rate_within`)."""
    return [rate_within(ui, ji, lw, hi, dt) for ui, ji, lw, hi in zip(u, j, lower, upper, strict=True)]


@dataclass(frozen=True)
class TaskResult:
    """What :meth:`ServoTask.compute_control_law` gives for one period.

    Attributes
    ----------
    u : ndarray, shape (3,)
        Joint velocities [rad/s]; zero when the input was invalid.
    error : ndarray
        The law's error e (L-VS: e_V, 2 or 3 entries [rad], or with ``R_px`` I - I_d, 4
        entries [px]; C-VS: I - I_d, 4 normalised entries). NaN-filled when the input was
        invalid.
    lambda_value : float
        The gain used (0 when the input was invalid).
    valid : bool
        False if the period's input gave no command.
    flags : frozenset of str
        Any of ``"saturated"``, ``"joint_limit"``, ``"invalid_input"``.
    reason : str
        One-line text of the :class:`ServoInputError`, or "".
    """

    u: np.ndarray
    error: np.ndarray
    lambda_value: float
    valid: bool
    flags: frozenset = frozenset()
    reason: str = ""


class ServoTask:
    """One law, a gain, saturation and the joint-limit guard; one call per period.

    Parameters
    ----------
    law : Law
        :class:`lvs.servo.laws.LinearVS` or :class:`lvs.servo.laws.ConventionalVS`.
    lambda_ : float or AdaptiveGain
        Constant gain lambda [1/s] (default :data:`LAMBDA`), or a gain evaluated on
        ``||u1||_inf`` of the unit-gain command ``u1``.
    vmax : float or array_like (3,), optional
        Joint speed limits [rad/s] for :func:`saturate`.
    joint_lower, joint_upper : array_like (3,), optional
        Joint limits [rad] for :func:`joint_limit_guard` (``Geometry.joint_lower/upper``).
    dt : float
        Control period [s] (1/30, the paper's frame rate).

    """

    def __init__(self, law: Law, lambda_: float | AdaptiveGain = LAMBDA,
                 vmax: float | np.ndarray | None = None,
                 joint_lower: np.ndarray | None = None, joint_upper: np.ndarray | None = None,
                 dt: float = 1.0 / 30.0) -> None:
        if not (dt > 0):
            raise ValueError(f"ServoTask: dt must be positive, got {dt}")
        if not callable(lambda_) and not (math.isfinite(lambda_) and lambda_ > 0):
            raise ValueError(f"ServoTask: a constant gain lambda_ must be positive, got {lambda_}")
        if (joint_lower is None) != (joint_upper is None):
            raise ValueError("ServoTask: give both joint_lower and joint_upper, or neither")
        self.law = law
        self.lambda_ = lambda_
        self.vmax = vmax
        self.joint_lower = None if joint_lower is None else np.asarray(joint_lower, dtype=float)
        self.joint_upper = None if joint_upper is None else np.asarray(joint_upper, dtype=float)
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        """A new episode: clear the law's state (e.g. C-VS's frozen angle reading)."""
        self.law.reset()

    def guard(self, u: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """The joint-limit guard on a command computed earlier (a held one), at the measured
        ``joints``: :func:`joint_limit_guard`, or zero when the joints are not finite; ``u``
        as it is without limits."""
        if self.joint_lower is None:
            return u
        if np.ndim(joints) == 2:  # a batch: rows without finite joints stop
            ok = np.isfinite(joints).all(-1)[:, None]
            g = rate_within_array(u, joints, self.joint_lower, self.joint_upper, self.dt)
            return np.where(ok, g, 0.0)
        if not all_finite(joints):
            return np.zeros(3)
        return joint_limit_guard(u, joints, self.joint_lower, self.joint_upper, self.dt)[0]

    def _gain(self, step_inf: float) -> float:
        return float(self.lambda_(step_inf)) if callable(self.lambda_) else float(self.lambda_)

    def compute_control_law(self, m: Measurement) -> TaskResult:
        """This period's joint velocities (3,) [rad/s], zero if the input is invalid.

        ``u = sat(lambda(||u1||_inf) u1)`` with ``u1 = law.control(m, 1)`` (the law's
        equation at unit gain, e.g. ``-R e_V`` for eq 7), then the joint-limit guard. A batch
        of measurements (:attr:`Measurement.batch`) gives a batch of results
        (:meth:`_compute_batch`).
        """
        if m.batch is not None:
            return self._compute_batch(m)
        try:
            e = np.asarray(self.law.error(m), dtype=float)
            u1 = np.asarray(self.law.control(m, 1.0, e), dtype=float).ravel().tolist()
            if not (all_finite(e) and all(map(math.isfinite, u1))):
                raise ServoInputError("the law gave a non-finite error or command")
            joints = None if self.joint_lower is None else m.joints.tolist()
            if joints is not None and not all(map(math.isfinite, joints)):
                raise ServoInputError("joint readings are not finite: the joint-limit guard "
                                      "cannot act")
        except ServoInputError as exc:
            return TaskResult(np.zeros(3), np.full(self.law.error_size, np.nan), 0.0, False,
                              frozenset({"invalid_input"}), str(exc))
        # saturate and guard (the functions above) on the command's numbers: one array at the end
        lam = self._gain(max(map(abs, u1)) if u1 else 0.0)
        u = [lam * x for x in u1]
        flags = []
        if self.vmax is not None:
            u, saturated = _saturated(u, self.vmax)
            if saturated:
                flags.append("saturated")
        if joints is not None:
            guarded = _guard(u, joints, self.joint_lower.tolist(), self.joint_upper.tolist(), self.dt)
            if guarded != u:
                u = guarded
                flags.append("joint_limit")
        return TaskResult(np.array(u), e, lam, True, frozenset(flags))

    def _compute_batch(self, m: Measurement) -> TaskResult:
        """:meth:`compute_control_law` of a batch of B measurements, row by row the same
        numbers: a law with ``batched = True`` (its ``error`` and ``control`` take the batch,
        NaN rows where a row's input gives no command) at once, any other law row by row.
        The result's fields get the leading axis; ``flags`` is a dict of (B,) masks and
        ``reason`` a (B,) array of text."""
        law, B = self.law, m.batch
        if not getattr(law, "batched", False):
            rows = [self.compute_control_law(m.row(i)) for i in range(B)]
            flags = {f: np.array([f in r.flags for r in rows]) for f in _FLAGS}
            return TaskResult(np.stack([r.u for r in rows]), np.stack([r.error for r in rows]),
                              np.array([r.lambda_value for r in rows]), np.array([r.valid for r in rows]),
                              flags, np.array([r.reason for r in rows], dtype=object))
        with np.errstate(invalid="ignore"):
            e = np.asarray(law.error(m), dtype=float)
            u1 = np.asarray(law.control(m, 1.0, e), dtype=float)
        seen = m.features_finite
        finite = np.isfinite(e).all(-1) & np.isfinite(u1).all(-1) & seen
        joints_ok = np.ones(B, dtype=bool) if self.joint_lower is None else np.isfinite(m.joints).all(-1)
        valid = finite & joints_ok
        reason = np.full(B, "", dtype=object)
        reason[~joints_ok] = ("joint readings are not finite: the joint-limit guard cannot act")
        reason[~finite] = "the law gave a non-finite error or command"
        reason[~seen] = law.lost_reason
        u1 = np.where(valid[:, None], u1, 0.0)
        step = np.abs(u1).max(axis=-1)
        lam = (np.array([float(self.lambda_(x)) for x in step.tolist()]) if callable(self.lambda_)
               else np.full(B, float(self.lambda_)))
        u = lam[:, None] * u1
        saturated = np.zeros(B, dtype=bool)
        if self.vmax is not None:
            u, saturated = saturate_rows(u, self.vmax)
        limited = np.zeros(B, dtype=bool)
        if self.joint_lower is not None:
            guarded = rate_within_array(u, m.joints, self.joint_lower, self.joint_upper, self.dt)
            limited = (guarded != u).any(-1) & valid
            u = np.where(limited[:, None], guarded, u)
        u = np.where(valid[:, None], u, 0.0)
        return TaskResult(u, np.where(valid[:, None], e, np.nan), np.where(valid, lam, 0.0), valid,
                          {"saturated": saturated & valid, "joint_limit": limited,
                           "invalid_input": ~valid}, reason)


_FLAGS = ("saturated", "joint_limit", "invalid_input")
