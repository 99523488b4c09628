"""The model-based linearisation of Sec 2.4 and the design study of Sec 2.5.

:func:`model_fit` fits eq (5) over the paper's fitting region (j0 = 0, 20 <= j1 <= 60
deg, 60 <= j2 <= 100 deg, arm in the level plane y = 0), sampled through eq (1) and the
binocular coordinates of eq (2) by :func:`calibration.maps.model_dataset`, with
:func:`calibration.fit.fit_R`. :func:`ssd` is the design criterion of Figs 7 and 8: the
sum of squared joint residuals of that fit [rad^2], as a function of where the head is.
:class:`GeometryStudy` gathers everything ``lvs analyze geometry`` reports, with
``.to_dict()`` for JSON and ``.plot(out_dir)`` for the figures.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calibration.fit import LinearFit, fit_R
from calibration.maps import PAPER_REGION, model_dataset
from plant.geometry import Geometry
from vision.binocular import point_from_binocular

__all__ = ["PAPER_REGION_DEG", "model_fit", "ssd", "GeometryStudy",
           "geometry_study"]

#: The paper's fitting region (Sec 2.4) in degrees: {"j0": [lo, hi], "j1": ..., "j2": ...}.
PAPER_REGION_DEG = {f"j{i}": (round(float(lo), 9), round(float(hi), 9))
                    for i, (lo, hi) in enumerate(np.degrees(PAPER_REGION))}


def region_outline(n: int = 50) -> np.ndarray:
    """Boundary of the paper's fitting region in joint space (j0 = 0), shape (4n, 3) [rad]."""
    (a1, b1), (a2, b2) = PAPER_REGION_DEG["j1"], PAPER_REGION_DEG["j2"]
    t = np.linspace(0, 1, n)
    j1 = np.concatenate([a1 + (b1 - a1) * t, np.full(n, b1), b1 - (b1 - a1) * t, np.full(n, a1)])
    j2 = np.concatenate([np.full(n, a2), a2 + (b2 - a2) * t, np.full(n, b2), b2 - (b2 - a2) * t])
    return np.radians(np.c_[np.zeros_like(j1), j1, j2])


def model_fit(geometry: Geometry, step_deg: float = 1.0) -> LinearFit:
    """Eq (5) fitted over the paper's level-plane region: (j1, j2) from (gamma, theta).

    This is the planar map of eq (6): R of shape (2, 2), C of shape (2,).
    """
    j, _, V = model_dataset(geometry, PAPER_REGION, step_deg)
    return fit_R(V[:, :2], j[:, 1:])


def ssd(geometry: Geometry, step_deg: float = 1.0) -> float:
    """Design criterion of Sec 2.5: sum of squared residuals of the eq (5) fit [rad^2]."""
    fit = model_fit(geometry, step_deg)
    return float(np.sum(fit.rms**2) * fit.samples)


@dataclass
class GeometryStudy:
    """What ``lvs analyze geometry`` computes (all angles in radians inside).

    Attributes
    ----------
    geometry : Geometry
    step_deg : float
        Grid step of the main fit.
    fit : LinearFit
        Eq (5) at ``step_deg``.
    fit_paper_grid : LinearFit
        Eq (5) on the 10-degree grid, whose R and C match the digits of eq (6).
    W_mm, ssd_W : ndarray
        Fig 7: SSD over W at K = -200 mm, G = 0.
    K_mm, ssd_K, G_mm, ssd_G : ndarray
        Fig 8: SSD over K (G = 0) and over G (K = -200 mm), at W = W_fig8.
    KG_mm, ssd_KG : ndarray
        SSD over the (K, G) grid at W = W_fig8, shapes (nK, nG, 2) and (nK, nG).
    """

    geometry: Geometry
    step_deg: float
    fit: LinearFit
    fit_paper_grid: LinearFit
    W_mm: np.ndarray
    ssd_W: np.ndarray
    K_mm: np.ndarray
    ssd_K: np.ndarray
    G_mm: np.ndarray
    ssd_G: np.ndarray
    KG_mm: np.ndarray
    ssd_KG: np.ndarray
    W_fig8_mm: float = -160.0
    figures: list[str] = field(default_factory=list)

    @property
    def W_opt_mm(self) -> float:
        return float(self.W_mm[np.argmin(self.ssd_W)])

    @property
    def KG_opt_mm(self) -> list[float]:
        i = np.unravel_index(np.argmin(self.ssd_KG), self.ssd_KG.shape)
        return [float(v) for v in self.KG_mm[i]]

    def to_dict(self) -> dict:
        """JSON-ready summary (mm, deg; R in rad/rad, C in rad)."""
        def fit_dict(f: LinearFit) -> dict:
            return {"R": np.round(f.R, 4).tolist(), "C": np.round(f.C, 4).tolist(),
                    "rms_deg": np.round(np.degrees(f.rms), 4).tolist(),
                    "samples": f.samples, "condition_number": round(f.condition_number, 3)}
        K_curve = float(self.K_mm[np.argmin(self.ssd_K)])
        G_curve = float(self.G_mm[np.argmin(self.ssd_G)])
        return {
            **fit_dict(self.fit),
            "grid_deg": self.step_deg,
            "features": ["gamma", "theta"], "joints": ["j1", "j2"],
            "region_deg": PAPER_REGION_DEG,
            "paper_grid_10deg": fit_dict(self.fit_paper_grid),
            "paper_eq6": {"R": [[-12.1, -2.26], [22.9, 1.94]], "C": [2.93, -1.98]},
            "W_opt_mm": self.W_opt_mm,
            "KG_opt_mm": self.KG_opt_mm,
            "K_opt_at_G0_mm": K_curve,
            "G_opt_at_K_minus200_mm": G_curve,
            "KG_grid_mm": {"K": [float(self.KG_mm[0, 0, 0]), float(self.KG_mm[-1, 0, 0])],
                           "G": [float(self.KG_mm[0, 0, 1]), float(self.KG_mm[0, -1, 1])]},
            "geometry": self.geometry.to_cli_dict(),
            "figures": self.figures,
        }

    def plot(self, out_dir: str | Path) -> list[Path]:
        """Write PNG analogues of the paper's Figs 2, 4, 6, 7 and 8; return their paths."""
        from calibration import design_plots
        paths = design_plots.plot_all(self, Path(out_dir))
        self.figures = [p.name for p in paths]
        return paths


def geometry_study(geometry: Geometry, step_deg: float = 1.0, study_step_deg: float = 2.0,
                   W_fig8_mm: float = -160.0) -> GeometryStudy:
    """Run the model-based fit and the Sec 2.5 design study.

    Parameters
    ----------
    geometry : Geometry
        The base geometry; the study varies W, K and G around it.
    step_deg : float
        Joint grid step of the reported fit.
    study_step_deg : float
        Joint grid step inside the design study (coarser: it is evaluated many times).
    W_fig8_mm : float
        W at which Fig 8's (K, G) study is done (the paper: -160 mm, its Fig 7 optimum).
    """
    def at(**mm) -> float:
        return ssd(dataclasses.replace(geometry, **{k: v * 1e-3 for k, v in mm.items()}),
                   study_step_deg)

    W_mm = np.arange(-300.0, -59.0, 5.0)
    K_mm = np.arange(-400.0, 1.0, 10.0)
    G_mm = np.arange(-300.0, 201.0, 10.0)
    KG = np.stack(np.meshgrid(K_mm, G_mm, indexing="ij"), axis=-1)
    return GeometryStudy(
        geometry=geometry, step_deg=step_deg,
        fit=model_fit(geometry, step_deg),
        fit_paper_grid=model_fit(geometry, 10.0),
        W_mm=W_mm, ssd_W=np.array([at(W=w, K=-200.0, G=0.0) for w in W_mm]),
        K_mm=K_mm, ssd_K=np.array([at(W=W_fig8_mm, K=k, G=0.0) for k in K_mm]),
        G_mm=G_mm, ssd_G=np.array([at(W=W_fig8_mm, K=-200.0, G=g) for g in G_mm]),
        KG_mm=KG, ssd_KG=np.array([[at(W=W_fig8_mm, K=k, G=g) for g in G_mm] for k in K_mm]),
        W_fig8_mm=W_fig8_mm,
    )


def binocular_grid_lines(geometry: Geometry, fix_V: np.ndarray | None = None, n: int = 60):
    """Lines of constant gamma and constant theta in the x-z plane (Fig 4).

    With ``fix_V`` the lines are those of the *binocular retina space* of eq (4) in its
    linear form around that fixation: image offsets taken as angles, ``x ~ tan^-1 x``.

    Returns
    -------
    list of ndarray, each shape (n, 3)
        Points in Sigma_0 [m] (level plane through the head's tilt 0).
    """
    gammas = np.radians(np.arange(4.0, 16.1, 2.0))
    thetas = np.radians(np.arange(-30.0, 30.1, 10.0))
    lines = []
    for which, values, other in ((0, gammas, thetas), (1, thetas, gammas)):
        for v in values:
            t = np.linspace(other.min(), other.max(), n)
            V = np.zeros((n, 3))
            V[:, which] = v
            V[:, 1 - which] = t
            if fix_V is not None:  # retina space: V_lin = fix + x, true angle = fix + atan(x)
                a_fix = np.array([fix_V[1] + fix_V[0] / 2, fix_V[1] - fix_V[0] / 2])
                aL = V[:, 1] + V[:, 0] / 2
                aR = V[:, 1] - V[:, 0] / 2
                aL = a_fix[0] + np.arctan(aL - a_fix[0])
                aR = a_fix[1] + np.arctan(aR - a_fix[1])
                V[:, 0], V[:, 1] = aL - aR, (aL + aR) / 2
            lines.append(point_from_binocular(V, geometry.head, geometry.E))
    return lines
