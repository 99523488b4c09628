"""Least-squares fit of the linear map of eq (5), ``j = R V + C``.

The pure function :func:`fit_R` is the one place eq (5) is fitted; the model-based
fit of the paper's Sec 2.4 (``lvs analyze geometry``) and the calibration from logged
images (``lvs calibrate``) both call it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LinearFit", "fit_R"]


@dataclass(frozen=True)
class LinearFit:
    """Result of :func:`fit_R`.

    Attributes
    ----------
    R : ndarray, shape (n_j, n_V)
        Map from binocular coordinates to joint angles [rad/rad].
    C : ndarray, shape (n_j,)
        Intercept [rad].
    rms : ndarray, shape (n_j,)
        Root-mean-square residual per joint [rad].
    condition_number : float
        Condition number of the centred design matrix (large: R poorly determined).
    samples : int
    """

    R: np.ndarray
    C: np.ndarray
    rms: np.ndarray
    condition_number: float
    samples: int


def fit_R(V: np.ndarray, j: np.ndarray) -> LinearFit:
    """Fit eq (5), ``j = R V + C``, by ordinary least squares.

    Parameters
    ----------
    V : array_like, shape (N, n_V)
        Binocular coordinates (for the paper's level-plane fit, (gamma, theta)) [rad].
    j : array_like, shape (N, n_j)
        Joint angles [rad] (level plane: (j1, j2)).

    Returns
    -------
    LinearFit
    """
    V = np.asarray(V, dtype=float)
    j = np.asarray(j, dtype=float)
    if V.ndim != 2 or j.ndim != 2 or len(V) != len(j):
        raise ValueError(f"fit_R needs V (N, n) and j (N, m) with the same N; got {V.shape}, {j.shape}")
    A = np.column_stack([V, np.ones(len(V))])
    sol, *_ = np.linalg.lstsq(A, j, rcond=None)
    resid = A @ sol - j
    Vc = V - V.mean(axis=0)
    return LinearFit(R=sol[:-1].T, C=sol[-1], rms=np.sqrt(np.mean(resid**2, axis=0)),
                     condition_number=float(np.linalg.cond(Vc)), samples=len(V))
