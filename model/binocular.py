"""Binocular visual space: eqs (2), (3), (4) and the T matrix of eq (8).

Binocular coordinates ``V = (gamma, theta, delta)`` [rad]: vergence, version and tilt
of a head whose two cameras fixate a point. The functions take plain numbers (head
position, half baseline ``E``) so that this module depends on nothing but numpy.

Conventions (those of Sigma_0: x lateral, y down, z forward). For a point P with
``(X, Y, Z) = P - head``: ``delta = atan2(Y, Z)``, ``zbar = hypot(Y, Z)``,
``alpha_L = atan2(X + E, zbar)``, ``alpha_R = atan2(X - E, zbar)``. The left camera sits
at ``head - (E, 0, 0)``; a positive pan turns a camera's optical axis towards +x, a
positive tilt towards +y (down). Image coordinates are normalised (``x = X/f``) with x
to the right and y down, so a positive image x adds to the pan angle.

Image features are stacked as in eq (8): ``I = (x^L, x^R, y^L, y^R)``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

__all__ = [
    "binocular_from_angles", "angles_from_binocular", "binocular_from_point",
    "point_from_binocular", "binocular_from_image", "binocular_error", "T_matrix",
    "Form",
]

Form = Literal["linear", "atan"]


def binocular_from_angles(alpha: np.ndarray) -> np.ndarray:
    """Eq (2): ``V = (alpha_L - alpha_R, (alpha_L + alpha_R)/2, alpha_D)``.

    Parameters
    ----------
    alpha : array_like, shape (..., 3)
        Camera angles (alpha_L, alpha_R, alpha_D) [rad].

    Returns
    -------
    ndarray, shape (..., 3)
        (gamma, theta, delta) [rad].
    """
    a = np.asarray(alpha, dtype=float)
    aL, aR = a[..., 0], a[..., 1]
    V = np.empty(a.shape[:-1] + (3,))
    V[..., 0] = aL - aR
    V[..., 1] = 0.5 * (aL + aR)
    V[..., 2] = a[..., 2]
    return V


def angles_from_binocular(V: np.ndarray) -> np.ndarray:
    """Inverse of eq (2): camera angles (alpha_L, alpha_R, alpha_D) that fixate V."""
    V = np.asarray(V, dtype=float)
    g, t, d = V[..., 0], V[..., 1], V[..., 2]
    return np.stack([t + 0.5 * g, t - 0.5 * g, d], axis=-1)


def binocular_from_point(P: np.ndarray, head: np.ndarray, E: float) -> np.ndarray:
    """Binocular coordinates of a point: the camera angles fixating it, then eq (2).

    Parameters
    ----------
    P : array_like, shape (..., 3)
        Point in Sigma_0 [m].
    head : array_like, shape (3,)
        Baseline centre (W, K, G) [m].
    E : float
        Half baseline [m].

    Returns
    -------
    ndarray, shape (..., 3)
        (gamma, theta, delta) [rad].
    """
    d = np.asarray(P, dtype=float) - np.asarray(head, dtype=float)
    X, Y, Z = d[..., 0], d[..., 1], d[..., 2]
    zbar = np.hypot(Y, Z)
    alpha = np.stack([np.arctan2(X + E, zbar), np.arctan2(X - E, zbar), np.arctan2(Y, Z)],
                     axis=-1)
    return binocular_from_angles(alpha)


def point_from_binocular(V: np.ndarray, head: np.ndarray, E: float) -> np.ndarray:
    """Eq (3): the point of Sigma_0 whose binocular coordinates are V.

    ``x = E sin(2 theta)/sin(gamma)``, ``zbar = E (cos gamma + cos 2 theta)/sin gamma``,
    ``y = zbar sin delta``, ``z = zbar cos delta`` (relative to the head, which the paper
    places at the origin with the neck fixed), plus the head position.

    Returns
    -------
    ndarray, shape (..., 3)
        Point in Sigma_0 [m].
    """
    V = np.asarray(V, dtype=float)
    g, t, d = V[..., 0], V[..., 1], V[..., 2]
    sg = np.sin(g)
    zbar = E * (np.cos(g) + np.cos(2 * t)) / sg
    P = np.empty(V.shape[:-1] + (3,))  # E: a number (the half baseline)
    P[..., 0] = E * np.sin(2 * t) / sg
    P[..., 1] = zbar * np.sin(d)
    P[..., 2] = zbar * np.cos(d)
    return P + np.asarray(head)


def binocular_from_image(I: np.ndarray, alpha: np.ndarray | None = None,
                         form: Form = "atan") -> np.ndarray:
    """Eq (4): binocular coordinates from image features plus camera angles.

    ``V = (alpha_L - alpha_R, (alpha_L + alpha_R)/2, alpha_D)
    + (a(x^L) - a(x^R), (a(x^L) + a(x^R))/2, (a(y^L) + a(y^R))/2)``, where ``a`` is the
    identity (``form="linear"``, the paper's ``tan^-1(X/f) ~ X/f``) or ``arctan``
    (``form="atan"``, exact for a point in the epipolar plane).

    Parameters
    ----------
    I : array_like, shape (..., 4)
        Normalised image features (x^L, x^R, y^L, y^R) = (X/f, ...), dimensionless.
    alpha : array_like, shape (..., 3), optional
        Camera angles (alpha_L, alpha_R, alpha_D) [rad]. ``None`` gives the image part
        alone, which is all a difference of two points needs (the angles cancel).
    form : {"atan", "linear"}

    Returns
    -------
    ndarray, shape (..., 3)
    """
    I = np.asarray(I, dtype=float)
    if form == "atan":
        I = np.arctan(I)
    elif form != "linear":
        raise ValueError(f"form must be 'linear' or 'atan', got {form!r}")
    V = np.empty(I.shape[:-1] + (3,))
    V[..., 0] = I[..., 0] - I[..., 1]
    V[..., 1] = 0.5 * (I[..., 0] + I[..., 1])
    V[..., 2] = 0.5 * (I[..., 2] + I[..., 3])
    if alpha is not None:
        V = V + binocular_from_angles(alpha)
    return V


def binocular_error(I_hand: np.ndarray, I_target: np.ndarray, form: Form = "atan") -> np.ndarray:
    """Servo error ``e_V = V_hand - V_target`` from image features alone (eq 4, 8).

    The camera angles enter eq (4) as the same additive term for both points and
    cancel; for ``form="linear"`` this is ``T (I - I_d)`` of eq (8) with f = 1.

    Parameters
    ----------
    I_hand, I_target : array_like, shape (..., 4)
        Normalised features (x^L, x^R, y^L, y^R) of hand and target.

    Returns
    -------
    ndarray, shape (..., 3)
        e_V [rad].
    """
    return binocular_from_image(I_hand, None, form) - binocular_from_image(I_target, None, form)


def T_matrix(f: float = 1.0) -> np.ndarray:
    """T of eq (8), shape (3, 4): ``e_V = T (I - I_d)`` for image coordinates in units of f.

    With ``f = 1`` it acts on normalised coordinates; with ``f = px`` (focal length in
    pixels, square pixels) on pixel coordinates, so that ``R_px = R @ T_matrix(px)``.
    """
    return np.array([[1 / f, -1 / f, 0, 0],
                     [0.5 / f, 0.5 / f, 0, 0],
                     [0, 0, 0.5 / f, 0.5 / f]])
