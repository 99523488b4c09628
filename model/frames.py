"""The one transform between the paper's frame Sigma_0 and PyBullet's z-up world, and the
cameras' clipping planes: shared by the simulator (:mod:`lvs.plant.sim`, :mod:`lvs.plant.scene`,
:mod:`lvs.plant.render`) and the compiled rasteriser (:mod:`lvs.plant.raster`), which must agree
on both to draw the same pixels.

Sigma_0 (the paper's): origin at the shoulder, x lateral, y vertical pointing down, z forward.
PyBullet's world: z up. ``world = SIGMA_TO_WORLD @ sigma``: world X = x0, world Y = z0,
world Z = -y0.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SIGMA_TO_WORLD", "NEAR", "FAR", "sigma_to_world", "world_to_sigma"]

#: world = SIGMA_TO_WORLD @ sigma: world X = x0, world Y = z0, world Z = -y0.
SIGMA_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
NEAR, FAR = 0.01, 10.0       # clipping planes [m]


def sigma_to_world(P: np.ndarray) -> np.ndarray:
    """Sigma_0 coordinates (..., 3) -> PyBullet world coordinates (..., 3): ``(x0, z0, -y0)``."""
    return np.asarray(P, dtype=float) @ SIGMA_TO_WORLD.T


def world_to_sigma(Pw: np.ndarray) -> np.ndarray:
    """PyBullet world coordinates (..., 3) -> Sigma_0 (..., 3): ``(X, -Z, Y)``."""
    return np.asarray(Pw, dtype=float) @ SIGMA_TO_WORLD
