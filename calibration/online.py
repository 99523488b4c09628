"""R of eq (5) learned online, from the increments the servo loop sees.

The target is still, so between two frames the change of the hand-target difference in
binocular coordinates is the hand's own change, whatever the cameras do (their angles
cancel in eq 4, see :func:`lvs.model.binocular.binocular_error`):

    dV = e_V(k) - e_V(k - lag) = V(j(k)) - V(j(k - lag))                        (eq 9, discrete)

As in the differential calibration (:mod:`lvs.calibration.fit`) the *forward* map is estimated
(the noise sits in dV, the regressand), here as a model of V over the region that is cubic
in the joints and linear in its coefficients Theta (n_V, K):

    V(j) = Theta psi(x) + const,   x = 2 (j - lo) / (hi - lo) - 1 per joint that moves,
    so   dV = Theta (psi(x_b) - psi(x_a))                                        (exact secant)

with psi the K monomials of x of degree 1 to ``degree`` (9 for the plane, 19 in 3-D). Each
increment is one linear regression sample, at its own place: where the samples fall no
longer weights the answer (the model, not the sampling, says how M = dV/dj varies over the
region). R is then eq (5) fitted to the learned model, as Sec 2.4 fits it to the drawings'
model (:func:`lvs.calibration.design.model_map`): the least-squares fit of j on V over a 1-degree
grid of the region, ``R = cov(j, V) cov(V)^-1`` -- the least-squares inverse of the forward
map over the region, which is what ``lvs calibrate`` estimates from a recording.

Why not ``R = (mean_c M_c)^-1`` over 3 x 3 cells of local maps, the inverse of the
region-mean Jacobian: it is a different quantity from what ``lvs calibrate`` fits, and the
mean of the local inverses, the inverted forward secant fit and a per-episode demeaned fit
over whole paths are further off still; of the degrees 2 to 4, a cubic model's eq (5) fit
comes closest to the exact model's. docs/decisions.md has the comparison.

Two estimators of Theta, both pure functions with a small state object:

* recursive least squares (:func:`rls_update`, :class:`RLSModel`), the exact least-squares
  solution of all increments with the prior ``Theta_0`` (the start map's linear model,
  ``V = R_0^-1 j``) weighted by ``P_0^-1``;
* Broyden's secant update (:func:`broyden_update`, :class:`BroydenModel`), the estimator of
  uncalibrated visual servoing (Jagersand), which corrects the model only along the last
  increment's regressor.

The learned model is used once it is determined: once the information of its regressors,
``S = sum dpsi dpsi^T``, has a condition number under ``max_information_condition``
(before that, R is the start map's; a servo path is nearly straight, so the first episodes
leave directions of Theta undetermined, which the prior alone holds).

Guards (eq 12): an update is refused, and counted, when the R' it gives would be
ill-conditioned (``cond R' > max_condition``) or would flip the law's descent for the local
Jacobian ``M(j) = dV/dj`` of the model before or after the update at any of the check
points (the centres of a 3-per-joint grid of the region): when ``M R' + (M R')^T`` is not
positive definite there (then ``dU/dt = -lambda e_V^T M R' e_V`` is positive for some e_V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from lvs.calibration.fit import R_pixels, coverage
from lvs.calibration.maps import CalibrationMap, now_utc
from lvs.model.camera import CameraParameters

__all__ = ["rls_update", "broyden_update", "descends", "RLSModel", "BroydenModel", "ESTIMATORS",
           "OnlineForwardMap", "FIT_ROWS_COLS", "learned_map"]

#: (joints = rows of R, visual coordinates = columns of R) that a planar or a 3-D map uses.
FIT_ROWS_COLS = {"planar": ([1, 2], [0, 1]), "3d": ([0, 1, 2], [0, 1, 2])}


def rls_update(M: np.ndarray, P: np.ndarray, dj: np.ndarray, dV: np.ndarray,
               forgetting: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """One recursive-least-squares step for ``dV = M dj`` (every row of M shares the regressor).

    ``k = P dj / (mu + dj^T P dj)``, ``M' = M + (dV - M dj) k^T``, ``P' = (P - k dj^T P) / mu``
    with forgetting factor ``mu`` (1: all increments weigh alike). The regressor ``dj`` may
    be any vector the model is linear in (here the monomial differences ``dpsi``).

    Parameters
    ----------
    M : ndarray, shape (n_V, n)
    P : ndarray, shape (n, n)
        Covariance of the regression (inverse of the information ``P_0^-1 + sum dj dj^T``).
    dj : ndarray, shape (n,)
    dV : ndarray, shape (n_V,) [rad]
    forgetting : float
        mu in (0, 1].

    Returns
    -------
    M', P'
    """
    Pdj = P @ dj
    k = Pdj / (forgetting + dj @ Pdj)
    M_new = M + np.outer(dV - M @ dj, k)
    P_new = (P - np.outer(k, Pdj)) / forgetting
    return M_new, 0.5 * (P_new + P_new.T)


def broyden_update(M: np.ndarray, dj: np.ndarray, dV: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """Broyden's rank-one secant update: ``M' = M + alpha (dV - M dj) dj^T / (dj^T dj)``.

    With ``alpha = 1`` the new M maps the last step exactly (``M' dj = dV``) and is unchanged
    across it; smaller alpha damps the correction.
    """
    return M + alpha * np.outer(dV - M @ dj, dj) / float(dj @ dj)


def descends(M: np.ndarray, R: np.ndarray) -> bool:
    """Eq (12): ``dU/dt = -lambda e^T M R e < 0`` for every ``e != 0``, i.e. the symmetric
    part of ``M R`` positive definite."""
    S = M @ R
    return bool(np.linalg.eigvalsh(0.5 * (S + S.T)).min() > 0)


@dataclass(frozen=True)
class RLSModel:
    """Recursive least squares of the coefficients ``Theta`` (n_V, K), covariance ``P``."""

    theta: np.ndarray
    P: np.ndarray
    forgetting: float = 1.0

    @classmethod
    def start(cls, theta0: np.ndarray, prior_weight: float) -> RLSModel:
        """Prior ``theta0`` worth the information ``prior_weight I`` (``P_0 = I / w``)."""
        return cls(np.array(theta0, dtype=float), np.eye(theta0.shape[1]) / prior_weight)

    def update(self, dpsi: np.ndarray, dV: np.ndarray) -> RLSModel:
        """:func:`rls_update`; returns the new estimate, this one unchanged."""
        theta, P = rls_update(self.theta, self.P, dpsi, dV, self.forgetting)
        return RLSModel(theta, P, self.forgetting)


@dataclass(frozen=True)
class BroydenModel:
    """Broyden's secant estimate of ``Theta``, step ``alpha`` (:func:`broyden_update`)."""

    theta: np.ndarray
    alpha: float = 0.5

    @classmethod
    def start(cls, theta0: np.ndarray, prior_weight: float) -> BroydenModel:
        """Start at ``theta0`` (Broyden keeps no weight of its prior; ``prior_weight`` unused)."""
        return cls(np.array(theta0, dtype=float))

    def update(self, dpsi: np.ndarray, dV: np.ndarray) -> BroydenModel:
        """:func:`broyden_update`; returns the new estimate."""
        return BroydenModel(broyden_update(self.theta, dpsi, dV, self.alpha), self.alpha)


#: ``--method`` name -> estimator.
ESTIMATORS = {"rls": RLSModel, "broyden": BroydenModel}


class OnlineForwardMap:
    """The forward model ``V(j) = Theta psi(x(j))`` learned from a servo loop's increments.

    Feed it every control period with :meth:`observe` (joints and e_V of that frame); call
    :meth:`reset` between episodes (no increment spans two episodes). :attr:`R` is the map a
    law uses: eq (5) fitted to the model over the region (the start map's R until the model
    is determined), embedded 3x3.

    Parameters
    ----------
    R0 : array_like, shape (3, 3)
        Start map of eq (5) [rad/rad] (its fitted block must be invertible); the prior is
        its inverse's linear model ``V = R_0^-1 j``.
    region : array_like, shape (3, 2)
        (low, high) of j0, j1, j2 [rad]; every joint the map uses must move in it.
    dims : {"planar", "3d"}
        Planar: V = (gamma, theta) of (j1, j2); 3-D: all three of all three.
    estimator : RLSModel or BroydenModel (the class)
    degree : int
        Highest degree of the model's monomials (3: cubic).
    lag : int
        Frames between the two ends of an increment.
    min_step_deg : float
        Increments with every ``|dj|`` below this are skipped (they carry noise, not M).
    prior_weight : float
        RLS: information of the start map, ``P_0 = I / prior_weight`` (the regressors are
        differences of monomials of x in [-1, 1]). Large enough that the tracker's noise
        does not drive the coefficients the first path leaves undetermined, small beside
        the information the episodes gather (docs/decisions.md).
    max_condition : float
        Largest accepted condition number of R's block.
    max_information_condition : float
        The learned model is used once ``cond(sum dpsi dpsi^T)`` is below this.
    grid_deg : float
        Step of the region grid over which eq (5) is fitted to the model [deg].
    """

    def __init__(self, R0: np.ndarray, region: np.ndarray, dims: str = "planar",
                 estimator=RLSModel, degree: int = 3, lag: int = 3, min_step_deg: float = 0.05,
                 prior_weight: float = 1e-3, max_condition: float = 200.0,
                 max_information_condition: float = 1e4, grid_deg: float = 1.0) -> None:
        if dims not in FIT_ROWS_COLS:
            raise ValueError(f"dims must be 'planar' or '3d', got {dims!r}")
        if not all(isinstance(n, int) and n >= 1 for n in (degree, lag)):
            raise ValueError(f"degree and lag must be positive whole numbers, got {degree}, {lag}")
        if not (prior_weight > 0 and max_condition > 1 and min_step_deg >= 0 and grid_deg > 0):
            raise ValueError("prior_weight > 0, max_condition > 1, min_step_deg >= 0 and "
                             "grid_deg > 0 are needed")
        self.rows, self.cols = FIT_ROWS_COLS[dims]
        self.dims = dims
        R0 = np.asarray(R0, dtype=float)
        block = R0[np.ix_(self.rows, self.cols)]
        if R0.shape != (3, 3) or not np.isfinite(R0).all() or np.linalg.cond(block) > max_condition:
            raise ValueError(f"the start map's R block must be finite with condition number under "
                             f"{max_condition:g}, got {np.linalg.cond(block):.3g}")
        self.region = np.asarray(region, dtype=float)
        self.lo, self.hi = self.region[self.rows, 0], self.region[self.rows, 1]
        if np.any(self.hi <= self.lo):
            raise ValueError(f"every joint of a {dims} map must move in the region, got "
                             f"{np.degrees(self.region).round(1).tolist()} deg")
        self.degree = degree
        self.exponents = [e for e in product(range(degree + 1), repeat=len(self.rows))
                          if 1 <= sum(e) <= degree]
        self.lag, self.min_step = lag, math.radians(min_step_deg)
        self.max_condition, self.max_information_condition = max_condition, max_information_condition
        # V = M0 j with j = lo + (x + 1) (hi - lo) / 2: the linear monomials' coefficients.
        theta0 = np.zeros((len(self.cols), len(self.exponents)))
        for i in range(len(self.rows)):
            e = tuple(int(k == i) for k in range(len(self.rows)))
            theta0[:, self.exponents.index(e)] = np.linalg.inv(block)[:, i] * (self.hi - self.lo)[i] / 2
        self.model = estimator.start(theta0, prior_weight)
        self.information = np.zeros((len(self.exponents),) * 2)  # sum dpsi dpsi^T
        self.dj_information = np.zeros((len(self.rows),) * 2)  # sum dj dj^T
        axes = [np.linspace(a, b, int(round(math.degrees(b - a) / grid_deg)) + 1)
                for a, b in zip(self.lo, self.hi, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(self.rows))
        Phi = self.psi(grid)
        Phi_c, grid_c = Phi - Phi.mean(axis=0), grid - grid.mean(axis=0)
        self._A, self._B = grid_c.T @ Phi_c, Phi_c.T @ Phi_c  # eq (5) on the grid, per Theta
        centres = [a + (np.arange(3) + 0.5) / 3 * (b - a) for a, b in zip(self.lo, self.hi, strict=True)]
        self.check_points = np.array(list(product(*centres)))
        self._check_grads = [self._dpsi_dj(p) for p in self.check_points]
        self.determined = False
        self.midpoints: list[np.ndarray] = []  # of accepted increments, for coverage
        self._residual_sq = np.zeros(len(self.cols))  # a-priori prediction residuals
        self.updates = self.refused = 0
        self._R = R0.copy()
        self._history: list[tuple[np.ndarray, np.ndarray]] = []

    # ----- the model -------------------------------------------------------------------------
    def psi(self, j: np.ndarray) -> np.ndarray:
        """Monomials of the scaled joints, shape (..., K), of ``j`` (..., n_j) [rad] (the
        map's joints only)."""
        x = 2 * (np.asarray(j, dtype=float) - self.lo) / (self.hi - self.lo) - 1
        return np.stack([np.prod(x ** np.array(e), axis=-1) for e in self.exponents], axis=-1)

    def _dpsi_dj(self, j: np.ndarray) -> np.ndarray:
        """d psi / d j at ``j`` (n_j,), shape (K, n_j) [1/rad]."""
        x = 2 * (np.asarray(j, dtype=float) - self.lo) / (self.hi - self.lo) - 1
        G = np.zeros((len(self.exponents), len(self.rows)))
        for k, e in enumerate(self.exponents):
            for i, p in enumerate(e):
                if p:
                    d = list(e)
                    d[i] -= 1
                    G[k, i] = p * np.prod(x ** np.array(d)) * 2 / (self.hi - self.lo)[i]
        return G

    @property
    def theta(self) -> np.ndarray:
        """The model's coefficients Theta, shape (n_V, K) [rad]."""
        return self.model.theta

    def jacobian(self, j: np.ndarray) -> np.ndarray:
        """The model's ``M(j) = dV/dj`` at joints ``j`` (3,) [rad], shape (n_V, n_j)."""
        return self.theta @ self._dpsi_dj(np.asarray(j, dtype=float)[self.rows])

    def fit_R(self, theta: np.ndarray) -> np.ndarray:
        """Eq (5) fitted to the model ``theta`` over the region grid: ``cov(j, V) cov(V)^-1``,
        shape (n_j, n_V) [rad/rad]."""
        return (self._A @ theta.T) @ np.linalg.inv(theta @ self._B @ theta.T)

    @property
    def R(self) -> np.ndarray:
        """The learned map of eq (5), 3x3 (planar: zero j0 row and delta column) [rad/rad]."""
        return self._R.copy()

    def reset(self) -> None:
        """Forget the last frames (a new episode starts); the learned map stays."""
        self._history = []

    # ----- learning --------------------------------------------------------------------------
    def observe(self, joints: np.ndarray, e_V: np.ndarray) -> bool | None:
        """One frame's joint readings (3,) [rad] and ``e_V`` (n_V,) or (3,) [rad].

        Every ``lag`` frames the increment since ``lag`` frames ago goes to :meth:`update`.
        Returns that update's outcome (True accepted, False refused), None when no update
        was tried (between increments, a step too small, or a non-finite reading).
        """
        j = np.asarray(joints, dtype=float)
        e = np.asarray(e_V, dtype=float)[self.cols] if len(e_V) == 3 else np.asarray(e_V, dtype=float)
        if not (np.isfinite(j).all() and np.isfinite(e).all()):
            self._history = []  # an increment across a lost frame would mix two states
            return None
        self._history.append((j, e))
        if len(self._history) <= self.lag:
            return None
        (j_a, e_a), (j_b, e_b) = self._history[0], self._history[-1]
        self._history = [self._history[-1]]
        return self.update(j_a, j_b, e_b - e_a)

    def update(self, j_a: np.ndarray, j_b: np.ndarray, dV: np.ndarray) -> bool | None:
        """One increment from joints ``j_a`` to ``j_b`` (3,) [rad], ``dV`` (n_V,) [rad].

        Returns True when accepted, False when refused by the guards (counted in
        :attr:`refused`), None when the step is below ``min_step_deg``.
        """
        a, b = np.asarray(j_a, dtype=float)[self.rows], np.asarray(j_b, dtype=float)[self.rows]
        if np.max(np.abs(b - a)) < self.min_step:
            return None
        dV = np.asarray(dV, dtype=float)
        dpsi = self.psi(b) - self.psi(a)
        candidate = self.model.update(dpsi, dV)
        S = self.information + np.outer(dpsi, dpsi)
        w = np.linalg.eigvalsh(S)
        determined = self.determined or bool(w[0] > 0 and w[-1] / w[0] < self.max_information_condition)
        R_block = self.fit_R(candidate.theta) if determined else self._R[np.ix_(self.rows, self.cols)]
        ok = bool(np.isfinite(R_block).all()) and np.linalg.cond(R_block) < self.max_condition
        ok = ok and all(descends(theta @ G, R_block) for theta in (self.theta, candidate.theta)
                        for G in self._check_grads)
        if not ok:
            self.refused += 1
            return False
        self._residual_sq += (dV - self.theta @ dpsi) ** 2
        self.model, self.information, self.determined = candidate, S, determined
        self.dj_information += np.outer(b - a, b - a)
        self.midpoints.append(0.5 * (np.asarray(j_a, dtype=float) + np.asarray(j_b, dtype=float)))
        self.updates += 1
        self._R = np.zeros((3, 3))
        self._R[np.ix_(self.rows, self.cols)] = R_block
        return True


def learned_map(learner: OnlineForwardMap, start: CalibrationMap, **provenance) -> CalibrationMap:
    """The learner's R as a MAP.json map (mode ``online``, no intercept, like ``differential``).

    ``residual_rms_deg``: RMS of the a-priori prediction residual ``dV - Theta dpsi`` of the
    accepted increments (per visual coordinate); ``condition_number``: of the stacked dj of
    all accepted increments; ``coverage``: share of the region's 5-degree cells holding an
    increment's mid-point; ``samples``: accepted updates. ``provenance`` adds to
    ``{"source": "online", "start": start.provenance, ...}``.
    """
    n = max(learner.updates, 1)
    rms = np.zeros(3)
    rms[learner.cols] = np.degrees(np.sqrt(learner._residual_sq / n))
    w = np.linalg.eigvalsh(learner.dj_information)
    cond = float(np.sqrt(w[-1] / w[0])) if w[0] > 0 else math.inf
    j = np.array(learner.midpoints) if learner.midpoints else np.zeros((0, 3))
    camera = CameraParameters(**start.camera)
    return CalibrationMap(
        R=learner.R, C=None, R_px=R_pixels(learner.R, camera), mode="online", form=start.form,
        dims=learner.dims, robust=False, residual_rms_deg=rms, residual_space="visual",
        condition_number=cond if math.isfinite(cond) else 0.0, samples=learner.updates,
        coverage=coverage(j, learner.region) if len(j) else 0.0, region=learner.region,
        camera=dict(start.camera),
        provenance={"source": "online", "created_utc": now_utc(), "start": dict(start.provenance),
                    "updates": learner.updates, "refused": learner.refused,
                    "model": f"polynomial of degree {learner.degree} in the joints, "
                             f"{len(learner.exponents)} coefficients per visual coordinate",
                    "determined": learner.determined, **provenance})
