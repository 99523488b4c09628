"""Fitting the linear map of eq (5), ``j = R V + C``: from the model, and from run logs.

Two array-level fits, both plain least squares or, with a robust ``loss``, iteratively
:func:`scipy.optimize.least_squares` against tracker outliers:

* :func:`fit_R` -- eq (5) itself, ``j = R V + C`` (the model-based fit of Sec 2.4, and the
  ``absolute`` calibration from images plus camera angles);
* :func:`fit_mean_forward` -- ``dV = M dj`` without intercept over pairs of frames, whose
  inverse is R; :func:`fit_region_mean_forward` averages it over the region's cells (the
  ``differential`` calibration, which needs no camera angle).

Why the differential mode regresses dV on dj and not dj on dV: the noise sits in the image
measurements (dV), not in the encoders (dj). Least squares is unbiased for noise in the
regressand only; noise in the regressor (dV) attenuates the fitted slope. And the local
Jacobian ``dV/dj`` varies several-fold across the paper's region, so even without noise the
mean of the local inverses (what dj-on-dV estimates) is not the inverse of the mean map: it
lands far from the eq (5) fit, the inverse of the mean forward Jacobian close to it
(``tests/test_calibration.py::test_regressing_dj_on_dV_is_biased``; docs/decisions.md).

:func:`calibrate` turns a :class:`lvs.runtime.log.RunLog` into a
:class:`lvs.calibration.maps.CalibrationMap`; :func:`lvs.calibration.design.model_map` builds the
model-based map of Sec 2.4 in the same object.

Planar or 3-D (``dims``): the paper's level plane has j0 = 0 and R 2x2 from (gamma, theta)
to (j1, j2); with j0 in use R is 3x3 and delta enters. ``dims="auto"`` picks 3-D when the
logged j0 spans more than :data:`J0_SPREAD_3D_DEG` degrees. Either way the stored R is 3x3
(planar: zero j0 row and zero delta column, as eq 6 writes it).
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from lvs.calibration.maps import PAPER_REGION, REGION_3D, CalibrationMap, now_utc, region_from_deg
from lvs.model.binocular import Form, T_matrix, binocular_error, binocular_from_image
from lvs.model.camera import CameraParameters, normalise_features
from lvs.runtime.log import RunLog, package_version

__all__ = ["LinearFit", "CalibrationError", "CalibrationWarning", "fit_R", "fit_mean_forward",
           "fit_region_mean_forward",
           "absolute_samples", "differential_samples", "choose_dims", "coverage", "R_pixels",
           "calibrate", "MIN_SAMPLES", "J0_SPREAD_3D_DEG", "Loss"]

Loss = Literal["linear", "soft_l1", "huber", "cauchy", "arctan"]
Mode = Literal["absolute", "differential"]
Dims = Literal["auto", "planar", "3d"]

MIN_SAMPLES = 20
"""Fewest usable samples (frames, or frame pairs) a calibration accepts."""
J0_SPREAD_3D_DEG = 1.0
"""``dims="auto"``: a logged j0 spread above this many degrees means a 3-D fit."""
MIN_SPREAD_DEG = 1.0
"""Each joint the fit determines must span at least this many degrees."""
MAX_CONDITION = 1e4
"""Largest accepted condition number of the (centred) design matrix."""
COVERAGE_CELL_DEG = 5.0
MIN_COVERAGE = 0.25
"""Smallest share of the region's cells the data must reach (a single servo path reaches a
few cells along one curve and gives an R tens of % off); below it ``calibrate`` refuses
unless forced."""
DEFAULT_LAG = 5
"""Frames between the two frames of a differential pair (1/6 s at 30 Hz)."""

# Which joints (rows of R) and binocular coordinates (columns) each kind of fit uses.
FIT_JOINTS = {"planar": [1, 2], "3d": [0, 1, 2]}
FIT_VISUAL = {"planar": [0, 1], "3d": [0, 1, 2]}
_NAMES_J = ("j0", "j1", "j2")


class CalibrationError(ValueError):
    """Data from which R cannot be determined (too few samples, no spread, all invalid)."""


class CalibrationWarning(UserWarning):
    """Data that ``calibrate(..., force=True)`` fits although it would otherwise refuse it."""


@dataclass(frozen=True)
class LinearFit:
    """Result of :func:`fit_R` or :func:`fit_mean_forward`.

    Attributes
    ----------
    R : ndarray, shape (n_out, n_in)
        Fitted matrix (eq 5: binocular coordinates -> joint angles; forward fit: M).
    C : ndarray, shape (n_out,)
        Intercept (zeros for a fit without intercept).
    rms : ndarray, shape (n_out,)
        Root-mean-square residual per output over all samples (outliers included).
    condition_number : float
        Condition number of the design matrix (centred when there is an intercept);
        large: R poorly determined.
    samples : int
    """

    R: np.ndarray
    C: np.ndarray
    rms: np.ndarray
    condition_number: float
    samples: int


def _fit_linear(X: np.ndarray, Y: np.ndarray, intercept: bool, loss: str,
                f_scale: float | None, scale_factor: float) -> LinearFit:
    """``Y = X B^T + c`` by least squares; robust losses per output by least_squares."""
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y):
        raise ValueError(f"need X (N, n) and Y (N, m) with the same N; got {X.shape}, {Y.shape}")
    A = np.column_stack([X, np.ones(len(X))]) if intercept else X
    sol, *_ = np.linalg.lstsq(A, Y, rcond=None)  # (n[+1], m)
    if loss != "linear":
        from scipy.optimize import least_squares  # imported here: 0.2 s, for robust fits only

        for i in range(Y.shape[1]):
            p = sol[:, i]
            # Two passes at the residual's own robust scale move the start away from what
            # outliers did to least squares; the last pass sets the scale to scale_factor
            # robust deviations (wider: only gross outliers keep a reduced weight).
            for factor in (1.0, 1.0, scale_factor):
                r = A @ p - Y[:, i]
                mad = 1.4826 * float(np.median(np.abs(r - np.median(r))))
                scale = f_scale or max(factor * mad, 1e-12)
                p = least_squares(lambda q, i=i: A @ q - Y[:, i], p, jac=lambda q: A, loss=loss,
                                  f_scale=scale, method="trf", x_scale="jac").x
            sol[:, i] = p
    resid = A @ sol - Y
    design = X - X.mean(axis=0) if intercept else X
    cond = float(np.linalg.cond(design)) if len(X) >= X.shape[1] else math.inf
    C = sol[-1] if intercept else np.zeros(Y.shape[1])
    n_in = X.shape[1]
    return LinearFit(R=sol[:n_in].T.copy(), C=np.array(C, dtype=float),
                     rms=np.sqrt(np.mean(resid**2, axis=0)), condition_number=cond,
                     samples=len(X))


def fit_R(V: np.ndarray, j: np.ndarray, *, loss: Loss = "linear", f_scale: float | None = None,
          scale_factor: float = 1.0) -> LinearFit:
    """Fit eq (5), ``j = R V + C``.

    Parameters
    ----------
    V : array_like, shape (N, n_V)
        Binocular coordinates (for the paper's level-plane fit, (gamma, theta)) [rad].
    j : array_like, shape (N, n_j)
        Joint angles [rad] (level plane: (j1, j2)).
    loss : {"linear", "soft_l1", "huber", "cauchy", "arctan"}
        ``"linear"``: ordinary least squares. Otherwise the robust loss of
        :func:`scipy.optimize.least_squares`, started from least squares, with ``f_scale``.
    f_scale : float, optional
        Inlier residual scale [rad]; default: from the residual's robust deviation
        (1.4826 MAD), re-estimated over three passes, the last at ``scale_factor`` deviations.
    scale_factor : float
        Default 1: tracker outliers sit in the regressor V here, with high leverage, and
        only a tight redescending loss (cauchy) keeps them from tilting R.

    Returns
    -------
    LinearFit
        ``R`` (n_j, n_V), ``C`` (n_j,), ``rms`` (n_j,) [rad].
    """
    return _fit_linear(V, j, True, loss, f_scale, scale_factor)


def fit_mean_forward(dj: np.ndarray, dV: np.ndarray, *, loss: Loss = "linear",
                     f_scale: float | None = None, scale_factor: float = 5.0) -> LinearFit:
    """Fit the mean forward map ``dV = M dj`` (no intercept) over pairs of frames.

    ``R = M^-1`` (pseudo-inverse when not square) is then the differential estimate of
    eq (5)'s R. See the module docstring for why dV is the regressand.

    Parameters
    ----------
    dj : array_like, shape (N, n_j)
        Joint differences between the two frames of each pair [rad].
    dV : array_like, shape (N, n_V)
        Binocular differences of the hand between the same frames [rad].
    loss, f_scale
        As for :func:`fit_R` (``f_scale`` in rad of visual angle).
    scale_factor : float
        Default 5: outliers sit in the regressand dV, far out; a wide scale down-weights
        them and leaves the weighting of the ordinary pairs (whose residual is partly the
        map's variation over the region) near that of least squares.

    Returns
    -------
    LinearFit
        ``R`` is M, shape (n_V, n_j); ``C`` zeros; ``rms`` (n_V,) [rad].
    """
    return _fit_linear(dj, dV, False, loss, f_scale, scale_factor)


def fit_region_mean_forward(dj: np.ndarray, dV: np.ndarray, j_mid: np.ndarray, *,
                            loss: Loss = "linear", cell_deg: float = COVERAGE_CELL_DEG,
                            max_cell_condition: float = 30.0) -> LinearFit:
    """The forward map ``dV = M dj`` averaged uniformly over the region, not over the recording.

    ``M = mean_c M_c``: :func:`fit_mean_forward` in each ``cell_deg`` cell of the pairs'
    mid-point joints ``j_mid`` (cells with at least ``3 n_j`` pairs whose directions are
    spread, condition number below ``max_cell_condition``), then the plain mean over those
    cells. A pooled fit weights each place by the time the exploration spent there and by
    the directions it moved in there (an arm that always leaves a corner diagonally couples
    the columns), and R = M^-1 amplifies an error of M by R's condition number (~20 on
    the paper's region). The cell mean is the closer of the two to the region-mean Jacobian
    on ``lvs record``'s default raster (``tests/test_record_fit.py``; docs/decisions.md); on
    random waypoints both depend on the draw, because a cell crossed in few directions
    determines its map poorly. Falls back to the pooled fit when fewer than four cells
    qualify.

    Returns
    -------
    LinearFit
        ``R`` is M (n_V, n_j); ``rms`` the pooled residual of that M [rad]; condition
        number and samples of the pooled pairs.
    """
    dj, dV, j_mid = (np.asarray(a, dtype=float) for a in (dj, dV, j_mid))
    pooled = fit_mean_forward(dj, dV, loss=loss)
    cell = np.floor((j_mid - j_mid.min(axis=0)) / math.radians(cell_deg)).astype(int)
    _, label = np.unique(cell, axis=0, return_inverse=True)
    label = label.ravel()
    local = []
    for c in range(label.max() + 1 if len(label) else 0):
        m = label == c
        if m.sum() >= 3 * dj.shape[1] and np.linalg.cond(dj[m]) < max_cell_condition:
            local.append(fit_mean_forward(dj[m], dV[m], loss=loss).R)
    if len(local) < 4:
        return pooled
    M = np.mean(local, axis=0)
    rms = np.sqrt(np.mean((dj @ M.T - dV) ** 2, axis=0))
    return LinearFit(R=M, C=np.zeros(dV.shape[1]), rms=rms,
                     condition_number=pooled.condition_number, samples=pooled.samples)


# ----- from a run log to samples ------------------------------------------------------------------
def R_pixels(R: np.ndarray, camera: CameraParameters) -> np.ndarray:
    """``R_px = R T`` of eq (8) for pixel features ``I - I_d`` [px], shape (n, 4) [rad/px].

    ``T`` is :func:`lvs.model.binocular.T_matrix` on normalised coordinates, divided per
    column by the focal length in pixels (px for u, py for v; ``T_matrix(px)`` when square).
    A planar R, shape (n, 2), uses T's (gamma, theta) rows; a 3-D R, shape (n, 3), all three.
    """
    R = np.asarray(R, dtype=float)
    scale = np.diag([1 / camera.px, 1 / camera.px, 1 / camera.py, 1 / camera.py])
    return R @ T_matrix(1.0)[: R.shape[1]] @ scale


def _hand(log: RunLog, features: str) -> tuple[np.ndarray, np.ndarray]:
    if features not in ("raw", "smooth"):
        raise ValueError(f"features must be 'raw' or 'smooth', got {features!r}")
    if len(log) == 0:
        raise CalibrationError(f"log {log.path}: has no frames; nothing to calibrate from")
    valid = log.hand_valid.copy()
    if not valid.any():
        raise CalibrationError(f"log {log.path}: the hand is invalid in every one of its {len(log)} "
                               f"frames; check the tracker (lvs track) and re-record")
    I = normalise_features(log.data[f"hand_{features}"], log.camera)
    valid &= np.isfinite(I).all(axis=1)
    return I, valid


def absolute_samples(log: RunLog, form: Form = "atan",
                     features: str = "raw") -> tuple[np.ndarray, np.ndarray, bool]:
    """Eq (4) binocular coordinates of the hand and the joints of each valid frame.

    Uses the logged camera angles when every valid frame has them; without them the
    cameras must never have moved (then V lacks the constant camera angles, which the
    intercept C absorbs).

    Returns
    -------
    V : ndarray, shape (N, 3) [rad]
    j : ndarray, shape (N, 3) [rad]
    angles_measured : bool
    """
    I, valid = _hand(log, features)
    alpha = log.camera_angles
    measured = bool(np.isfinite(alpha[valid]).all())
    if not measured and log.cameras_moving.any():
        raise CalibrationError(
            f"log {log.path}: the cameras moved but their angles are not logged in every frame; "
            f"absolute mode needs them: use --mode differential")
    V = binocular_from_image(I[valid], alpha[valid] if measured else None, form)
    return V, log.joints[valid], measured


def differential_samples(log: RunLog, form: Form = "atan", features: str = "raw",
                         lag: int = DEFAULT_LAG) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Differences of the hand's binocular coordinates and of the joints, frame k to k+lag.

    A pair is used when the hand is valid in both frames and the cameras were not
    commanded to move in any interval from k-1 (one interval of settling) to k+lag; the
    camera angles then cancel in ``binocular_error`` of the two frames (eq 4). A lag of a
    few frames multiplies the signal dV while the image noise stays the same; the local
    Jacobian barely changes over it.

    Returns
    -------
    dV : ndarray, shape (N, 3) [rad]
    dj : ndarray, shape (N, 3) [rad]
    j_mid : ndarray, shape (N, 3), joints at the middle of each pair [rad] (for coverage)
    """
    if not (isinstance(lag, (int, np.integer)) and lag >= 1):
        raise ValueError(f"lag must be a positive number of frames, got {lag!r}")
    I, valid = _hand(log, features)
    n = len(log)
    k = np.arange(max(n - lag, 0))
    moved = np.concatenate([[0], np.cumsum(log.cameras_moving)])
    still = moved[k + lag] - moved[np.maximum(k - 1, 0)] == 0
    k = k[still & valid[k] & valid[k + lag]]
    if len(k) == 0:
        raise CalibrationError(
            f"log {log.path}: no pair of frames {lag} apart has the hand valid in both and the "
            f"cameras still in between; record with the cameras held still between re-pointings")
    dV = binocular_error(I[k + lag], I[k], form)
    dj = log.joints[k + lag] - log.joints[k]
    return dV, dj, 0.5 * (log.joints[k + lag] + log.joints[k])


def choose_dims(j: np.ndarray, dims: Dims = "auto") -> str:
    """``"planar"`` or ``"3d"``: from the flag, or (auto) from the spread of j0."""
    spread = math.degrees(float(np.ptp(j[:, 0]))) if len(j) else 0.0
    if dims == "auto":
        return "3d" if spread > J0_SPREAD_3D_DEG else "planar"
    if dims not in ("planar", "3d"):
        raise ValueError(f"dims must be 'auto', 'planar' or '3d', got {dims!r}")
    return dims


def coverage(j: np.ndarray, region: np.ndarray, cell_deg: float = COVERAGE_CELL_DEG) -> float:
    """Share (0..1) of the region's cells of ``cell_deg`` degrees that hold a sample.

    Only joints whose range in ``region`` is non-zero are binned.
    """
    region = np.asarray(region, dtype=float)
    axes = [i for i in range(3) if region[i, 1] > region[i, 0]]
    if not axes:
        return 1.0
    counts = [max(1, int(math.ceil(math.degrees(region[i, 1] - region[i, 0]) / cell_deg - 1e-9)))
              for i in axes]
    lo, hi = region[axes, 0], region[axes, 1]
    inside = np.all((j[:, axes] >= lo - 1e-9) & (j[:, axes] <= hi + 1e-9), axis=1)
    cell = np.floor((j[inside][:, axes] - lo) / (hi - lo) * counts).astype(int)
    cell = np.clip(cell, 0, np.array(counts) - 1)  # a hair outside an edge: the edge's cell
    return len({tuple(c) for c in cell}) / float(np.prod(counts))


def _check_spread(j: np.ndarray, joints: list[int], where: str) -> None:
    for i in joints:
        spread = math.degrees(float(np.ptp(j[:, i])))
        if spread < MIN_SPREAD_DEG:
            raise CalibrationError(
                f"{where}: joint {_NAMES_J[i]} spans only {spread:.2g} deg (need {MIN_SPREAD_DEG:g}); "
                f"R is undetermined: record a motion that covers the region")
    jc = j[:, joints] - j[:, joints].mean(axis=0)
    cond = float(np.linalg.cond(jc))
    if not cond < MAX_CONDITION:
        raise CalibrationError(
            f"{where}: the joints moved along one line only (condition number {cond:.3g}); "
            f"R is undetermined: record a motion that moves every joint independently")


def _log_region(log: RunLog, dims: str) -> np.ndarray:
    """The region the log says it explored (``lvs record``), else the paper's for ``dims``."""
    extra = log.meta.get("extra")
    if isinstance(extra, dict) and "region_deg" in extra:
        try:
            return region_from_deg(extra["region_deg"])
        except ValueError:
            pass
    return REGION_3D if dims == "3d" else PAPER_REGION


def _refuse(message: str, force: bool) -> None:
    """Raise :class:`CalibrationError`, or with ``force`` warn (:class:`CalibrationWarning`)."""
    if not force:
        raise CalibrationError(f"{message}, or --force to fit it anyway")
    warnings.warn(message, CalibrationWarning, stacklevel=3)


def _embed(block: np.ndarray, rows: list[int], cols: list[int]) -> np.ndarray:
    out = np.zeros((3, 3))
    out[np.ix_(rows, cols)] = block
    return out


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def calibrate(log: RunLog, mode: Mode = "absolute", form: Form = "atan", *, robust: bool = False,
              loss: Loss | None = None, dims: Dims = "auto", features: str = "raw",
              lag: int = DEFAULT_LAG, force: bool = False) -> CalibrationMap:
    """Learn R (and C) of eq (5) from a run log.

    Parameters
    ----------
    log : RunLog
    mode : {"absolute", "differential"}
        ``absolute``: :func:`fit_R` on eq (4) coordinates of every valid frame (camera angles
        measured, or cameras fixed). ``differential``: ``R = M^+`` from
        :func:`fit_region_mean_forward` over still pairs of frames; no camera angle, no
        intercept.
    form : {"atan", "linear"}
        Image part of eq (4): exact arctangent, or the paper's linear approximation.
    robust : bool
        Use ``loss`` instead of plain least squares.
    loss : {"cauchy", "soft_l1", "huber", "arctan"}, optional
        Robust loss; default cauchy for ``absolute`` and soft_l1 for ``differential``. The
        absolute mode needs a redescending loss because a tracker outlier sits in its
        regressor V (a 20 px jump is ~0.1 rad of V, ~100 deg of joint residual) and the
        linearly growing soft_l1 / huber losses still let such high-leverage samples pull R.
        In the differential mode the outliers sit in dV, and soft_l1 at a wide scale disturbs
        the ordinary pairs least (docs/decisions.md has the comparison).
    dims : {"auto", "planar", "3d"}
    features : {"raw", "smooth"}
        Which hand features of the log to use (raw: the smoother lags while the arm moves).
    lag : int
        Differential mode: frames between the two frames of a pair.
    force : bool
        Fit data that is refused otherwise (coverage below :data:`MIN_COVERAGE`, a planar
        fit of data whose j0 moves), with a :class:`CalibrationWarning` for each.

    Raises
    ------
    CalibrationError
        No frames, hand never valid, fewer than :data:`MIN_SAMPLES` samples, a joint the fit
        needs spanning less than :data:`MIN_SPREAD_DEG`, or an ill-conditioned design; unless
        ``force``: coverage below :data:`MIN_COVERAGE` (a single servo path), or
        ``dims="planar"`` on data whose j0 spans more than :data:`J0_SPREAD_3D_DEG`.
    """
    if mode not in ("absolute", "differential"):
        raise ValueError(f"mode must be 'absolute' or 'differential', got {mode!r}")
    where = f"log {log.path}"
    if mode == "absolute":
        V, j, measured = absolute_samples(log, form, features)
        X, J = V, j
    else:
        dV, dj, j = differential_samples(log, form, features, lag)
        measured = False
    d = choose_dims(j, dims)
    if len(j) < MIN_SAMPLES:
        what = "frames" if mode == "absolute" else "frame pairs"
        raise CalibrationError(f"{where}: only {len(j)} usable {what}, need at least {MIN_SAMPLES}")
    rows, cols = FIT_JOINTS[d], FIT_VISUAL[d]
    _check_spread(j, rows, where)
    region = _log_region(log, d)
    share = coverage(j, region)
    j0_spread = math.degrees(float(np.ptp(j[:, 0])))
    if d == "planar" and j0_spread > J0_SPREAD_3D_DEG:
        _refuse(f"{where}: j0 spans {j0_spread:.1f} deg, but a planar fit holds j0 at its mean and "
                f"leaves delta out (joint residuals of degrees); use --dims 3d or auto", force)
    if share < MIN_COVERAGE:
        _refuse(f"{where}: the data reach only {100 * share:.0f} % of the region's "
                f"{COVERAGE_CELL_DEG:g}-deg cells (need {100 * MIN_COVERAGE:.0f} %; a single servo "
                f"path gives an R tens of % off); record an exploration with lvs record", force)
    used_loss = (loss or ("cauchy" if mode == "absolute" else "soft_l1")) if robust else "linear"
    rms = np.zeros(3)
    if mode == "absolute":
        fit = fit_R(X[:, cols], J[:, rows], loss=used_loss)
        R = _embed(fit.R, rows, cols)
        C = np.zeros(3)
        C[rows] = fit.C
        held = [i for i in range(3) if i not in rows]
        C[held] = np.mean(J[:, held], axis=0)  # the planar fit's j0: held where it was
        rms[rows] = fit.rms
        space = "joint"
    else:
        fit = fit_region_mean_forward(dj[:, rows], dV[:, cols], j[:, rows], loss=used_loss)
        R = _embed(np.linalg.pinv(fit.R), rows, cols)
        C = None
        rms[cols] = fit.rms
        space = "visual"
    if not (fit.condition_number < MAX_CONDITION) or not np.isfinite(R).all():
        raise CalibrationError(
            f"{where}: the data's spread leaves R undetermined (condition number {fit.condition_number:.3g}"
            f" > {MAX_CONDITION:g}); record a motion that moves every joint independently")
    provenance = {"source": "log", "log_path": log.path, "created_utc": now_utc(),
                  "package_version": package_version(), "log_kind": log.meta.get("kind"),
                  "log_seed": log.meta.get("seed"), "features": features,
                  "loss": used_loss, "camera_angles_measured": measured}
    if log.path:
        provenance["log_sha256"] = _sha256(log.path)
    camera = log.camera
    return CalibrationMap(
        R=R, C=C, R_px=R_pixels(R, camera), mode=mode, form=form, dims=d, robust=robust,
        residual_rms_deg=np.degrees(rms), residual_space=space,
        condition_number=fit.condition_number, samples=fit.samples, coverage=share,
        region=region, camera=dict(log.meta["camera"]), provenance=provenance)
