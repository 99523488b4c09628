"""Feature smoother on filterpy: constant-velocity Kalman filter, gating, coasting, RTS.

Model per feature coordinate ``z_i`` (pixels or normalised units, the caller's choice):
state ``x = (p_1..p_n, v_1..v_n)``, ``x_k+1 = F x_k + w`` with ``F = [[I, dt I], [0, I]]`` and
``w`` the discrete white-noise-acceleration noise of variance ``sigma_a^2`` (filterpy's
``Q_discrete_white_noise``); measurement ``z = H x + r``, ``H = [I 0]``, ``R = sigma_z^2 I``.

A measurement whose squared Mahalanobis distance ``y^T S^-1 y`` (``y = z - H x^-``,
``S = H P^- H^T + R + gate_floor^2 I``) exceeds ``gate`` (chi-square, n degrees of freedom, 1 - 1e-4) is an
outlier and treated like a missed frame (``z=None``): the filter coasts on its prediction.
More than ``max_coast`` consecutive coasted frames declare the track lost
(:class:`SmootherLostError`, a :class:`lvs.vision.blob.FeatureLostError`); :meth:`reset` starts over.

Adaptive measurement noise (``noise_frames`` > 0): ``R = r I`` is estimated online from
innovations. The filter's own innovations cannot tell noise from motion when ``sigma_a`` is
large (its ``S`` explains both, and a gain near 1 makes them a large difference of large
numbers), so the estimate uses the innovations of the constant-velocity predictor through
the last two accepted measurements, ``d_k = z_k - (2 z_k-1 - z_k-2)``: white noise of variance
``r`` gives ``E[d_k^2] = 6 r`` and ``E[d_k d_k-1] = -4 r``, a smooth motion adds its
acceleration ``a^2`` to both, so ``r = (E[d_k^2] - E[d_k d_k-1]) / 10`` (exponentially weighted
averages over about ``noise_frames`` frames, plain averages over the first ones, over the
coordinates; used from the second ``d``, the fifth measurement). ``R = sigma_z^2`` stays
until the estimate exceeds ``noise_threshold^2`` (default ``2 sigma_z``: a noise clearly above
the assumed one), then follows it: the gate (``S`` holds ``R``) and the prediction's
uncertainty widen with the noise, so noise alone is never rejected, and a rejection or a
missing measurement is a real miss (an occluder, a lost marker, a jump).

Tuning: only the ratio ``sigma_a dt^2 / sigma_z`` matters. Defaults (``dt`` = 1 frame,
``sigma_z`` = 0.5 px, ``sigma_a`` = 0.02 px/frame^2): on a 1 px/frame ramp with 0.5 px noise the
RMS error falls ~2.2x with no mean lag (the constant-velocity model follows a ramp without
bias); the price is lag under acceleration -- a start from rest to 1 px/frame lags by up to
2 px and settles in ~20 frames, a 30 px, 3 s sine (0.15 px/frame^2) is followed within ~2 px
RMS. Raise ``sigma_a`` (0.1: 1.6x less noise, 0.5 px RMS on that sine) when the servo
accelerates harder than it is noisy.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from lvs.vision.segment import FeatureLostError

__all__ = ["FeatureSmoother", "SmootherLostError", "rts_smooth", "cv_filter"]


_FLOAT = np.dtype(float)

if TYPE_CHECKING:
    from filterpy.kalman import KalmanFilter

# filterpy and scipy.stats are imported where they are used: together they take 0.4 s to import
# (filterpy imports scipy.stats), which a run on the kinematic plant, with no smoother, never needs.


class SmootherLostError(FeatureLostError):
    """More consecutive frames missed or rejected than the smoother may coast through."""


def cv_filter(n: int, dt: float, sigma_z: float, sigma_a: float) -> KalmanFilter:
    """filterpy KalmanFilter of the constant-velocity model for ``n`` coordinates (see module)."""
    from filterpy.common import Q_discrete_white_noise  # import cost: see above
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=2 * n, dim_z=n)
    I = np.eye(n)
    kf.F = np.block([[I, dt * I], [np.zeros((n, n)), I]])
    kf.H = np.hstack([I, np.zeros((n, n))])
    kf.R = sigma_z ** 2 * I
    kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=sigma_a ** 2, block_size=n, order_by_dim=False)
    return kf


def _start(z: np.ndarray, v: np.ndarray, sigma_z: float, v0_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """A track's first state: ``x = (z, v)`` as a column, ``P = diag(sigma_z^2 I, v0_sigma^2 I)``."""
    n = len(z)
    return (np.concatenate([z, v])[:, None],
            np.diag(np.r_[np.full(n, sigma_z ** 2), np.full(n, v0_sigma ** 2)]))


class FeatureSmoother:
    """Constant-velocity Kalman smoother of an n-vector of features, one call per frame.

    Parameters
    ----------
    n : int
        Number of coordinates (4 for ``(X^L, X^R, Y^L, Y^R)`` of one point).
    dt : float
        Frame period in the units of ``sigma_a`` (default 1 frame).
    sigma_z : float
        Measurement noise standard deviation [feature units].
    sigma_a : float
        Acceleration noise standard deviation [units / dt^2]: larger follows manoeuvres
        faster, smaller smooths more.
    gate_probability : float
        Outliers: squared Mahalanobis distance above the chi-square quantile of this probability.
    gate_floor : float
        Added to the innovation's standard deviation in the gate only (``S + gate_floor^2 I``):
        a manoeuvre the constant-velocity model lags by a pixel or two is not an outlier,
        a 20 px jump is.
    max_coast : int
        Consecutive missed or rejected frames coasted through before the loss is declared.
    v0_sigma : float
        Initial velocity standard deviation [units / dt].
    reacquire : int
        0: off. Otherwise, after this many consecutive *rejected* measurements that agree
        with each other (successive differences below ``reacquire_step``), the track restarts
        from them (position from the last, velocity from the last two): a lasting jump (the
        camera jerked, the estimator switched method) is adopted instead of coasted into a
        loss, while a one-frame outlier is still rejected.
    reacquire_step : float
        Largest frame-to-frame difference [units / dt] of rejected measurements that still
        counts as one consistent track.
    noise_frames : int
        0: ``R`` fixed at ``sigma_z^2``. Otherwise the measurement noise is estimated from the
        innovations over about this many frames (see module).
    noise_threshold : float, optional
        The estimated noise's standard deviation [units] above which it replaces ``sigma_z``
        (default ``2 sigma_z``).
    """

    def __init__(self, n: int = 4, dt: float = 1.0, sigma_z: float = 0.5, sigma_a: float = 0.02,
                 gate_probability: float = 1 - 1e-4, gate_floor: float = 2.0, max_coast: int = 5,
                 v0_sigma: float = 5.0, reacquire: int = 0, reacquire_step: float = 30.0,
                 noise_frames: int = 0, noise_threshold: float | None = None) -> None:
        from scipy.stats import chi2  # import cost: see above

        self.n, self.dt, self.sigma_z, self.sigma_a = n, dt, sigma_z, sigma_a
        self.gate = float(chi2.ppf(gate_probability, n))
        self.gate_floor = gate_floor
        self.max_coast = max_coast
        self.v0_sigma = v0_sigma
        self.reacquire, self.reacquire_step = int(reacquire), float(reacquire_step)
        self.noise_frames = int(noise_frames)
        self.noise_threshold = 2.0 * sigma_z if noise_threshold is None else float(noise_threshold)
        self._gate_floor_I = gate_floor ** 2 * np.eye(n)
        # S >= (gate_floor^2 + sigma_z^2) I (P^- is a covariance), so y^T S^-1 y is at most
        # |y|^2 / (gate_floor^2 + sigma_z^2): below half the gate no solve can reject it
        floor = gate_floor ** 2 + sigma_z ** 2
        self._surely_inside = 0.5 * self.gate * floor if floor >= 1e-6 else 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the track; the next measurement initialises it."""
        self.kf = cv_filter(self.n, self.dt, self.sigma_z, self.sigma_a)
        self.initialised = False
        self.missed = 0
        self.lost = False
        self.rejected = 0
        self.reacquired = 0
        self._rejected_run: list[np.ndarray] = []
        self._gate_terms: tuple | None = None  # (z as numbers, x^-, P^-): last_d2's y and S
        self._last_d2: float | None = None
        self._predicted = False  # predict() ran for the coming update
        self._C = np.zeros(2)  # E[d_k^2], E[d_k d_k-1] (see module)
        self._ys: list = []  # the last accepted measurements, (n,) each, while consecutive
        self._n_C = 0
        self.r_estimate: float | None = None  # the innovations' estimate of sigma_z^2

    @classmethod
    def per_second(cls, period_s: float, *, sigma_z: float, accel: float, v0: float, gate_floor: float,
                   coast_s: float, noise_s: float = 0.0, **kw) -> FeatureSmoother:
        """The smoother of a plant of period ``period_s`` [s], tuned in seconds: ``accel`` the
        acceleration noise [units/s^2], ``v0`` the initial velocity's sigma [units/s],
        ``coast_s`` the longest gap bridged [s], ``noise_s`` the noise estimate's time
        constant [s] (0: off). It runs in frames (``dt = 1``): ``sigma_a = accel T^2``,
        ``v0_sigma = v0 T``, ``max_coast = round(coast_s / T)``, ``noise_frames = round(noise_s / T)``."""
        T = float(period_s)
        if not T > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        return cls(sigma_z=sigma_z, sigma_a=accel * T * T, v0_sigma=v0 * T, gate_floor=gate_floor,
                   max_coast=int(round(coast_s / T)), noise_frames=int(round(noise_s / T)), **kw)

    @property
    def x(self) -> np.ndarray:
        """Filtered position, shape (n,)."""
        return self.kf.x[: self.n, 0].copy()

    @property
    def last_d2(self) -> float | None:
        """``y^T S^-1 y`` of the last gated measurement (None before one), solved when asked:
        :meth:`update` solves it only for a measurement it cannot accept by the bound
        ``|y|^2 / (gate_floor^2 + sigma_z^2)``."""
        if self._last_d2 is None and self._gate_terms is not None:
            self._last_d2 = self._d2(*self._gate_terms)
        return self._last_d2

    def _d2(self, z, x: np.ndarray, P: np.ndarray) -> float:
        """``y^T S^-1 y`` of ``z`` (n numbers) against the prior ``x, P``: with ``H = [I 0]``,
        ``H x`` and ``H P H^T`` are the position blocks, ``S = H P H^T + R + gate_floor^2 I``."""
        y = np.asarray(z, dtype=float).reshape(self.n) - x[: self.n, 0]
        S = P[: self.n, : self.n] + self.kf.R + self._gate_floor_I
        return float(y @ np.linalg.solve(S, y))

    @property
    def coasting(self) -> bool:
        """The last output is a prediction (missed or rejected measurement)."""
        return self.missed > 0

    def hold(self) -> None:
        """The feature is known to stand still from now on (the caller stopped what moves it):
        zero the velocity estimate, keep the covariance, so that coasting predicts no motion."""
        self.kf.x[self.n:] = 0.0

    def forget_velocity(self) -> None:
        """A new motion starts (e.g. from rest) and the velocity is unknown again: its
        covariance goes back to the start's ``v0_sigma^2 I``, uncorrelated with the position,
        whose covariance stays."""
        n = self.n
        self.kf.P[n:, :] = 0.0
        self.kf.P[:, n:] = 0.0
        self.kf.P[n:, n:] = np.eye(n) * self.v0_sigma ** 2

    def position_variance(self) -> np.ndarray:
        """The variances of the position estimate, ``diag(P)[:n]`` [px^2] (after
        :meth:`predict`: of the coming frame's prediction)."""
        return self.kf.P.diagonal()[: self.n]

    def predict(self) -> None:
        """Make the coming frame's prediction now, ``x^- = F x``, ``P^- = F P F^T + Q``
        (filterpy's ``predict``), once: afterwards ``kf.x`` and ``kf.P`` are the prior, and the
        next :meth:`update` fuses its measurement into it instead of predicting again (so a
        caller that sizes its search by ``P^-`` before measuring computes it once a frame).
        Nothing to predict before the first measurement or once lost."""
        if self.initialised and not self.lost and not self._predicted:
            self.kf.predict()
            self._predicted = True

    def predict_next(self) -> np.ndarray:
        """Predicted position at the next frame, shape (n,) (for tracking windows): the
        prior's after :meth:`predict`."""
        if self._predicted:
            return self.kf.x[: self.n, 0].copy()
        return (self.kf.F @ self.kf.x)[: self.n, 0]

    def gate_distance(self, z: np.ndarray) -> float:
        """Squared Mahalanobis distance of ``z`` (shape (n,)) from the next prediction, as the
        gate of :meth:`update` computes it, without changing the state (0 before the
        first measurement: 0)."""
        if not self.initialised:
            return 0.0
        F, x, P = self.kf.F, self.kf.x, self.kf.P
        if not self._predicted:
            x = F @ x
            P = F @ P @ F.T + self.kf.Q
        return self._d2(z, x, P)

    def update(self, z: np.ndarray | None) -> np.ndarray:
        """One frame: predict (unless :meth:`predict` did), then gate and fuse ``z`` (shape
        (n,), or None / any NaN = missed).

        Returns
        -------
        ndarray, shape (n,): the filtered (or coasted) position.

        Raises
        ------
        SmootherLostError
            More than ``max_coast`` consecutive frames without an accepted measurement.
        FeatureLostError
            ``z`` is missing on the first frame (nothing to start from).
        """
        zz = zl = None
        if z is not None:
            zz = z if type(z) is np.ndarray and z.shape == (self.n,) and z.dtype == _FLOAT \
                else np.asarray(z, dtype=float).reshape(self.n)
            zl = zz.tolist()
            if any(map(math.isnan, zl)):
                zz = None
        if not self.initialised:
            if zz is None:
                raise FeatureLostError("smoother: no measurement to start the track from")
            self.kf.x, self.kf.P = _start(zz, np.zeros(self.n), self.sigma_z, self.v0_sigma)
            self.initialised = True
            return self.x
        if self.lost:
            raise SmootherLostError("smoother: track already lost; call reset()")
        if not self._predicted:
            self.kf.predict()
        self._predicted = False
        measured = zz is not None
        if measured:
            # the prior's arrays themselves: filterpy's update and predict replace kf.x and kf.P
            # with new arrays, and nothing writes their position blocks in place
            self._gate_terms, self._last_d2 = (zl, self.kf.x, self.kf.P), None
            y2 = math.dist(zl, self.kf.x[: self.n, 0].tolist()) ** 2  # |y|^2, y = z - H x^-
            if y2 >= self._surely_inside and self.last_d2 > self.gate:
                self.rejected += 1
                self._rejected_run.append(zz)
                if self._consistent_run():
                    return self._restart(self._rejected_run[-1], self._rejected_run[-2])
                zz = None
            elif self._rejected_run:
                self._rejected_run = []
        elif self._rejected_run:
            self._rejected_run = []  # a missed frame breaks a run of rejected measurements
        if zz is None:
            self.missed += 1
            if self.missed > self.max_coast:
                self.lost = True
                raise SmootherLostError(f"smoother: {self.missed} consecutive frames missed or rejected "
                                        f"(max_coast={self.max_coast}); reset the track")
        else:
            if self.noise_frames:
                self._adapt_R(zz)
            self.kf.update(zz[:, None], self.kf.R, self.kf.H)  # a column: no reshape in filterpy
            self.missed = 0
        if zz is None:
            self._ys = []  # a gap breaks the innovations' sequence
        return self.x

    def _adapt_R(self, z: np.ndarray) -> None:
        """The noise estimate from this accepted measurement (see module); sets ``kf.R`` for
        its update."""
        n = self.n
        self._ys = (self._ys + [z])[-4:]
        if len(self._ys) < 4:
            return
        z0, z1, z2, z3 = self._ys[::-1]
        d, d_prev = z0 - 2 * z1 + z2, z1 - 2 * z2 + z3
        self._n_C += 1
        a = 1.0 / min(self._n_C, self.noise_frames)  # a running mean at first, then weighted
        self._C[:2] += a * (np.array([float(d @ d), float(d @ d_prev)]) / n - self._C[:2])
        if self._n_C < 2:
            return
        r = float(self._C[0] - self._C[1]) / 10.0
        self.r_estimate = r
        s2 = self.sigma_z ** 2
        R = r if r > self.noise_threshold ** 2 else s2
        if R != self.kf.R[0, 0]:
            self.kf.R = R * np.eye(n)
            floor = self.gate_floor ** 2 + R
            self._surely_inside = 0.5 * self.gate * floor if floor >= 1e-6 else 0.0

    def _consistent_run(self) -> bool:
        run = self._rejected_run[-self.reacquire:] if self.reacquire else []
        if self.reacquire < 2 or len(run) < self.reacquire:
            return False
        steps = (float(np.max(np.abs(b - a))) for a, b in zip(run, run[1:], strict=False))
        return all(d < self.reacquire_step for d in steps)

    def _restart(self, z: np.ndarray, z_prev: np.ndarray) -> np.ndarray:
        """Restart the track on a consistent run of rejected measurements."""
        self.kf.x, self.kf.P = _start(z, (z - z_prev) / self.dt, self.sigma_z, self.v0_sigma)
        self.missed, self._rejected_run = 0, []
        self.reacquired += 1
        return self.x


def rts_smooth(zs: np.ndarray, dt: float = 1.0, sigma_z: float = 0.5, sigma_a: float = 0.02,
               v0_sigma: float = 5.0) -> np.ndarray:
    """Offline Rauch-Tung-Striebel smoothing of a recorded feature log (filterpy's rts_smoother).

    Parameters
    ----------
    zs : ndarray, shape (T, n)
        Measurements; rows with any NaN are missing frames.

    Returns
    -------
    ndarray, shape (T, n): smoothed positions (no lag: uses past and future).
    """
    zs = np.asarray(zs, dtype=float)
    T, n = zs.shape
    good = ~np.isnan(zs).any(axis=1)
    if not good.any():
        raise FeatureLostError("rts_smooth: no valid measurement in the log")
    kf = cv_filter(n, dt, sigma_z, sigma_a)
    first = int(np.argmax(good))
    kf.x, kf.P = _start(zs[first], np.zeros(n), sigma_z, v0_sigma)
    meas = [zs[i][:, None] if good[i] else None for i in range(T)]
    mu, cov, _, _ = kf.batch_filter(meas)
    from filterpy.kalman import rts_smoother  # import cost: see above

    xs, _, _, _ = rts_smoother(mu, cov, [kf.F] * T, [kf.Q] * T)
    return xs[:, :n, 0]
