"""Trajectory metrics shared by the kinematic model and the image-in-the-loop runs.

Pure functions of recorded arrays (SI in, the unit named in the function out).
"""

from __future__ import annotations

import numpy as np

__all__ = ["joint_path_deviation_deg", "hand_path_length_mm"]


def joint_path_deviation_deg(joints: np.ndarray) -> float:
    """Largest distance of a joint trajectory from the straight segment between its first
    and last joint vectors, in degrees of joint space (DESIGN.md's
    ``joint_path_deviation_deg``; the paper's Sec 5.2 comparison of how paths bow).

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
