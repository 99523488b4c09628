"""Analytic arm kinematics, eq (1) of the paper, in pure numpy.

Joints ``j = (j0, j1, j2)`` [rad]: j0 turns the arm plane about the lateral x axis,
j1 is the shoulder and j2 the elbow. Hand position in Sigma_0 (x lateral, y down,
z forward) [m]. Every function broadcasts over leading axes: ``j`` of shape (..., 3)
gives positions of shape (..., 3) and Jacobians of shape (..., 3, 3).
"""

from __future__ import annotations

import numpy as np

__all__ = ["forward", "inverse", "jacobian", "UnreachableError"]


class UnreachableError(ValueError):
    """A hand position outside the arm's reach (or behind the shoulder, z <= 0)."""


def forward(j: np.ndarray, Lu: float, Lf: float) -> np.ndarray:
    """Hand position of eq (1).

    ``x = Lu cos j1 + Lf cos(j1 + j2)``, ``y = z~ sin j0``, ``z = z~ cos j0`` with
    ``z~ = Lu sin j1 + Lf sin(j1 + j2)``.

    Parameters
    ----------
    j : array_like, shape (..., 3)
        Joint angles [rad].
    Lu, Lf : float
        Upper-arm and forearm lengths [m].

    Returns
    -------
    ndarray, shape (..., 3)
        (x, y, z) in Sigma_0 [m].
    """
    j = np.asarray(j, dtype=float)
    j0, j1, j2 = j[..., 0], j[..., 1], j[..., 2]
    x = Lu * np.cos(j1) + Lf * np.cos(j1 + j2)
    zt = Lu * np.sin(j1) + Lf * np.sin(j1 + j2)
    return np.stack([x, zt * np.sin(j0), zt * np.cos(j0)], axis=-1)


def inverse(p: np.ndarray, Lu: float, Lf: float) -> np.ndarray:
    """Joint angles reaching hand position ``p`` on the elbow branch ``j2 > 0``.

    This is the branch of the paper's fitting region (60 <= j2 <= 100 deg); the arm
    plane is chosen with ``z~ > 0`` so that ``j0 = atan2(y, z)``.

    Parameters
    ----------
    p : array_like, shape (..., 3)
        Hand position (x, y, z) in Sigma_0 [m], with z > 0 or y != 0.

    Returns
    -------
    ndarray, shape (..., 3)

    Raises
    ------
    UnreachableError
        If a position is farther than ``Lu + Lf`` or nearer than ``|Lu - Lf|``.
    """
    p = np.asarray(p, dtype=float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    zt = np.hypot(y, z)
    j0 = np.arctan2(y, z)
    c2 = (x * x + zt * zt - Lu * Lu - Lf * Lf) / (2 * Lu * Lf)
    if np.any(np.abs(c2) > 1.0) or np.any(zt <= 0):
        raise UnreachableError(
            f"hand position {np.round(p * 1e3, 1).tolist()} mm is out of the arm's reach "
            f"({abs(Lu - Lf) * 1e3:.0f} to {(Lu + Lf) * 1e3:.0f} mm from the shoulder, in front)")
    j2 = np.arccos(c2)
    j1 = np.arctan2(zt, x) - np.arctan2(Lf * np.sin(j2), Lu + Lf * np.cos(j2))
    return np.stack([j0, j1, j2], axis=-1)


def jacobian(j: np.ndarray, Lu: float, Lf: float) -> np.ndarray:
    """Arm Jacobian ``d p / d j`` of eq (1).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rows x, y, z; columns j0, j1, j2 [m/rad].
    """
    j = np.asarray(j, dtype=float)
    j0, j1, j2 = j[..., 0], j[..., 1], j[..., 2]
    s1, c1 = np.sin(j1), np.cos(j1)
    s12, c12 = np.sin(j1 + j2), np.cos(j1 + j2)
    zt = Lu * s1 + Lf * s12
    dzt1 = Lu * c1 + Lf * c12
    dzt2 = Lf * c12
    s0, c0 = np.sin(j0), np.cos(j0)
    zero = np.zeros_like(j0)
    rows = [
        [zero, -Lu * s1 - Lf * s12, -Lf * s12],
        [zt * c0, dzt1 * s0, dzt2 * s0],
        [-zt * s0, dzt1 * c0, dzt2 * c0],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)
