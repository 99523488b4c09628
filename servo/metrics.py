"""Trajectory metrics shared by the kinematic model and the image-in-the-loop runs.

Pure functions of recorded arrays (SI in, the unit named in the function out).
"""

from __future__ import annotations

import numpy as np

__all__ = ["joints_or_truth", "joint_path_deviation_deg", "hand_path_length_mm",
           "distance_to_path_mm", "path_deviation_mm",
           "hand_path_distance_mm"]


def joints_or_truth(log) -> np.ndarray:
    """The run's joint trajectory (N, 3) [rad]: the ground truth where the plant had it (every
    logged ``truth_joints`` finite), else the encoders (``joints``), so that a plant without
    ground truth still gets its joint metrics (joint path deviation, joints within limits)."""
    truth = np.asarray(log.truth_joints, dtype=float)
    return truth if truth.size and np.isfinite(truth).all() else np.asarray(log.joints, dtype=float)


def joint_path_deviation_deg(joints: np.ndarray) -> float:
    """Largest distance of a joint trajectory from the straight segment between its first
    and last joint vectors, in degrees of joint space (``joint_path_deviation_deg`` of
    ``metrics.json``, docs/architecture.md; the paper's Sec 5.2 comparison of how paths bow).

    Parameters
    ----------
    joints : array_like, shape (N, n)
        Joint vectors [rad], N >= 1.

    Returns
    -------
    float
        max_k min_{s in [0, 1]} |j_k - (j_0 + s (j_N-1 - j_0))| [deg]; 0 for one sample.
    """
    j = np.degrees(np.asarray(joints, dtype=float))
    if j.ndim != 2 or len(j) == 0:
        raise ValueError(f"joint_path_deviation_deg needs joints of shape (N, n), got {j.shape}")
    a, d = j[0], j[-1] - j[0]
    dd = float(d @ d)
    s = np.clip((j - a) @ d / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(j))
    return float(np.max(np.linalg.norm(j - (a + s[:, None] * d), axis=1)))


def hand_path_length_mm(hand: np.ndarray) -> float:
    """Length of a polyline of hand positions, shape (N, 3) [m] -> [mm]."""
    p = np.asarray(hand, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) * 1e3) if len(p) > 1 else 0.0


def distance_to_path_mm(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Distance of each point of P, shape (N, 3) [m], to the polyline Q, shape (M, 3) [m]
    (nearest point on any of its segments; Q's one point if M = 1) -> shape (N,) [mm]."""
    P, Q = np.asarray(P, dtype=float), np.asarray(Q, dtype=float)
    if len(Q) == 1:
        return np.linalg.norm(P - Q[0], axis=1) * 1e3
    A, D = Q[:-1], np.diff(Q, axis=0)                         # segments A + s D, s in [0, 1]
    dd = np.einsum("ij,ij->i", D, D)
    s = np.einsum("nmj,mj->nm", P[:, None, :] - A[None], D) / np.where(dd > 0, dd, 1.0)
    C = A[None] + np.clip(s, 0.0, 1.0)[..., None] * D[None]
    return np.min(np.linalg.norm(P[:, None, :] - C, axis=-1), axis=1) * 1e3


def path_deviation_mm(path: np.ndarray, reference: np.ndarray) -> float:
    """Largest distance of the points of ``path`` from the polyline ``reference`` [mm]:
    how far a faulted run's hand path bends away from the clean run's, whatever the timing
    (a run that pauses on the way has the same path).

    Parameters
    ----------
    path, reference : array_like, shapes (N, 3) and (M, 3), M >= 2
        Hand positions [m].

    Returns
    -------
    float
        ``max_k min_{segments s} dist(p_k, s)`` [mm] (the largest of :func:`distance_to_path_mm`).
    """
    p = np.asarray(path, dtype=float)
    r = np.asarray(reference, dtype=float)
    if r.ndim != 2 or len(r) < 2 or p.ndim != 2 or p.shape[1] != r.shape[1]:
        raise ValueError(f"path_deviation_mm needs (N, 3) and (M>=2, 3) arrays, got {p.shape}, {r.shape}")
    return float(np.max(distance_to_path_mm(p, r)))


def hand_path_distance_mm(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two hand paths (polylines), shape (N, 3) and
    (M, 3) [m] -> [mm]: the largest distance from a point of either path to the other path,
    i.e. the worst deviation of one path from the other."""
    return float(max(np.max(distance_to_path_mm(a, b)), np.max(distance_to_path_mm(b, a))))
