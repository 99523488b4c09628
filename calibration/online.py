"""R of eq (5) learned online, from the increments the servo loop sees.

The target is still, so between two frames the change of the hand-target difference in
binocular coordinates is the hand's own change, whatever the cameras do (their angles
cancel in eq 4, see :func:`vision.binocular.binocular_error`):

    dV = e_V(k) - e_V(k - lag) = M(j) dj,        dj = j(k) - j(k - lag)        (eq 9, discrete)

with M(j) the Jacobian from joints to binocular coordinates. As in the differential
calibration (:mod:`calibration.fit`), the *forward* map is estimated (the noise sits in dV,
the regressand) and its inverse is R: ``R = M^-1``. Regressing dj on dV instead would be
biased by tens of percent on the paper's region.

M varies several-fold over the region and servo paths crowd their samples near their ends,
so one estimate over all steps weights the region by where the paths dwell (9-10 % off after
20 episodes in the issue's kinematic check). Here the region is cut into ``cells`` x ``cells``
cells (per joint that moves); each cell c keeps its own estimate M_c, started at the start
map's ``M_0 = R_0^-1``, and its information ``S_c = sum dj dj^T``. A cell counts once it has
been crossed in directions spread enough to determine its map,
``cond(S_c) < max_cell_condition^2`` (the condition number of its stacked dj below
``max_cell_condition``, as in :func:`calibration.fit.fit_region_mean_forward`); the map used
is the plain mean over the cells that count, ``M = mean_c M_c`` (``M_0`` while none does),
which weights the region evenly, not by where the paths dwell. A servo path crosses a cell
nearly straight: without the test, the start map's error would stay in the directions no
path has crossed yet.

Two estimators of a cell, both pure functions with a small state object:

* recursive least squares (:func:`rls_update`, :class:`RLSCell`), the exact least-squares
  solution of all increments of the cell with the prior ``M_0`` weighted by ``P_0^-1``;
* Broyden's secant update (:func:`broyden_update`, :class:`BroydenCell`), the estimator of
  uncalibrated visual servoing (Jagersand), which corrects M only along the last step.

Guards (eq 12): an update is refused, and counted, when the R' it gives would be
ill-conditioned (``cond R' > max_condition``) or would flip the law's descent, for the map
as it was before the update, for the local map of any cell that counts, or for the updated
cell's own (which may not count yet): when
``M_c R' + (M_c R')^T`` is not positive definite for such an M_c (then
``dU/dt = -lambda e_V^T M_c R' e_V`` is positive for some e_V there). The new mean itself
cannot be the judge: ``M' R' = I`` by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from calibration.fit import R_pixels, coverage
from calibration.maps import CalibrationMap, now_utc
from vision.camera import CameraParameters

__all__ = ["rls_update", "broyden_update", "descends", "RLSCell", "BroydenCell", "ESTIMATORS",
           "OnlineForwardMap", "FIT_ROWS_COLS", "learned_map"]

#: (joints = rows of R, visual coordinates = columns of R) that a planar or a 3-D map uses.
FIT_ROWS_COLS = {"planar": ([1, 2], [0, 1]), "3d": ([0, 1, 2], [0, 1, 2])}


def rls_update(M: np.ndarray, P: np.ndarray, dj: np.ndarray, dV: np.ndarray,
               forgetting: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """One recursive-least-squares step for ``dV = M dj`` (every row of M shares the regressor).

    ``k = P dj / (mu + dj^T P dj)``, ``M' = M + (dV - M dj) k^T``, ``P' = (P - k dj^T P) / mu``
    with forgetting factor ``mu`` (1: all increments weigh alike).

    Parameters
    ----------
    M : ndarray, shape (n_V, n_j)
    P : ndarray, shape (n_j, n_j)
        Covariance of the regression (inverse of the information ``P_0^-1 + sum dj dj^T``).
    dj : ndarray, shape (n_j,) [rad]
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
class RLSCell:
    """Recursive least squares of one cell: ``M`` (n_V, n_j) and its covariance ``P``."""

    M: np.ndarray
    P: np.ndarray
    forgetting: float = 1.0

    @classmethod
    def start(cls, M0: np.ndarray, prior_weight: float) -> RLSCell:
        """Prior ``M0`` worth the information ``prior_weight I`` [rad^2] (``P_0 = I / w``)."""
        n = M0.shape[1]
        return cls(np.array(M0, dtype=float), np.eye(n) / prior_weight)

    def update(self, dj: np.ndarray, dV: np.ndarray) -> RLSCell:
        """:func:`rls_update`; returns the new cell, this one unchanged."""
        M, P = rls_update(self.M, self.P, dj, dV, self.forgetting)
        return RLSCell(M, P, self.forgetting)


@dataclass(frozen=True)
class BroydenCell:
    """Broyden's secant estimate of one cell, step ``alpha`` (:func:`broyden_update`)."""

    M: np.ndarray
    alpha: float = 0.5

    @classmethod
    def start(cls, M0: np.ndarray, prior_weight: float) -> BroydenCell:
        """Start at ``M0`` (Broyden keeps no weight of its prior; ``prior_weight`` unused)."""
        return cls(np.array(M0, dtype=float))

    def update(self, dj: np.ndarray, dV: np.ndarray) -> BroydenCell:
        """:func:`broyden_update`; returns the new cell."""
        return BroydenCell(broyden_update(self.M, dj, dV, self.alpha), self.alpha)


#: ``--method`` name -> cell estimator.
ESTIMATORS = {"rls": RLSCell, "broyden": BroydenCell}


class OnlineForwardMap:
    """The forward map ``dV = M dj`` learned from a servo loop's increments, per region cell.

    Feed it every control period with :meth:`observe` (joints and e_V of that frame); call
    :meth:`reset` between episodes (no increment spans two episodes). :attr:`R` is the map a
    law uses: ``R = (mean_c M_c)^-1`` embedded 3x3.

    Parameters
    ----------
    R0 : array_like, shape (3, 3)
        Start map of eq (5) [rad/rad] (its fitted block must be invertible).
    region : array_like, shape (3, 2)
        (low, high) of j0, j1, j2 [rad] over which the cells are laid; increments whose
        mid-point lies outside go to the nearest cell.
    dims : {"planar", "3d"}
        Planar: M is (gamma, theta) from (j1, j2); 3-D: all three.
    estimator : RLSCell or BroydenCell (the class)
    cells : int
        Cells per joint that moves (3: the 3 x 3 cells of the paper's plane).
    lag : int
        Frames between the two ends of an increment.
    min_step_deg : float
        Increments with every ``|dj|`` below this are skipped (they carry noise, not M).
    prior_weight : float
        RLS: information of the start map, ``P_0 = I / prior_weight`` [rad^2] (equal to that
        of ``prior_weight / s^2`` steps of size s).
    max_condition : float
        Largest accepted condition number of R's block.
    max_cell_condition : float
        A cell counts in the mean once the condition number of its stacked dj is below this.
    """

    def __init__(self, R0: np.ndarray, region: np.ndarray, dims: str = "planar",
                 estimator=RLSCell, cells: int = 3, lag: int = 3, min_step_deg: float = 0.05,
                 prior_weight: float = 1e-5, max_condition: float = 200.0,
                 max_cell_condition: float = 10.0) -> None:
        if dims not in FIT_ROWS_COLS:
            raise ValueError(f"dims must be 'planar' or '3d', got {dims!r}")
        if not (isinstance(cells, int) and cells >= 1 and isinstance(lag, int) and lag >= 1):
            raise ValueError(f"cells and lag must be positive whole numbers, got {cells}, {lag}")
        if not (prior_weight > 0 and max_condition > 1 and min_step_deg >= 0):
            raise ValueError("prior_weight > 0, max_condition > 1 and min_step_deg >= 0 are needed")
        self.rows, self.cols = FIT_ROWS_COLS[dims]
        self.dims = dims
        R0 = np.asarray(R0, dtype=float)
        block = R0[np.ix_(self.rows, self.cols)]
        if R0.shape != (3, 3) or not np.isfinite(R0).all() or np.linalg.cond(block) > max_condition:
            raise ValueError(f"the start map's R block must be finite with condition number under "
                             f"{max_condition:g}, got {np.linalg.cond(block):.3g}")
        self.region = np.asarray(region, dtype=float)
        self.axes = [i for i in self.rows if self.region[i, 1] > self.region[i, 0]]
        self.n_cells = cells
        self.lag, self.min_step = lag, math.radians(min_step_deg)
        self.max_condition = max_condition
        self.max_cell_condition = max_cell_condition
        self.M0 = np.linalg.inv(block)
        shape = (cells,) * len(self.axes)
        self.cells = {idx: estimator.start(self.M0, prior_weight) for idx in np.ndindex(*shape)}
        n = len(self.rows)
        self.information = {idx: np.zeros((n, n)) for idx in self.cells}
        self.counted: set[tuple[int, ...]] = set()
        self.midpoints: list[np.ndarray] = []  # of accepted increments, for coverage
        self._residual_sq = np.zeros(len(self.cols))  # a-priori prediction residuals
        self.updates = self.refused = 0
        self._R = R0.copy()
        self._history: list[tuple[np.ndarray, np.ndarray]] = []

    # ----- state -----------------------------------------------------------------------------
    @property
    def M(self) -> np.ndarray:
        """``mean_c M_c`` over the cells that count (``M_0`` if none), shape (n_V, n_j)."""
        return self._mean(self.cells, self.counted)

    def _mean(self, cells: dict, counted: set) -> np.ndarray:
        return np.mean([cells[c].M for c in counted], axis=0) if counted else self.M0

    def _counts(self, S: np.ndarray) -> bool:
        w = np.linalg.eigvalsh(S)
        return bool(w[0] > 0 and w[-1] / w[0] < self.max_cell_condition ** 2)

    @property
    def R(self) -> np.ndarray:
        """The learned map of eq (5), 3x3 (planar: zero j0 row and delta column) [rad/rad]."""
        return self._R.copy()

    def reset(self) -> None:
        """Forget the last frames (a new episode starts); the learned map stays."""
        self._history = []

    def cell_of(self, j: np.ndarray) -> tuple[int, ...]:
        """Index of the cell holding joints ``j`` (3,) [rad] (the nearest one when outside)."""
        lo, hi = self.region[self.axes, 0], self.region[self.axes, 1]
        idx = np.floor((np.asarray(j, dtype=float)[self.axes] - lo) / (hi - lo) * self.n_cells)
        return tuple(int(i) for i in np.clip(idx, 0, self.n_cells - 1))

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
        return self.update(j_b - j_a, e_b - e_a, 0.5 * (j_a + j_b))

    def update(self, dj: np.ndarray, dV: np.ndarray, j_mid: np.ndarray) -> bool | None:
        """One increment: ``dj`` (3,) [rad], ``dV`` (n_V,) [rad], at joints ``j_mid`` (3,).

        Returns True when accepted, False when refused by the guards (counted in
        :attr:`refused`), None when the step is below ``min_step_deg``.
        """
        d = np.asarray(dj, dtype=float)[self.rows]
        if np.max(np.abs(d)) < self.min_step:
            return None
        c = self.cell_of(j_mid)
        candidate = self.cells[c].update(d, np.asarray(dV, dtype=float))
        cells = {**self.cells, c: candidate}
        S = self.information[c] + np.outer(d, d)
        counted = self.counted | {c} if self._counts(S) else self.counted
        M = self._mean(cells, counted)
        ok = np.isfinite(M).all() and np.linalg.cond(M) < self.max_condition
        if ok:
            R_block = np.linalg.inv(M)
            ok = descends(self.M, R_block) and all(descends(cells[v].M, R_block)
                                                   for v in counted | {c})
        if not ok:
            self.refused += 1
            return False
        self._residual_sq += (np.asarray(dV, dtype=float) - self.cells[c].M @ d) ** 2
        self.cells, self.counted = cells, counted
        self.information[c] = S
        self.midpoints.append(np.asarray(j_mid, dtype=float))
        self.updates += 1
        self._R = np.zeros((3, 3))
        self._R[np.ix_(self.rows, self.cols)] = R_block
        return True


def learned_map(learner: OnlineForwardMap, start: CalibrationMap, **provenance) -> CalibrationMap:
    """The learner's R as a MAP.json map (mode ``online``, no intercept, like ``differential``).

    ``residual_rms_deg``: RMS of the a-priori prediction residual ``dV - M_c dj`` of the
    accepted increments (per visual coordinate); ``condition_number``: of the stacked dj of
    all accepted increments; ``coverage``: share of the region's 5-degree cells holding an
    increment's mid-point; ``samples``: accepted updates. ``provenance`` adds to
    ``{"source": "online", "start": start.provenance, ...}``.
    """
    n = max(learner.updates, 1)
    rms = np.zeros(3)
    rms[learner.cols] = np.degrees(np.sqrt(learner._residual_sq / n))
    S = sum(learner.information.values())
    w = np.linalg.eigvalsh(S)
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
                    "cells_counted": len(learner.counted), **provenance})
