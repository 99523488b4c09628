"""Eq (1)-(2) with the neck joint zeta: the head's base turned about Sigma_0's vertical.

The head's base turns by zeta about the vertical axis (Sigma_0's y) through the baseline's
centre (Fig 1; the plant's neck joint): ``0_R_base = Ry(zeta)``, the same sign as a pan
(positive turns the optical axes to +x). Tilt and pans act inside the base.
"""

from __future__ import annotations

import numpy as np

from lvs.model.binocular import binocular_from_point

__all__ = ["neck_rotation", "binocular_from_point_neck", "fold_neck"]


def neck_rotation(zeta: float) -> np.ndarray:
    """``Ry(zeta) = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]]``, shape (3, 3): the neck's turn of
    the head's base by ``zeta`` [rad] about Sigma_0's vertical (y, down)."""
    if np.ndim(zeta):  # a batch of angles (...,): rotations (..., 3, 3)
        c, s = np.cos(zeta), np.sin(zeta)
        Ry = np.zeros(np.shape(zeta) + (3, 3))
        Ry[..., 0, 0], Ry[..., 0, 2], Ry[..., 1, 1], Ry[..., 2, 0], Ry[..., 2, 2] = c, s, 1.0, -s, c
        return Ry
    c, s = np.cos(zeta), np.sin(zeta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def binocular_from_point_neck(P: np.ndarray, head: np.ndarray, E: float, zeta: float) -> np.ndarray:
    """Eq (2) for a head whose base is turned by the neck: ``V`` of ``Ry(zeta)^T (P - head)``
    (:func:`neck_rotation`), the base-frame point ``(X cos - Z sin, Y, X sin + Z cos)`` of
    ``(X, Y, Z) = P - head``.

    Parameters
    ----------
    P : array_like, shape (..., 3)
        Point in Sigma_0 [m].
    head : array_like, shape (3,)
        Baseline centre (W, K, G), on the neck axis [m].
    E : float
        Half baseline [m].
    zeta : float
        Neck angle [rad].

    Returns
    -------
    ndarray, shape (..., 3)
        (gamma, theta, delta) measured by the camera angles, relative to the base [rad].
    """
    d = np.asarray(P, dtype=float) - np.asarray(head, dtype=float)
    if np.ndim(zeta):  # one angle per point of a batch: stacked products (the same numbers)
        base = np.matmul(d[..., None, :], neck_rotation(zeta))[..., 0, :]
    else:
        base = d @ neck_rotation(zeta)
    return binocular_from_point(base, np.zeros(3), E)


def fold_neck(V: np.ndarray, zeta: float) -> np.ndarray:
    """Sec 2.4's folding: ``V_f = (gamma, theta + zeta, delta)``, shape of V [rad]."""
    out = np.array(V, dtype=float, copy=True)
    out[..., 1] += zeta
    return out
